"""DAgger's rollouts (``record --agent dagger:CKPT``) and ``train --add-input``.

The recording is checked against runs made here by the episode runner: the learner alone (the
states a dagger recording visits are the learner's, since the learner drives) and the expert fed
the learner's observations (the action column is its command)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.agents import make_agent, parse_agent  # noqa: E402
from sherlearn.agents.dagger import TeacherLabelled  # noqa: E402
from sherlearn.env.factory import make_env  # noqa: E402
from sherlearn.errors import ConfigError  # noqa: E402
from sherlearn.record import load_dataset, read_conditions  # noqa: E402
from sherlearn.robot.runner import EpisodeHooks, run_episode  # noqa: E402
from sherlearn.teleop.expert import ScriptedExpert  # noqa: E402

FLAGS = ["--no-log", "--no-keyboard", "--no-progress"]
TINY = ["--steps", "5", "--batch-size", "8", "--no-progress", "--val-episodes", "0"]
SECONDS = 0.3


class Const:
    def __init__(self, value: float) -> None:
        self.value, self.resets = value, 0

    def reset(self) -> None:
        self.resets += 1

    def __call__(self, obs: Any) -> np.ndarray:
        return np.full(12, self.value, dtype=np.float32)


def test_the_learner_drives_and_the_teacher_labels() -> None:
    agent = TeacherLabelled(Const(1.0), Const(2.0))
    np.testing.assert_array_equal(agent({}), np.ones(12))
    np.testing.assert_array_equal(agent.label, np.full(12, 2.0))
    agent.reset()
    assert agent.learner.resets == agent.teacher.resets == 1
    always = TeacherLabelled(Const(1.0), Const(2.0), beta=1.0, seed=0)
    np.testing.assert_array_equal(always({}), np.full(12, 2.0))
    half = TeacherLabelled(Const(1.0), Const(2.0), beta=0.5, seed=0)
    picks = [float(half({})[0]) for _ in range(400)]
    assert 0.4 < picks.count(2.0) / 400 < 0.6
    with pytest.raises(ValueError, match="beta"):
        TeacherLabelled(Const(1.0), Const(2.0), beta=1.5)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny BC on a v1 expert recording (its default inputs: observation.vision, no
    waypoint)."""
    root = tmp_path_factory.mktemp("dagger")
    data, out = root / "demos", root / "bc"
    assert cli.main(["record", "--root", str(data), "--episodes", "2", "--episode-time-s",
                     str(SECONDS), *FLAGS]) == 0
    assert cli.main(["train", "--policy", "bc", "--dataset", str(data), "--output", str(out),
                     *TINY]) == 0
    return out


def _run(agent: Any, seed: int) -> dict[str, np.ndarray]:
    env = make_env(version="v1", time_limit_s=SECONDS)
    rows: dict[str, list[np.ndarray]] = {}

    def keep(frame: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        for k in ("action", "observation.state", "safety.applied_twist"):
            rows.setdefault(k, []).append(frame[k])

    try:
        run_episode(env, agent, seed=seed, hooks=EpisodeHooks(on_frame=keep, trace=False))
    finally:
        env.close()
    return {k: np.stack(v) for k, v in rows.items()}


def test_record_dagger_keeps_the_learner_s_states_and_the_expert_s_commands(
        ckpt: Path, tmp_path: Path) -> None:
    root = tmp_path / "rollouts"
    assert cli.main(["record", "--root", str(root), "--agent", f"dagger:{ckpt}",
                     "--episode-time-s", str(SECONDS), "--seed", "7", *FLAGS]) == 0
    table = load_dataset(root).hf_dataset.with_format("numpy")
    got = {k: np.stack(table[k]) for k in ("action", "observation.state",
                                           "safety.applied_twist")}
    learner = _run(make_agent(parse_agent(f"checkpoint:{ckpt}"), seed=7), seed=7)
    np.testing.assert_allclose(got["observation.state"], learner["observation.state"],
                               atol=1e-7)
    np.testing.assert_allclose(got["safety.applied_twist"], learner["safety.applied_twist"],
                               atol=1e-7)

    class Shadow:  # the learner drives; the expert sees its observations
        def __init__(self) -> None:
            self.learner = make_agent(parse_agent(f"checkpoint:{ckpt}"), seed=7)
            self.expert, self.labels = ScriptedExpert(), []

        def reset(self) -> None:
            self.learner.reset()
            self.expert.reset()

        def __call__(self, obs: Any) -> np.ndarray:
            self.labels.append(self.expert(obs))
            return np.asarray(self.learner(obs))

    shadow = Shadow()
    _run(shadow, seed=7)
    np.testing.assert_allclose(got["action"], np.stack(shadow.labels), atol=1e-7)
    assert not np.allclose(got["action"], learner["action"])  # the labels are not the learner's
    cond = read_conditions(root)[0]
    assert cond["action_labels"] == {"learner": str(ckpt), "teacher": "expert", "beta": 0.0}
    assert cond["operator"] == f"dagger:{ckpt}"


def test_dagger_specs_are_checked(ckpt: Path, tmp_path: Path) -> None:
    assert parse_agent(f"dagger:{ckpt}:0.25").spec() == f"dagger:{ckpt}:0.25"
    with pytest.raises(ConfigError, match="no such checkpoint folder"):
        parse_agent(f"dagger:{tmp_path / 'missing'}")
    with pytest.raises(ConfigError, match=r"BETA must be in \[0, 1\]"):
        parse_agent(f"dagger:{ckpt}:2")
    with pytest.raises(ConfigError, match="BETA must be a number"):
        parse_agent(f"dagger:{ckpt}:x")
    from sherlearn.agents.builtin import check_deployable

    with pytest.raises(ConfigError, match="record DAgger rollouts on --robot sim"):
        check_deployable(parse_agent(f"dagger:{ckpt}"), "ros")


def test_add_input_appends_a_real_robot_feature(ckpt: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    data = Path(str(ckpt).replace("/bc", "/demos"))
    out = tmp_path / "bc_jv"
    assert cli.main(["train", "--policy", "bc", "--dataset", str(data), "--output", str(out),
                     "--add-input", "observation.joint_velocity", *TINY]) == 0
    from sherlearn.policies.checkpoint import read_config

    sel = read_config(out)["selection"]
    keys = [k for k, _ in sel["parts"]]
    assert keys[-1] == "observation.joint_velocity" and len(sel["parts"][-1][1]) == 10
    assert not sel["privileged"]
    rows = _run(make_agent(parse_agent(f"checkpoint:{out}"), seed=0), seed=0)
    assert np.isfinite(rows["action"]).all() and rows["action"].shape == (30, 12)
    # the joint velocities change its action: the input is read
    policy = make_agent(parse_agent(f"checkpoint:{out}"), seed=0)
    env = make_env(version="v1", time_limit_s=SECONDS)
    try:
        obs, _ = env.reset(seed=0)
        policy.reset()
        a = np.asarray(policy(obs))
        policy.reset()
        b = np.asarray(policy({**obs, "observation.joint_velocity":
                               obs["observation.joint_velocity"] + 0.05}))
    finally:
        env.close()
    assert not np.allclose(a, b)
    assert cli.main(["train", "--policy", "bc", "--dataset", str(data), "--output",
                     str(tmp_path / "bad"), "--add-input", "observation.state", *TINY]) == 2
    assert "invalid choice: 'observation.state'" in capsys.readouterr().err
