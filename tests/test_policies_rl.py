"""SB3 behind the shield: the agent acts only through env.step's safety layer."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from _policy_data import record_scripted

import sherlearn.env  # noqa: F401
from sherlearn.cli import main
from sherlearn.policies.checkpoint import STATE_JSON
from sherlearn.policies.loader import load_policy


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_scripted(tmp_path_factory.mktemp("rl") / "demos", [0], time_limit_s=1.0)


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_trains_behind_the_shield_counts_interventions_and_resumes(
        algo: str, demos: Path, tmp_path: Path) -> None:
    out = tmp_path / algo
    args = ["train", "--policy", algo, "--output", str(out), "--episode-s", "0.5",
            "--batch-size", "32", "--no-progress", "--dataset", str(demos),
            "--warm-start-steps", "20"]
    steps = 120 if algo == "sac" else 256
    assert main([*args, "--steps", str(steps)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    shield = cfg["shield"]
    assert shield["steps"] >= steps and shield["episodes"] >= 2
    assert set(shield["intervened"]) == {"right", "left"}
    assert 0 <= shield["intervened"]["right"] <= steps
    assert np.isfinite(cfg["warm_start"]["warm_start_loss_last"])
    assert not [p for p in out.iterdir() if p.suffix in (".zip", ".pkl", ".pt")]
    policy = load_policy(out)
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.1).unwrapped
    obs, _ = env.reset(seed=1)
    act = policy(obs)
    assert act.shape == (12,) and act.dtype == np.float32
    scale = np.asarray(policy._actor.module.action_scale)
    assert np.all(np.abs(act) <= scale + 1e-7)
    state = json.loads((out / STATE_JSON).read_text())
    if algo == "sac":  # the replay buffer travels in the training state, no pickle
        assert state["replay"]["rows"] == steps and not state["replay"]["full"]
    else:
        assert state["replay"] is None
    # resume continues the count
    assert main([*args, "--steps", str(steps + 40), "--resume"]) == 0
    cfg2 = json.loads((out / "config.json").read_text())
    assert cfg2["shield"]["steps"] >= steps + 40 - 1
    if algo == "sac":  # the restored buffer kept filling
        assert json.loads((out / STATE_JSON).read_text())["replay"]["rows"] == steps + 40


@pytest.mark.parametrize("new_size", [200, 30])
def test_replay_buffer_round_trip_keeps_the_newest_rows(new_size: int) -> None:
    from stable_baselines3 import SAC

    from sherlearn.train.rl_state import _replay_from_flat, _replay_to_flat

    def model(size: int) -> SAC:
        return SAC("MlpPolicy", gym.make("Pendulum-v1"), buffer_size=size, learning_starts=10**6,
                   seed=0, device="cpu")

    old = model(50)
    old.learn(80)  # wraps around: full, pos 30, rows 30..49 older than 0..29
    buf = old.replay_buffer
    assert buf.full and buf.pos == 30
    tensors: dict = {}
    meta = _replay_to_flat(old, tensors)
    assert meta == {"rows": 50, "pos": 30, "full": True}
    chrono = np.r_[np.arange(30, 50), np.arange(0, 30)]  # oldest -> newest
    new = model(new_size)
    _replay_from_flat(new, tensors, meta)
    keep = chrono[-new_size:]
    nb = new.replay_buffer
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        assert np.array_equal(getattr(nb, name)[: len(keep)], getattr(buf, name)[keep])
    assert nb.pos == len(keep) % new_size and nb.full == (len(keep) == new_size)


def test_shield_counter_reads_the_safety_report() -> None:
    from sherlearn.train.shield import ShieldStats

    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.3).unwrapped
    env.reset(seed=0)
    stats = ShieldStats()
    from sherlearn.env.vessel_env import action_bound

    push = np.zeros(12, np.float32)
    push[0] = action_bound()[0]  # full speed sideways: the shield must act
    for _ in range(30):
        _, r, term, trunc, info = env.step(push)
        stats.count(info, r, term or trunc)
    assert stats.steps == 30 and stats.intervened["right"] > 0
