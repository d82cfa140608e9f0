"""Checkpoints: safetensors + JSON, never unpickled; feature mismatches refused by name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from _policy_data import record_scripted

from sherlearn.cli import main
from sherlearn.errors import CheckpointError
from sherlearn.features import STATE_NAMES
from sherlearn.policies.loader import load_policy


@pytest.fixture(scope="module")
def bc_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ckpt")
    data = record_scripted(root / "demos", [0, 1], time_limit_s=1.0)
    out = root / "bc"
    assert main(["train", "--dataset", str(data), "--policy", "bc", "--output", str(out),
                 "--steps", "30", "--chunk", "4", "--n-action-steps", "2", "--no-progress"]) == 0
    return out


def _obs(rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
    import gymnasium as gym

    import sherlearn.env  # noqa: F401

    env = gym.make("sherlearn/VesselFollowing-v0").unwrapped
    obs, _ = env.reset(seed=3)
    return obs


def test_files_are_safetensors_and_json(bc_ckpt: Path) -> None:
    names = sorted(p.name for p in bc_ckpt.iterdir())
    assert "config.json" in names and "model.safetensors" in names
    assert not [n for n in names if n.endswith((".pt", ".pth", ".pkl", ".bin", ".zip"))]
    cfg = json.loads((bc_ckpt / "config.json").read_text())
    assert cfg["kind"] == "bc" and cfg["format"] == "sherlearn-policy"
    assert cfg["features"]["inputs"]["observation.state"]["shape"] == [len(STATE_NAMES)]
    from safetensors.torch import load_file

    keys = load_file(str(bc_ckpt / "model.safetensors"))
    assert any(k.startswith("norm.") for k in keys), "the normalisation travels with the weights"


def test_loading_never_unpickles(bc_ckpt: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pickle

    def refuse(*_a: object, **_k: object) -> None:
        raise AssertionError("a checkpoint must never be unpickled")

    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    policy = load_policy(bc_ckpt)
    policy.reset()
    act = policy(_obs())
    assert act.shape == (12,) and act.dtype == np.float32 and np.all(np.isfinite(act))


def test_roundtrip_matches_trained_model(bc_ckpt: Path) -> None:
    from sherlearn.policies.bc import build
    from sherlearn.policies.checkpoint import load_weights, read_config

    model, _ = build(read_config(bc_ckpt))
    load_weights(bc_ckpt, model)
    obs = _obs()
    policy = load_policy(bc_ckpt)
    model_obs = policy.compose(obs)  # the state without the simulator's waypoint
    assert model_obs["observation.state"].shape == (24,)
    batch = {k: torch.as_tensor(model_obs[k])[None] for k in model.cfg.inputs}
    direct = model.predict(batch)[0].detach().numpy()
    policy.reset()
    first, second = policy(obs), policy(obs)  # n_action_steps=2: the chunk's first two actions
    np.testing.assert_allclose(first, direct[0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(second, direct[1], rtol=1e-6, atol=1e-9)


def test_features_mismatch_is_refused_naming_it(bc_ckpt: Path, tmp_path: Path) -> None:
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(bc_ckpt, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["features"]["inputs"]["observation.state"]["shape"] = [28]
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"observation\.state.*\(28,\).*\(33,\)"):
        load_policy(bad)
    # the legacy state (before the sclera force was appended) is a prefix, but its names must
    # be the prefix's
    cfg["features"]["inputs"]["observation.state"]["shape"] = [29]
    cfg["features"]["inputs"]["observation.state"]["names"] = list(STATE_NAMES[1:30])
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"observation\.state.*\(29,\).*\(33,\)"):
        load_policy(bad)
    # names differ
    cfg["features"]["inputs"]["observation.state"]["shape"] = [33]
    cfg["features"]["inputs"]["observation.state"]["names"] = list(STATE_NAMES)
    names = cfg["features"]["inputs"]["observation.sclera_force"]["names"]
    cfg["features"]["inputs"]["observation.sclera_force"]["names"] = names[::-1]
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"observation\.sclera_force.*names differ"):
        load_policy(bad)
    # an environment without a feature the policy needs, given as eval gives it
    from sherlearn.evaluate import env_features

    env = {k: v for k, v in env_features().items() if k != "observation.sclera_force"}
    with pytest.raises(CheckpointError, match=r"observation\.sclera_force.*not in"):
        load_policy(bc_ckpt, env)
    load_policy(bc_ckpt, env_features())  # the real one is accepted


def test_not_a_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no config.json"):
        load_policy(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"format": "sherlearn-policy", "kind": "x"}))
    (tmp_path / "model.safetensors").write_bytes(b"")
    with pytest.raises(CheckpointError, match="known kinds"):
        load_policy(tmp_path)


def test_wrong_observation_shape_at_run_time(bc_ckpt: Path) -> None:
    policy = load_policy(bc_ckpt)
    obs = _obs()
    obs["observation.sclera_force"] = np.zeros(3, np.float32)
    with pytest.raises(CheckpointError, match=r"observation\.sclera_force.*\(3,\)"):
        policy(obs)


def test_targets_are_the_nominal_action_not_the_applied_twist(bc_ckpt: Path) -> None:
    """The policy learns what the demonstrator asked for; the shield stays in the env."""
    from safetensors.torch import load_file

    from sherlearn.features import ACTION_FEATURE
    from sherlearn.train.data import load_columns

    cfg = json.loads((bc_ckpt / "config.json").read_text())
    assert cfg["features"]["action"]["names"] == list(ACTION_FEATURE.names)
    cols = load_columns(cfg["dataset"]["root"], ("action", "safety.applied_twist"))
    w = load_file(str(bc_ckpt / "model.safetensors"))
    np.testing.assert_allclose(w["norm.action_mean"].numpy(), cols.stats["action"]["mean"])
    assert not np.allclose(cols.stats["action"]["mean"], cols.stats["safety.applied_twist"]["mean"])


def test_accepts_the_envs_observation_space(bc_ckpt: Path) -> None:
    import gymnasium as gym

    import sherlearn.env  # noqa: F401

    env = gym.make("sherlearn/VesselFollowing-v0").unwrapped
    policy = load_policy(bc_ckpt, env.observation_space)
    assert policy.kind == "bc" and set(policy.inputs) == {"observation.state",
                                                           "observation.sclera_force"}
