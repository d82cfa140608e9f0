"""The supervised training loop shared by ``bc``, ``act`` and ``diffusion``.

    Windows.sample(step, rank) -> batch --learner.loss--> accelerator.backward -> optimizer
                                       every save_every steps and at the end: checkpoint

Distribution is accelerate's, as in lerobot's trainer: under ``accelerate launch
--num_processes N`` each process draws its own batch (seeded by seed, rank and step), the model
is wrapped for data-parallel gradient averaging, and only the main process writes. Without a
launcher it is one process. Determinism: a seed fixes the initial weights (same on every rank),
the batches and dropout; resuming restores the step, the optimizer, the scheduler and the RNG,
so ``--steps 20`` equals ``--steps 10`` followed by ``--resume --steps 20``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from sherlearn.errors import CheckpointError, ConfigError
from sherlearn.policies import checkpoint as ckpt
from sherlearn.train.config import TrainConfig


class Learner(Protocol):
    """A model plus its data; ``module(batch)`` returns ``(loss, info)`` as lerobot's policies'
    ``forward`` does, and ``module`` holds every tensor the checkpoint needs."""

    module: nn.Module

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]: ...

    def checkpoint_config(self) -> dict[str, Any]: ...


@dataclass
class TrainResult:
    steps: int
    first_loss: float
    last_loss: float
    wall_s: float
    samples_per_s: float
    num_processes: int
    losses: list[float] = field(default_factory=list)


def seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - third-party code draws from the global RNG
    torch.manual_seed(seed)


def _lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    def f(step: int) -> float:
        if step < cfg.warmup_steps:
            return (step + 1) / (cfg.warmup_steps + 1)
        if not cfg.cosine:
            return 1.0
        frac = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
        return 0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, frac)))
    return f


def fit(learner: Learner, cfg: TrainConfig, output: str | Path, resume: bool = False,
        extra_config: dict[str, Any] | None = None, optimizer: torch.optim.Optimizer | None = None,
        progress: bool = True, on_save: Callable[[int], None] | None = None) -> TrainResult:
    """Train ``learner`` for ``cfg.steps`` steps in total and write the checkpoint to ``output``;
    ``on_save(step)`` runs in the main process after each checkpoint (the held-out error)."""
    from accelerate import Accelerator
    from tqdm import tqdm

    output = Path(output)
    acc = Accelerator(cpu=not torch.cuda.is_available())
    module = learner.module
    opt = optimizer or torch.optim.AdamW(
        [p for p in module.parameters() if p.requires_grad], lr=cfg.lr,
        weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(cfg))
    start, losses = 0, list[float]()
    if resume:
        start, losses = _restore(output, module, opt, sched)
        if start >= cfg.steps:
            raise ConfigError(f"{output} is already at step {start}; pass --steps > {start} to "
                              f"train further")
    model, opt = acc.prepare(module, opt)
    config = {**learner.checkpoint_config(),
              "train": {**asdict(cfg), "num_processes": acc.num_processes}, **(extra_config or {})}
    bar = tqdm(range(start, cfg.steps), initial=start, total=cfg.steps, desc="train",
               disable=not (progress and acc.is_main_process), dynamic_ncols=True)
    t0, ema = time.perf_counter(), None
    model.train()
    for step in bar:
        value, info = _step(learner, model, acc, opt, sched, cfg, step)
        losses.append(value)
        ema = value if ema is None else 0.95 * ema + 0.05 * value
        if step % cfg.log_every == 0 or step == cfg.steps - 1:
            bar.set_postfix(loss=f"{ema:.4f}", **{k: f"{v:.3g}" for k, v in info.items()})
        if cfg.save_every and (step + 1) % cfg.save_every == 0 and step + 1 < cfg.steps:
            _save(acc, output, config, module, opt, sched, step + 1, losses)
            if on_save is not None and acc.is_main_process:
                paused = time.perf_counter()
                on_save(step + 1)
                t0 += time.perf_counter() - paused  # not training time
    bar.close()
    wall = time.perf_counter() - t0
    _save(acc, output, config, module, opt, sched, cfg.steps, losses)
    if on_save is not None and acc.is_main_process:
        on_save(cfg.steps)
    acc.wait_for_everyone()
    result = _result(cfg, start, losses, wall, acc.num_processes)
    if acc.is_main_process:
        _write_log(output, result)
    return result


def _step(learner: Learner, model: Any, acc: Any, opt: Any, sched: Any, cfg: TrainConfig,
          step: int) -> tuple[float, dict[str, float]]:
    """One optimizer step on this process's batch (seeded by seed, rank and step)."""
    rank = acc.process_index
    rng = np.random.default_rng([cfg.seed, rank, step])
    torch.manual_seed(cfg.seed * 1_000_003 + step * 97 + rank)
    batch = {k: v.to(acc.device) for k, v in learner.sample(rng, cfg.batch_size).items()}
    loss, info = model(batch)  # through the DDP wrapper, so gradients are averaged
    opt.zero_grad(set_to_none=True)
    acc.backward(loss)
    if cfg.grad_clip_norm > 0:
        acc.clip_grad_norm_(model.parameters(), cfg.grad_clip_norm)
    opt.step()
    sched.step()
    return float(loss.detach()), info


def _result(cfg: TrainConfig, start: int, losses: list[float], wall: float, world: int
            ) -> TrainResult:
    done = cfg.steps - start
    result = TrainResult(cfg.steps, losses[0] if losses else math.nan,
                         float(np.mean(losses[-20:])) if losses else math.nan, wall,
                         done * cfg.batch_size * world / max(wall, 1e-9), world)
    result.losses = losses
    return result


def _write_log(output: Path, result: TrainResult) -> None:
    losses = result.losses
    (output / "train_log.json").write_text(json.dumps({
        **{k: v for k, v in asdict(result).items() if k != "losses"},
        "loss_first_20": float(np.mean(losses[:20])), "loss_last_20": result.last_loss,
        "loss_every_25": losses[::25]}, indent=1))


def _save(acc: Any, output: Path, config: dict[str, Any], module: nn.Module,
          opt: torch.optim.Optimizer, sched: Any, step: int, losses: list[float]) -> None:
    acc.wait_for_everyone()
    if not acc.is_main_process:
        return
    tensors, meta = ckpt.optimizer_to_flat(_unwrap_opt(opt))
    tensors["rng.torch"] = torch.get_rng_state()
    state = {"step": step, "optimizer": meta, "scheduler": sched.state_dict(),
             "losses": losses}
    ckpt.save_checkpoint(output, {**config, "step": step}, module, (tensors, state))


def _unwrap_opt(opt: Any) -> torch.optim.Optimizer:
    inner: torch.optim.Optimizer = getattr(opt, "optimizer", opt)
    return inner


def _restore(output: Path, module: nn.Module, opt: torch.optim.Optimizer, sched: Any
             ) -> tuple[int, list[float]]:
    ckpt.read_config(output)
    ckpt.load_weights(output, module)
    st = ckpt.load_training_state(output)
    if st is None:
        raise CheckpointError(f"{output} has weights but no training state to resume from "
                              f"({ckpt.STATE}); train afresh without --resume")
    tensors, meta = st
    ckpt.optimizer_from_flat(opt, tensors, meta["optimizer"])
    sched.load_state_dict(meta["scheduler"])
    return int(meta["step"]), list(meta.get("losses", []))
