"""Supervised training entry point: a dataset folder in, a checkpoint folder out."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.policies.specs import ACTION_KEY, DEFAULT_INPUTS
from sherlearn.train.config import ModelOptions, TrainConfig
from sherlearn.train.data import Columns, compose_columns, load_columns
from sherlearn.train.loop import TrainResult, fit, seed_everything


@dataclass
class SupervisedReport:
    kind: str
    output: Path
    result: TrainResult
    frames: int
    episodes: int

    def summary(self) -> str:
        r = self.result
        return (f"trained {self.kind} on {self.frames} frames ({self.episodes} episodes): "
                f"{r.steps} steps, loss {r.first_loss:.4f} -> {r.last_loss:.4f}, "
                f"{r.wall_s:.1f} s, {r.samples_per_s:.0f} samples/s on {r.num_processes} "
                f"process(es); checkpoint in {self.output}/")


def _check_resume(output: Path, kind: str) -> None:
    if not (output / "config.json").is_file():
        raise ConfigError(f"--resume: {output} holds no checkpoint to resume")
    from sherlearn.policies.checkpoint import read_config

    prev = read_config(output)
    if prev.get("kind") != kind:
        raise ConfigError(f"--resume: {output} holds a {prev.get('kind')!r} checkpoint, "
                          f"not {kind!r}")


def _columns(dataset: str | Path, fps: int | None, privileged: bool = False) -> Columns:
    """The dataset's columns with the policy's inputs composed (:mod:`sherlearn.policies.inputs`):
    without the simulator's waypoint unless ``privileged``, with observation.vision if present."""
    from sherlearn.policies.inputs import NO_VISION_WARNING, select_inputs
    from sherlearn.policies.specs import VISION_KEY

    cols = load_columns(dataset, (*DEFAULT_INPUTS, ACTION_KEY), optional=(VISION_KEY,))
    if VISION_KEY not in cols.arrays and not privileged:
        print(NO_VISION_WARNING.format(root=dataset), file=sys.stderr)
    cols = compose_columns(cols, select_inputs(cols.specs, privileged))
    if fps:
        if fps > cols.fps or cols.fps % fps:
            raise ConfigError(f"--fps must divide the dataset's {cols.fps} fps, got {fps}")
        cols = cols.subsample(cols.fps // fps)
    return cols


def make_learner(kind: str, cols: Columns, model: ModelOptions) -> Any:
    """The learner of ``kind`` (``bc``, ``act``, ``diffusion``) on ``cols``."""
    if kind == "bc":
        from sherlearn.policies.bc import BCConfig
        from sherlearn.train.bc import BCLearner

        return BCLearner(cols, BCConfig(chunk=model.chunk or 1,
                                        n_action_steps=model.n_action_steps or 1))
    from sherlearn.train.lerobot import LerobotLearner

    return LerobotLearner.create(kind, cols, chunk=model.chunk,
                                 n_action_steps=model.n_action_steps, images=model.images,
                                 temporal_ensemble=model.temporal_ensemble)


def train_supervised(kind: str, dataset: str | Path, output: str | Path, cfg: TrainConfig,
                     model: ModelOptions | None = None, fps: int | None = None,
                     resume: bool = False, progress: bool = True, privileged: bool = False
                     ) -> SupervisedReport:
    """``sherlearn train --policy bc|act|diffusion``: ``cfg.steps`` steps on ``dataset``
    (subsampled to ``fps`` if given), the checkpoint in ``output``; ``privileged``: the
    whole observation.state (the simulator's waypoint) among the inputs."""
    output = Path(output)
    if resume:
        _check_resume(output, kind)
    seed_everything(cfg.seed)  # the same initial weights in every process
    cols = _columns(dataset, fps, privileged)
    learner = make_learner(kind, cols, model or ModelOptions())
    result = fit(learner, cfg, output, resume=resume, progress=progress)
    return SupervisedReport(kind, output, result, cols.num_frames, cols.num_episodes)
