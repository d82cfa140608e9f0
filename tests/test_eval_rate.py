"""In eval, a checkpoint trained at 25 fps acts at 25 fps: counted where eval asks it
(WorkerContext, the per-process agent kept across episodes) and seen in the actions it
recorded, held for four ticks of the 100 Hz loop (issue 16; tests/test_policy_rate.py holds
the policy-level wrapper)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _policy_data import record_scripted
from numpy.typing import NDArray

from sherlearn.evaluate import EpisodeJob, WorkerContext, resolve_agent
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.policies.policy import Policy
from sherlearn.train.config import TrainConfig
from sherlearn.train.supervised import train_supervised

TICKS = 40  # 0.4 s of the 100 Hz loop


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("eval_rate")
    data = record_scripted(root / "demos", [0], time_limit_s=2.0)
    cfg = TrainConfig(steps=3, batch_size=16, warmup_steps=0, log_every=1)
    train_supervised("bc", data, root / "bc25", cfg, fps=25, progress=False)
    return root / "bc25"


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_eval_asks_a_25_fps_checkpoint_every_fourth_tick(
        checkpoint: Path, version: str, monkeypatch: pytest.MonkeyPatch) -> None:
    asked: list[int] = []
    original = Policy.__call__

    def counted(self: Policy, observation: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        asked.append(1)
        return original(self, observation)

    monkeypatch.setattr(Policy, "__call__", counted)
    agent = resolve_agent(f"checkpoint:{checkpoint}")
    assert agent.per_process  # built once, then reset per episode: the rate must survive it
    ctx = WorkerContext()
    try:
        for seed in (5, 6):  # two episodes on one context
            asked.clear()
            job = EpisodeJob(seed - 5, seed, agent, "barrier", TICKS / CONTROL_RATE_HZ,
                             keep_frames=True, version=version)
            result = ctx.run(job)
            assert result.metrics.samples == TICKS
            assert len(asked) == TICKS // 4, seed  # 25 Hz of 100 Hz
            assert result.frames is not None
            actions = result.frames["action"]  # the nominal twist eval sent, per tick
            blocks = actions.reshape(TICKS // 4, 4, -1)
            assert np.array_equal(blocks, np.repeat(blocks[:, :1], 4, axis=1))  # held 4 ticks
            assert not np.array_equal(blocks[0, 0], blocks[-1, 0])  # and fresh after
    finally:
        ctx.close()
