"""lerobot's own trainer on a default (state-only) ``sherlearn record`` dataset, unchanged:
``lerobot-train --policy.type=act|diffusion`` as a subprocess (offline, CPU, tiny model, three
steps), then its ``pretrained_model`` folder through ``sherlearn eval`` (the safety layer in
the loop, as for every policy)."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sherlearn.cli import main

STEPS = 3
TINY = {  # lerobot's own flags, model sizes cut to seconds on a CPU
    "act": ["--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
            "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1",
            "--policy.n_vae_encoder_layers=1", "--policy.latent_dim=8",
            "--policy.chunk_size=8", "--policy.n_action_steps=4"],
    "diffusion": ["--policy.down_dims=[16,32]", "--policy.diffusion_step_embed_dim=16",
                  "--policy.horizon=8", "--policy.n_action_steps=4",
                  "--policy.num_train_timesteps=10", "--policy.num_inference_steps=2",
                  "--policy.noise_scheduler_type=DDIM"],
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("lrcli") / "demos"
    assert main(["record", "--episodes", "2", "--root", str(root), "--episode-time-s", "0.6",
                 "--no-log", "--no-keyboard", "--no-progress"]) == 0
    return root


def _lerobot_train(dataset: Path, kind: str, out: Path) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("lerobot-train")
    assert exe.is_file(), f"lerobot's console script not found next to {sys.executable}"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1",
           "WANDB_MODE": "disabled", "CUDA_VISIBLE_DEVICES": "",
           "HF_LEROBOT_HOME": str(out.parent / "lerobot_home")}
    argv = [str(exe), f"--dataset.repo_id=local/{dataset.name}", f"--dataset.root={dataset}",
            f"--policy.type={kind}", "--policy.device=cpu", "--policy.push_to_hub=false",
            "--policy.pretrained_backbone_weights=null", *TINY[kind],
            f"--steps={STEPS}", "--batch_size=4", "--num_workers=0", f"--save_freq={STEPS}",
            "--log_freq=1", "--wandb.enable=false", f"--output_dir={out}"]
    return subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize("kind", ["act", "diffusion"])
def test_lerobot_train_runs_on_a_default_recording_and_sherlearn_evaluates_it(
        recording: Path, tmp_path: Path, kind: str) -> None:
    info = json.loads((recording / "meta" / "info.json").read_text())
    assert not any(ft["dtype"] in ("image", "video") for ft in info["features"].values())

    proc = _lerobot_train(recording, kind, tmp_path / "run")
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    losses = [float(m) for m in re.findall(r"step:\d+ .*?loss:([-\d.eE+naif]+)", proc.stderr
                                           + proc.stdout)]
    assert len(losses) == STEPS and all(math.isfinite(v) for v in losses), losses

    model = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    cfg = json.loads((model / "config.json").read_text())
    assert cfg["type"] == kind
    assert cfg["input_features"]["observation.environment_state"]["type"] == "ENV"
    assert cfg["input_features"]["observation.environment_state"]["shape"] == [4]

    out = tmp_path / "eval"
    assert main(["eval", "--policy", str(model), "--episodes", "1", "--time-limit-s", "0.3",
                 "--version", "v1",  # the recording's world (its observation.vision)
                 "--workers", "1", "--no-figures", "--output", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["episodes"] == 1 and doc["condition"]["safety"] == "barrier"
    ep = doc["per_episode"][0]
    assert ep["completion_time_s"] == pytest.approx(0.3, abs=0.02)  # ran to the time limit
    assert math.isfinite(doc["arms"]["right"]["sclera_force_max_mN"]["max"])
