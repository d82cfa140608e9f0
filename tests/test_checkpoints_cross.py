"""Checkpoints cross between sherlearn and lerobot, both ways.

* sherlearn's ``act`` / ``diffusion`` checkpoints are in lerobot's layout: lerobot's
  ``ACTPolicy.from_pretrained`` / ``DiffusionPolicy.from_pretrained`` and its processors load
  them and act exactly as sherlearn's loader does.
* a folder written as ``lerobot-train`` writes ``pretrained_model`` (``policy.save_pretrained``
  and the processors' ``save_pretrained``) loads with sherlearn's ``load_policy`` (kind
  ``lerobot:<type>``) and acts as lerobot's own pipeline does; features are checked.
* what came before: a checkpoint of the plain layout and a dataset without
  ``observation.environment_state`` still load, train and act.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from _policy_data import record_scripted
from safetensors.torch import load_file, save_file

import sherlearn  # noqa: F401 - registers the environment
from sherlearn.cli import main
from sherlearn.errors import CheckpointError
from sherlearn.evaluate import env_features
from sherlearn.features import ENV_STATE_KEY
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.policies.loader import load_policy

TINY = ["--steps", "2", "--batch-size", "4", "--chunk", "8", "--n-action-steps", "4",
        "--no-progress"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_scripted(tmp_path_factory.mktemp("cross") / "demos", [0, 1], time_limit_s=0.5)


@pytest.fixture(scope="module")
def trained(demos: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for kind in ("act", "diffusion"):
        folder = tmp_path_factory.mktemp("ckpt") / kind
        assert main(["train", "--dataset", str(demos), "--policy", kind, "--output", str(folder),
                     *TINY]) == 0
        out[kind] = folder
    folder = tmp_path_factory.mktemp("ckpt") / "diffusion_q"  # lerobot's QUANTILES action
    assert main(["train", "--dataset", str(demos), "--policy", "diffusion", "--output",
                 str(folder), "--action-norm", "quantiles", *TINY]) == 0
    out["diffusion_q"] = folder
    return out


def _lerobot_class(kind: str) -> Any:
    if kind == "act":
        from lerobot.policies.act.modeling_act import ACTPolicy

        return ACTPolicy
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    return DiffusionPolicy


def _lerobot_pipeline(folder: Path, policy: Any, compose: Any = None) -> Any:
    """lerobot's own acting path: preprocessor -> select_action -> postprocessor; ``compose``:
    the checkpoint's input selection (its OBS_STATE from the observation's features)."""
    from lerobot.policies.factory import make_pre_post_processors

    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(folder))

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        obs = compose(obs) if compose is not None else obs
        batch = {k: torch.from_numpy(obs[k])[None] for k in policy.config.input_features}
        with torch.no_grad():
            return post(policy.select_action(pre(batch)))[0].numpy()

    return act


def _same_actions(a: Any, b: Any, reset_a: Any, reset_b: Any, steps: int = 6) -> float:
    """Largest difference of two policies' actions along one episode (``a`` drives)."""
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.5).unwrapped
    obs, _ = env.reset(seed=3)
    reset_a()
    reset_b()
    worst = 0.0
    for _ in range(steps):  # crosses a replanning boundary (n_action_steps 4)
        torch.manual_seed(7)
        x = a(obs)
        torch.manual_seed(7)  # diffusion draws its noise from torch's global generator
        y = b(obs)
        assert x.shape == y.shape == (12,)
        worst = max(worst, float(np.abs(x - y).max()))
        obs, *_ = env.step(x)
    return worst


@pytest.mark.parametrize("name", ["act", "diffusion", "diffusion_q"])
def test_sherlearn_checkpoint_loads_with_lerobots_from_pretrained(demos: Path,
                                                                 trained: dict[str, Path],
                                                                 name: str) -> None:
    folder, kind = trained[name], name.removesuffix("_q")
    cfg = json.loads((folder / "config.json").read_text())
    assert cfg["type"] == kind
    if name == "diffusion_q":  # lerobot's own mode, on the dataset's q01 / q99
        assert cfg["normalization_mapping"]["ACTION"] == "QUANTILES"
        got = load_file(str(folder / "policy_postprocessor_step_0_unnormalizer_processor"
                                     ".safetensors"))
        want = json.loads((demos / "meta" / "stats.json").read_text())["action"]
        for q in ("q01", "q99"):  # ours carry a 1e-5 eps on the half-range
            np.testing.assert_allclose(got[f"action.{q}"].numpy(), want[q], rtol=0, atol=2e-5)
    theirs = _lerobot_class(kind).from_pretrained(folder)
    ours = load_policy(folder)
    assert ours.kind == kind
    mine = ours._actor.module.policy.state_dict()
    got = theirs.state_dict()
    assert set(got) == set(mine)
    assert all(torch.equal(got[k], mine[k]) for k in got)
    theirs.eval()
    act = _lerobot_pipeline(folder, theirs, ours.compose)
    # ACT: the same arithmetic, bit for bit; diffusion: min/max = mid -/+ half-range rounds in
    # float32 and ten denoising steps carry it (5e-7 m/s measured; actions are ~5e-3)
    tol = {"act": 1e-9, "diffusion": 2e-6}[kind]
    assert _same_actions(ours, act, ours.reset, theirs.reset) < tol


def _lerobot_written(demos: Path, folder: Path) -> Path:
    """What lerobot-train's save_checkpoint writes into pretrained_model, from lerobot's own
    factories (make_policy on the dataset's metadata, the processors on its stats)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    meta = LeRobotDatasetMetadata("local/demos", root=demos)
    cfg = ACTConfig(device="cpu", push_to_hub=False, dim_model=32, n_heads=2,
                    dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1,
                    n_vae_encoder_layers=1, latent_dim=8, chunk_size=8, n_action_steps=4,
                    pretrained_backbone_weights=None)
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    policy.save_pretrained(folder)
    pre.save_pretrained(folder)
    post.save_pretrained(folder)
    return folder


def test_lerobot_pretrained_model_acts_in_sherlearn_as_in_lerobot(demos: Path,
                                                                  tmp_path: Path) -> None:
    folder = _lerobot_written(demos, tmp_path / "pretrained_model")
    ours = load_policy(folder, env_features())
    assert ours.kind == "lerobot:act"
    assert ENV_STATE_KEY in ours.inputs and "observation.state" in ours.inputs
    from lerobot.policies.act.modeling_act import ACTPolicy

    theirs = ACTPolicy.from_pretrained(folder)
    theirs.eval()
    assert _same_actions(ours, _lerobot_pipeline(folder, theirs), ours.reset, theirs.reset) \
        < 1e-9


def test_lerobot_pretrained_model_is_checked_against_the_environment(demos: Path,
                                                                     tmp_path: Path) -> None:
    folder = _lerobot_written(demos, tmp_path / "pretrained_model")
    cfg = json.loads((folder / "config.json").read_text())
    cfg["input_features"]["observation.state"]["shape"] = [7]
    (folder / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"'observation.state' has shape \(7,\)"):
        load_policy(folder, env_features())
    (folder / "policy_preprocessor.json").unlink()
    with pytest.raises(CheckpointError, match="without its processors"):
        load_policy(folder, env_features())


def test_plain_layout_checkpoint_from_before_still_loads(trained: dict[str, Path],
                                                         tmp_path: Path) -> None:
    """The layout of sherlearn's ACT checkpoints before lerobot's: one config.json with our
    format, one model.safetensors with the module's ``policy.*`` and ``norm.*`` tensors."""
    new = trained["act"]
    old = tmp_path / "old_act"
    old.mkdir()
    cfg = json.loads((new / "sherlearn.json").read_text())
    cfg.pop("layout")
    (old / "config.json").write_text(json.dumps(cfg))
    tensors = {f"policy.{k}": v for k, v in load_file(str(new / "model.safetensors")).items()}
    tensors.update(load_file(str(new / "normalization.safetensors")))
    save_file(tensors, str(old / "model.safetensors"))
    before, now = load_policy(old), load_policy(new)
    assert _same_actions(before, now, before.reset, now.reset) == 0.0
    # and it resumes into lerobot's layout
    for name in ("training_state.safetensors", "training_state.json"):
        shutil.copy(new / name, old / name)
    assert main(["train", "--dataset", str(cfg["dataset"]["root"]), "--policy", "act",
                 "--output", str(old), *TINY[2:], "--steps", "3", "--resume"]) == 0
    assert json.loads((old / "config.json").read_text())["type"] == "act"
    assert json.loads((old / "sherlearn.json").read_text())["step"] == 3


def test_dataset_without_environment_state_trains_and_evaluates(tmp_path: Path) -> None:
    """A recording from before ``observation.environment_state``: sherlearn's trainer reads
    ``observation.sclera_force`` as before and eval runs the result."""
    from sherlearn.record import EpisodeWriter, dataset_features
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    root = tmp_path / "old_demos"
    feats = {k: v for k, v in dataset_features().items() if k != ENV_STATE_KEY}
    writer = EpisodeWriter.create(root, fps=CONTROL_RATE_HZ, features=feats, checkpoint_every=2)
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.5).unwrapped
    for seed in (0, 1):
        frames: list[dict[str, Any]] = []
        trace = run_episode(env, ScriptedSurgeon(), seed=seed,
                            on_frame=lambda f, _i, fr=frames: fr.append(f))
        for f in frames:
            writer.add_frame({k: v for k, v in f.items() if k != ENV_STATE_KEY}, trace.task)
        writer.save_episode({"seed": seed})
    writer.finalize()
    info = json.loads((root / "meta" / "info.json").read_text())
    assert ENV_STATE_KEY not in info["features"]
    for kind in ("bc", "act"):
        out = tmp_path / kind
        extra = TINY if kind == "act" else ["--steps", "2", "--no-progress"]
        assert main(["train", "--dataset", str(root), "--policy", kind, "--output", str(out),
                     *extra]) == 0
        assert main(["eval", "--policy", str(out), "--episodes", "1", "--time-limit-s", "0.2",
                     "--workers", "1", "--no-figures", "--output", str(tmp_path / f"ev_{kind}")]
                    ) == 0
