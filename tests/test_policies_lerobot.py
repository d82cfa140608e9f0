"""lerobot's ACT and diffusion, configured for sherlearn's features, train and act."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from _policy_data import record_scripted

import sherlearn.env  # noqa: F401
from sherlearn.cli import main
from sherlearn.policies.loader import load_policy


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_scripted(tmp_path_factory.mktemp("lr") / "demos", [0, 1], time_limit_s=1.0)


@pytest.mark.parametrize("kind,chunk,steps", [("act", 8, 4), ("diffusion", 8, 3)])
def test_trains_with_its_own_loss_and_acts_in_the_env(demos: Path, tmp_path: Path, kind: str,
                                                     chunk: int, steps: int) -> None:
    out = tmp_path / kind
    assert main(["train", "--dataset", str(demos), "--policy", kind, "--output", str(out),
                 "--steps", str(steps), "--batch-size", "8", "--chunk", str(chunk),
                 "--n-action-steps", "4", "--no-progress"]) == 0
    cfg = json.loads((out / "sherlearn.json").read_text())  # config.json is lerobot's
    assert cfg["kind"] == kind and cfg["model"]["lerobot_type"] == kind
    assert json.loads((out / "config.json").read_text())["type"] == kind
    log = json.loads((out / "train_log.json").read_text())
    assert np.isfinite(log["last_loss"])
    policy = load_policy(out)
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.2).unwrapped
    obs, _ = env.reset(seed=5)
    policy.reset()
    for _ in range(6):  # crosses one replanning boundary (n_action_steps=4)
        act = policy(obs)
        assert act.shape == (12,) and act.dtype == np.float32 and np.all(np.isfinite(act))
        obs, *_ = env.step(act)


def test_act_uses_state_and_sclera_force(demos: Path, tmp_path: Path) -> None:
    from sherlearn.policies.lerobot_policies import ENV_STATE
    from sherlearn.train.data import load_columns
    from sherlearn.train.lerobot import LerobotLearner

    learner = LerobotLearner.create("act", load_columns(demos), chunk=5)
    feats = learner.module.policy.config.input_features
    assert set(feats) == {"observation.state", ENV_STATE}
    assert feats[ENV_STATE].shape == (4,)
    batch = learner.sample(np.random.default_rng(0), 3)
    assert batch["action"].shape == (3, 5, 12) and batch["action_is_pad"].shape == (3, 5)


def test_images_flag_without_cameras_is_a_one_line_error(demos: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["train", "--dataset", str(demos), "--policy", "act", "--output",
               str(tmp_path / "x"), "--steps", "1", "--images", "--no-progress"])
    assert rc == 2
    assert "no camera features" in capsys.readouterr().err


def test_temporal_ensembling_is_acts_own(demos: Path) -> None:
    from sherlearn.errors import ConfigError
    from sherlearn.train.data import load_columns
    from sherlearn.train.lerobot import LerobotLearner

    cols = load_columns(demos)
    cfg = LerobotLearner.create("act", cols, chunk=6, temporal_ensemble=0.01).module.policy.config
    assert cfg.temporal_ensemble_coeff == 0.01 and cfg.n_action_steps == 1
    with pytest.raises(ConfigError, match="ACT's"):
        LerobotLearner.create("diffusion", cols, temporal_ensemble=0.01)
