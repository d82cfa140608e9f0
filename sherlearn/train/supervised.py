"""Supervised training entry point: a dataset folder in, a checkpoint folder out."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.policies.specs import ACTION_KEY, DEFAULT_INPUTS
from sherlearn.train.config import ModelOptions, TrainConfig, default_val_episodes
from sherlearn.train.data import Columns, compose_columns, load_columns
from sherlearn.train.loop import TrainResult, fit, seed_everything
from sherlearn.train.open_loop import OpenLoop, Validation


@dataclass
class SupervisedReport:
    kind: str
    output: Path
    result: TrainResult
    frames: int
    episodes: int
    open_loop: OpenLoop | None = None  # the held-out episodes' error at the end

    def summary(self) -> str:
        r = self.result
        line = (f"trained {self.kind} on {self.frames} frames ({self.episodes} episodes): "
                f"{r.steps} steps, loss {r.first_loss:.4f} -> {r.last_loss:.4f}, "
                f"{r.wall_s:.1f} s, {r.samples_per_s:.0f} samples/s on {r.num_processes} "
                f"process(es); checkpoint in {self.output}/")
        if self.open_loop is None:
            return line
        beats = self.open_loop.beats_baseline()
        return (f"{self.open_loop.table()}\nbeats the mean action: "
                f"{', '.join(f'{g} {b}' for g, b in beats.items())} (open_loop.json, "
                f"open_loop.png in {self.output}/)\n{line}")


def _check_resume(output: Path, kind: str) -> None:
    if not (output / "config.json").is_file():
        raise ConfigError(f"--resume: {output} holds no checkpoint to resume")
    from sherlearn.policies.checkpoint import read_config

    prev = read_config(output)
    if prev.get("kind") != kind:
        raise ConfigError(f"--resume: {output} holds a {prev.get('kind')!r} checkpoint, "
                          f"not {kind!r}")


def _columns(dataset: str | Path, fps: int | None, privileged: bool = False,
             extra: tuple[str, ...] = (), std_floor: bool = False) -> Columns:
    """The dataset's columns with the policy's inputs composed (:mod:`sherlearn.policies.inputs`):
    without the simulator's waypoint unless ``privileged``, with observation.vision if present."""
    from sherlearn.policies.inputs import select_inputs
    from sherlearn.policies.specs import VISION_KEY

    cols = load_columns(dataset, (*DEFAULT_INPUTS, ACTION_KEY), optional=(VISION_KEY, *extra))
    cols = compose_columns(cols, select_inputs(cols.specs, privileged, extra))
    if std_floor:
        from sherlearn.policies.inputs import floor_stats

        stats = dict(cols.stats)
        for key in (k for k in stats if k != ACTION_KEY):
            names = cols.specs[key].names
            if names:
                stats[key] = floor_stats(stats[key], tuple(names))
        cols = replace(cols, stats=stats)
    if fps:
        if fps > cols.fps or cols.fps % fps:
            raise ConfigError(f"--fps must divide the dataset's {cols.fps} fps, got {fps}")
        cols = cols.subsample(cols.fps // fps)
    return cols


def _warn_without_vision(cols: Columns, dataset: str | Path) -> None:
    """One line (main process) when the inputs hold neither vision nor the waypoint."""
    from sherlearn.policies.inputs import NO_VISION_WARNING
    from sherlearn.policies.specs import VISION_KEY

    sel = cols.selection
    if sel is not None and VISION_KEY not in sel.keys and not sel.privileged \
            and os.environ.get("RANK", "0") == "0":
        print(NO_VISION_WARNING.format(root=dataset), file=sys.stderr)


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
                                 temporal_ensemble=model.temporal_ensemble,
                                 action_norm=model.action_norm)


def train_supervised(kind: str, dataset: str | Path, output: str | Path, cfg: TrainConfig,
                     model: ModelOptions | None = None, fps: int | None = None,
                     resume: bool = False, progress: bool = True, privileged: bool = False,
                     extra_inputs: tuple[str, ...] = (), std_floor: bool = False
                     ) -> SupervisedReport:
    """``sherlearn train --policy bc|act|diffusion``: ``cfg.steps`` steps on ``dataset``
    (subsampled to ``fps`` if given), the checkpoint in ``output``; ``privileged``: the
    whole observation.state (the simulator's waypoint) among the inputs; ``extra_inputs``:
    observation features a real pair also has, appended to the model's state; ``std_floor``:
    each input's std raised to its floor (:data:`sherlearn.policies.inputs.STD_FLOORS`)."""
    output = Path(output)
    if resume:
        _check_resume(output, kind)
    seed_everything(cfg.seed)  # the same initial weights in every process
    cols = _columns(dataset, fps, privileged, tuple(extra_inputs), std_floor)
    n_val = default_val_episodes(cols.num_episodes) if cfg.val_episodes is None \
        else cfg.val_episodes
    cols, val_eps, val_rows = cols.hold_out(n_val)
    _warn_without_vision(cols, dataset)
    learner = make_learner(kind, cols, model or ModelOptions())
    validation = Validation(learner, val_rows, val_eps, output, cfg.seed) if val_eps else None
    extra = {"validation": {"episodes": val_eps, "frames": int(val_rows.size)}}
    result = fit(learner, cfg, output, resume=resume, progress=progress, extra_config=extra,
                 on_save=validation)
    trained = cols.num_frames - int(val_rows.size)
    return SupervisedReport(kind, output, result, trained, cols.num_episodes - len(val_eps),
                            validation.last if validation else None)
