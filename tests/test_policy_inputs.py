"""A policy's inputs: what a real robot has unless trained with --privileged.

Pinned against independent sources: the simulator's own observation (the privileged elements
perturbed), lerobot's meta/stats.json read as JSON, lerobot's ACTPolicy.from_pretrained."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sherlearn  # noqa: F401 - registers the environment
from sherlearn.cli import main
from sherlearn.errors import CheckpointError, ConfigError
from sherlearn.features import (
    LEGACY_STATE_DIM,
    PRIVILEGED_STATE_NAMES,
    STATE_FORCE_NAMES,
    STATE_NAMES,
    VISION_FEATURE,
    VISION_NAMES,
)
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.policies.inputs import check_deployable, needs_privileged
from sherlearn.policies.loader import load_policy

TINY = ["--steps", "3", "--batch-size", "8", "--chunk", "8", "--n-action-steps", "2",
        "--no-progress"]
PRIV = [STATE_NAMES.index(n) for n in PRIVILEGED_STATE_NAMES]


def _vision(frame: dict[str, Any]) -> np.ndarray:
    """Stand-in vision values (finite, varying along the episode) for a v0 recording."""
    s = frame["observation.state"]
    return np.concatenate([s[:8] * 10.0, [1.0, 0.5]]).astype(np.float32)


def record(root: Path, vision: bool, seeds: tuple[int, ...] = (0, 1)) -> Path:
    from sherlearn.record import EpisodeWriter, dataset_features
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    feats = dict(dataset_features())
    if vision:
        feats[VISION_FEATURE.key] = VISION_FEATURE.lerobot()
    writer = EpisodeWriter.create(root, fps=CONTROL_RATE_HZ, features=feats,
                                  checkpoint_every=len(seeds))
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.5).unwrapped
    for seed in seeds:
        frames: list[dict[str, Any]] = []
        trace = run_episode(env, ScriptedSurgeon(), seed=seed,
                            on_frame=lambda f, _i, fr=frames: fr.append(f))
        for f in frames:
            if vision:
                f = {**f, VISION_FEATURE.key: _vision(f)}
            writer.add_frame(f, trace.task)
        writer.save_episode({"seed": seed})
    writer.finalize()
    return root


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("inputs")
    return {"plain": record(root / "plain", vision=False),
            "vision": record(root / "vision", vision=True)}


@pytest.fixture(scope="module")
def ckpts(data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("ckpts")
    out = {}
    for name, dataset, kind, extra in (
            ("bc", "vision", "bc", []), ("bc_priv", "vision", "bc", ["--privileged"]),
            ("act", "vision", "act", []), ("act_priv", "vision", "act", ["--privileged"]),
            ("diffusion", "vision", "diffusion", []),
            ("bc_plain_priv", "plain", "bc", ["--privileged"])):
        out[name] = root / name
        assert main(["train", "--dataset", str(data[dataset]), "--policy", kind, "--output",
                     str(out[name]), *TINY, *extra]) == 0
    return out


def _obs(vision: bool = True) -> dict[str, np.ndarray]:
    env = gym.make("sherlearn/VesselFollowing-v0").unwrapped
    obs, _ = env.reset(seed=3)
    obs = {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}
    if vision:
        obs[VISION_FEATURE.key] = _vision(obs)
    return obs


def _act(policy: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
    import torch

    policy.reset()
    torch.manual_seed(0)  # diffusion's noise
    return np.asarray(policy(obs))


def _perturbed(obs: dict[str, np.ndarray], key: str, idx: list[int]) -> dict[str, np.ndarray]:
    out = {k: v.copy() for k, v in obs.items()}
    out[key][idx] += 3.0
    return out


@pytest.mark.parametrize("name", ["bc", "act", "diffusion"])
def test_default_inputs_ignore_the_waypoint_and_read_vision(ckpts: dict[str, Path],
                                                            name: str) -> None:
    policy = load_policy(ckpts[name])
    assert not policy.privileged
    assert set(policy.inputs) == {"observation.state", "observation.vision",
                                  "observation.sclera_force"}
    obs = _obs()
    base = _act(policy, obs)
    assert np.array_equal(base, _act(policy, _perturbed(obs, "observation.state", PRIV)))
    nan = {k: v.copy() for k, v in obs.items()}
    nan["observation.state"][PRIV] = np.nan  # as on the real pair
    assert np.array_equal(base, _act(policy, nan))
    assert not np.allclose(base, _act(policy, _perturbed(obs, "observation.vision", [0, 1])))
    assert not np.allclose(base, _act(policy, _perturbed(obs, "observation.state", [10, 11])))


@pytest.mark.parametrize("name", ["bc_priv", "act_priv"])
def test_privileged_reads_the_waypoint(ckpts: dict[str, Path], name: str) -> None:
    policy = load_policy(ckpts[name])
    assert policy.privileged
    obs = _obs()
    assert not np.allclose(_act(policy, obs),
                           _act(policy, _perturbed(obs, "observation.state", PRIV)))


def test_selection_is_stored_by_element_name(ckpts: dict[str, Path]) -> None:
    cfg = json.loads((ckpts["act"] / "sherlearn.json").read_text())
    parts = dict((k, names) for k, names in cfg["selection"]["parts"])
    assert parts["observation.state"] == [n for n in STATE_NAMES
                                          if n not in PRIVILEGED_STATE_NAMES + STATE_FORCE_NAMES]
    assert parts["observation.vision"] == list(VISION_NAMES)
    assert cfg["selection"]["privileged"] is False
    lr_cfg = json.loads((ckpts["act"] / "config.json").read_text())  # lerobot's
    assert lr_cfg["input_features"]["observation.state"]["shape"] == [24 + 10]
    priv = json.loads((ckpts["act_priv"] / "sherlearn.json").read_text())
    assert dict(priv["selection"]["parts"])["observation.state"] == [
        n for n in STATE_NAMES if n not in STATE_FORCE_NAMES]  # read as observation.sclera_force


def test_missing_vision_at_run_time_is_one_line(ckpts: dict[str, Path]) -> None:
    policy = load_policy(ckpts["bc"])
    with pytest.raises(CheckpointError, match="observation.vision") as err:
        policy(_obs(vision=False))
    assert "\n" not in str(err.value)


def _meta_stats(dataset: Path) -> dict[str, dict[str, np.ndarray]]:
    doc = json.loads((dataset / "meta" / "stats.json").read_text())
    return {k: {s: np.asarray(v, dtype=np.float32).reshape(-1) for s, v in st.items()
                if s in ("mean", "std", "min", "max")} for k, st in doc.items()}


def _expected_state_stats(dataset: Path, privileged: bool = False) -> dict[str, np.ndarray]:
    st = _meta_stats(dataset)
    keep = [i for i, n in enumerate(STATE_NAMES) if n not in STATE_FORCE_NAMES
            and (privileged or n not in PRIVILEGED_STATE_NAMES)]
    return {s: np.concatenate([st["observation.state"][s][keep], st["observation.vision"][s]])
            for s in ("mean", "std", "min", "max")}


@pytest.mark.parametrize("name", ["bc", "act", "diffusion"])
def test_composed_statistics_are_slices_of_meta_stats(data: dict[str, Path],
                                                      ckpts: dict[str, Path], name: str) -> None:
    want = _expected_state_stats(data["vision"])
    policy = load_policy(ckpts[name])
    module = getattr(policy._actor, "model", None) or policy._actor.module
    mean = module.norm.mean("observation.state").numpy()
    half = module.norm.std("observation.state").numpy() - module.norm.eps
    if name == "diffusion":  # MIN_MAX: mid-range and half-range
        want_mean, want_half = (want["max"] + want["min"]) / 2, (want["max"] - want["min"]) / 2
    else:
        want_mean, want_half = want["mean"], want["std"]
    np.testing.assert_allclose(mean, want_mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(half, want_half, rtol=1e-5, atol=1e-9)


def test_lerobot_from_pretrained_loads_the_composed_checkpoint(ckpts: dict[str, Path]) -> None:
    import torch
    from lerobot.policies.act.modeling_act import ACTPolicy

    theirs = ACTPolicy.from_pretrained(ckpts["act"])
    ours = load_policy(ckpts["act"])
    assert theirs.config.input_features["observation.state"].shape == (34,)
    mine = ours._actor.module.policy.state_dict()
    assert all(torch.equal(v, mine[k]) for k, v in theirs.state_dict().items())


def test_refused_on_the_real_pair(ckpts: dict[str, Path], capsys: pytest.CaptureFixture[str]
                                  ) -> None:
    priv = load_policy(ckpts["bc_priv"])
    with pytest.raises(ConfigError, match="retrain without --privileged"):
        check_deployable(priv, "ros")
    with pytest.raises(ConfigError, match="retrain without --privileged"):
        check_deployable(str(ckpts["act_priv"]), "ros")
    check_deployable(priv, "sim")
    check_deployable(load_policy(ckpts["bc"]), "ros")
    check_deployable(str(ckpts["act"]), "ros")
    capsys.readouterr()
    assert main(["eval", "--robot", "ros", "--agent", f"checkpoint:{ckpts['bc_priv']}",
                 "--episodes", "1", "--no-figures", "--output",
                 str(ckpts["bc_priv"].parent / "ev")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--privileged" in err[0] and str(ckpts["bc_priv"]) in err[0]


def test_checkpoint_from_before_selections_acts_on_the_whole_state(ckpts: dict[str, Path],
                                                                   tmp_path: Path) -> None:
    """A config without a selection (as before): the whole state, as its weights were
    trained; it needs the waypoint. Such checkpoints read the 29-element state of their time
    (before the sclera force was appended to it), the first elements of today's: the privileged
    selection's today, so the same weights stand in for one."""
    import shutil

    old = tmp_path / "old"
    shutil.copytree(ckpts["bc_plain_priv"], old)
    cfg = json.loads((old / "config.json").read_text())
    assert dict(cfg.pop("selection")["parts"])["observation.state"] == list(
        STATE_NAMES[:LEGACY_STATE_DIM])
    cfg["features"]["inputs"]["observation.state"] = {
        "shape": [LEGACY_STATE_DIM], "names": list(STATE_NAMES[:LEGACY_STATE_DIM])}
    (old / "config.json").write_text(json.dumps(cfg))
    assert needs_privileged(cfg)
    before, now = load_policy(old), load_policy(ckpts["bc_plain_priv"])
    assert before.compose is None and before.privileged
    obs = _obs(vision=False)
    assert np.array_equal(_act(before, obs), _act(now, obs))
    with pytest.raises(ConfigError, match="--privileged"):
        check_deployable(before, "ros")


def test_without_vision_warns_once_and_trains(data: dict[str, Path], tmp_path: Path,
                                              capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--dataset", str(data["plain"]), "--policy", "bc", "--output",
                 str(tmp_path / "bc"), "--steps", "2", "--no-progress"]) == 0
    err = [line for line in capfd.readouterr().err.splitlines() if "observation.vision" in line]
    assert len(err) == 1 and "v1" in err[0]
    policy = load_policy(tmp_path / "bc")
    assert set(policy.inputs) == {"observation.state", "observation.sclera_force"}
    obs = _obs(vision=False)
    assert np.array_equal(_act(policy, obs), _act(policy, _perturbed(obs, "observation.state",
                                                                     PRIV)))


def test_a_vision_checkpoint_turns_the_vision_step_on(ckpts: dict[str, Path]) -> None:
    """On the real pair the world's default is no vision step; a checkpoint reading
    observation.vision turns it on there (eval, record: agents.builtin.needs_vision)."""
    from sherlearn.agents.builtin import CheckpointConfig, needs_vision

    assert needs_vision(CheckpointConfig(str(ckpts["bc"])))
    assert needs_vision(CheckpointConfig(str(ckpts["act"])))
    assert not needs_vision(CheckpointConfig(str(ckpts["bc_plain_priv"])))
