"""A policy acts at the rate it was trained at: a checkpoint trained at 25 fps is asked every
fourth tick of the 100 Hz loop in eval, its action held in between (issue 16)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _policy_data import record_scripted

from sherlearn.agents import make_agent, parse_agent
from sherlearn.errors import CheckpointError
from sherlearn.params import CONTROL_DT_S, CONTROL_RATE_HZ
from sherlearn.policies.policy import AtRate, Policy, at_control_rate
from sherlearn.robot.runner import run_episode
from sherlearn.train.config import TrainConfig
from sherlearn.train.supervised import train_supervised


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("rate")
    data = record_scripted(root / "demos", [0], time_limit_s=2.0)
    cfg = TrainConfig(steps=3, batch_size=16, warmup_steps=0, log_every=1)
    out = {}
    for fps in (25, CONTROL_RATE_HZ):
        train_supervised("bc", data, root / f"bc{fps}", cfg, fps=fps, progress=False)
        out[fps] = root / f"bc{fps}"
    return out


def test_a_25_fps_checkpoint_acts_at_25_fps_in_eval(checkpoints: dict[int, Path]) -> None:
    from sherlearn.env.factory import make_env

    agent = make_agent(parse_agent(f"checkpoint:{checkpoints[25]}"), control_dt_s=CONTROL_DT_S)
    assert isinstance(agent, AtRate) and agent.every == 4 and agent.fps == 25
    calls: list[int] = []
    inner = agent.policy

    def counted(obs: dict[str, np.ndarray]) -> np.ndarray:
        calls.append(1)
        return inner(obs)

    agent.policy = counted  # type: ignore[assignment]
    env = make_env(time_limit_s=0.4)  # 40 ticks of the 100 Hz loop
    actions: list[np.ndarray] = []
    trace = run_episode(env, lambda o: actions.append(agent(o)) or actions[-1], seed=3)
    assert trace.steps == 40 and len(calls) == 10  # asked at 25 Hz
    acts = np.array(actions)
    for k in range(0, 40, 4):  # held for four ticks, then a fresh action
        assert np.array_equal(acts[k:k + 4], np.repeat(acts[k:k + 1], 4, axis=0))
    assert not np.array_equal(acts[0], acts[36])
    agent.reset()  # a new episode asks at once
    assert agent._tick == 0 and agent._last is None


def test_a_checkpoint_at_the_loop_rate_is_not_wrapped(checkpoints: dict[int, Path]) -> None:
    agent = make_agent(parse_agent(f"checkpoint:{checkpoints[CONTROL_RATE_HZ]}"),
                       control_dt_s=CONTROL_DT_S)
    assert isinstance(agent, Policy) and agent.fps == CONTROL_RATE_HZ


def test_a_rate_that_does_not_divide_the_loop_is_refused() -> None:
    class Stub:
        fps, path = 30, "somewhere"

    with pytest.raises(CheckpointError, match="30 fps.*100 Hz"):
        at_control_rate(Stub(), CONTROL_RATE_HZ)
    assert at_control_rate(Stub(), 30) is not None  # a 30 Hz loop takes it as it is
