"""Supervised training entry point: a dataset folder in, a checkpoint folder out."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.policies.data import ACTION_KEY, DEFAULT_INPUTS, load_columns
from sherlearn.policies.training import TrainConfig, TrainResult, fit, seed_everything

DEFAULTS: dict[str, dict[str, Any]] = {
    "bc": {"steps": 5000, "batch_size": 256, "lr": 1e-3},
    "act": {"steps": 3000, "batch_size": 32, "lr": 1e-4},
    "diffusion": {"steps": 3000, "batch_size": 64, "lr": 1e-4},
}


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


def _given(value: Any, default: Any) -> Any:
    """The flag's value if it was given (0 included: refused by the config, not replaced)."""
    return default if value is None else value


def train_supervised(args: Any) -> SupervisedReport:
    """``sherlearn train --policy bc|act|diffusion`` (``args`` as the command parses them)."""
    kind = args.policy
    d = DEFAULTS[kind]
    if args.resume and not (Path(args.output) / "config.json").is_file():
        raise ConfigError(f"--resume: {args.output} holds no checkpoint to resume")
    if args.resume:
        from sherlearn.policies.checkpoint import read_config

        prev = read_config(args.output)
        if prev.get("kind") != kind:
            raise ConfigError(f"--resume: {args.output} holds a {prev.get('kind')!r} checkpoint, "
                              f"not {kind!r}")
    cfg = TrainConfig(steps=_given(args.steps, d["steps"]),
                      batch_size=_given(args.batch_size, d["batch_size"]),
                      lr=_given(args.lr, d["lr"]), seed=args.seed, save_every=args.save_every,
                      cosine=getattr(args, "schedule", "cosine") == "cosine")
    seed_everything(args.seed)  # the same initial weights in every process
    keys: tuple[str, ...] = (*DEFAULT_INPUTS, ACTION_KEY)
    cols = load_columns(args.dataset, keys)
    if args.fps:
        if args.fps > cols.fps or cols.fps % args.fps:
            raise ConfigError(f"--fps must divide the dataset's {cols.fps} fps, got {args.fps}")
        cols = cols.subsample(cols.fps // args.fps)
    if kind == "bc":
        from sherlearn.policies.bc import BCConfig, BCLearner

        chunk = args.chunk or 1
        learner: Any = BCLearner(cols, BCConfig(chunk=chunk,
                                                n_action_steps=args.n_action_steps or 1))
    else:
        from sherlearn.policies.lerobot_policies import LerobotLearner

        learner = LerobotLearner.create(kind, cols, chunk=args.chunk,
                                        n_action_steps=args.n_action_steps, images=args.images,
                                        temporal_ensemble=getattr(args, "temporal_ensemble", None))
    result = fit(learner, cfg, args.output, resume=args.resume, progress=not args.no_progress)
    return SupervisedReport(kind, Path(args.output), result, cols.num_frames, cols.num_episodes)
