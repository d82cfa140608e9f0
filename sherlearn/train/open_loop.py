"""Open-loop action error per chunk slot on held-out episodes.

    held-out rows (every episode of --val-episodes, evenly spaced, at most MAX_WINDOWS)
        --learner.batch(rows): the training windows--> the model's chunk (SI)
        -> per slot k: mean |predicted - recorded| (pads excluded), per arm, linear m/s and
           angular rad/s; beside it the same error of the held-out episodes' mean action

A slot is an offset from the observation's tick: BC and ACT 0..chunk-1 (lerobot's
``action_delta_indices``), diffusion ``1 - n_obs_steps`` .. (its horizon starts at the oldest
observation). ACT's chunk is lerobot's ``predict_action_chunk`` (the VAE's latent at zero, as
at run time); diffusion's horizon is sampled from seeded noise through lerobot's denoiser
(``conditional_sample``, every slot of the horizon, not only the ones executed).

Written to ``OUTPUT/open_loop.json`` (and ``open_loop.png``: error vs slot, matplotlib).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from sherlearn.policies.specs import ACTION_KEY

MAX_WINDOWS = 1024
BATCH = 256
GROUPS: dict[str, slice] = {  # action elements (right then left, vx vy vz wx wy wz)
    "right_linear_m_s": slice(0, 3), "right_angular_rad_s": slice(3, 6),
    "left_linear_m_s": slice(6, 9), "left_angular_rad_s": slice(9, 12)}


@dataclass
class OpenLoop:
    """Per-slot mean absolute errors [SI] on held-out windows, model and mean-action baseline."""

    kind: str
    step: int
    episodes: list[int]
    windows: int
    offsets: list[int]  # the slot's tick relative to the observation
    model: dict[str, list[float]]  # group -> per slot
    baseline: dict[str, list[float]]
    history: list[dict[str, Any]] = field(default_factory=list)

    def beats_baseline(self) -> dict[str, bool]:
        """Per group: the model's error, averaged over slots, is below the baseline's."""
        return {g: float(np.nanmean(self.model[g])) < float(np.nanmean(self.baseline[g]))
                for g in GROUPS}

    def table(self) -> str:
        """A short table: one row per slot (at most 12, evenly spaced), model / baseline."""
        head = "slot  tick  " + "  ".join(f"{g:>24}" for g in GROUPS)
        rows = [f"open-loop |error| on {self.windows} windows of held-out episodes "
                f"{self.episodes} (step {self.step}): model / mean-action baseline", head]
        for k in _shown(len(self.offsets)):
            cells = [f"{self.model[g][k]:11.3e} /{self.baseline[g][k]:11.3e}" for g in GROUPS]
            rows.append(f"{k:4d}  {self.offsets[k]:+4d}  " + "  ".join(cells))
        return "\n".join(rows)

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "groups": list(GROUPS), "beats_baseline": self.beats_baseline()}


def _shown(n: int, most: int = 12) -> list[int]:
    return list(range(n)) if n <= most else sorted({round(i) for i in np.linspace(0, n - 1, most)})


def validation_rows(rows: NDArray[np.int64], most: int = MAX_WINDOWS) -> NDArray[np.int64]:
    """At most ``most`` of ``rows``, evenly spaced (deterministic)."""
    if rows.size <= most:
        return rows
    return rows[np.linspace(0, rows.size - 1, most).round().astype(np.int64)]


@torch.no_grad()
def predict_chunk(learner: Any, batch: dict[str, torch.Tensor], seed: int = 0) -> torch.Tensor:
    """(B, slots, 12) the model's actions [SI] for ``batch`` (the learner's windows)."""
    module = learner.module
    if not hasattr(module, "policy"):  # BC
        out: torch.Tensor = module.predict(batch)
        return out
    norm = module.normalise({k: v for k, v in batch.items() if k != ACTION_KEY})
    policy = module.policy
    if module.kind == "act":
        pred = policy.predict_action_chunk(norm)
    else:
        pred = _diffusion_horizon(policy, norm, seed)
    result: torch.Tensor = module.norm.inverse(ACTION_KEY, pred)
    return result


def _diffusion_horizon(policy: Any, batch: dict[str, torch.Tensor], seed: int) -> torch.Tensor:
    """lerobot's diffusion sampled over its whole horizon from seeded noise."""
    from lerobot.utils.constants import OBS_IMAGES

    cfg = policy.config
    batch = dict(batch)
    if cfg.image_features:
        batch[OBS_IMAGES] = torch.stack([batch[k] for k in cfg.image_features], dim=-4)
    gen = torch.Generator().manual_seed(seed)
    size = (batch[next(iter(cfg.input_features))].shape[0], cfg.horizon, cfg.action_feature.shape[0])
    noise = torch.randn(size, generator=gen)
    diff = policy.diffusion
    sample: torch.Tensor = diff.conditional_sample(
        size[0], global_cond=diff._prepare_global_conditioning(batch), noise=noise)
    return sample


def offsets_of(learner: Any) -> list[int]:
    """The ticks of the slots ``predict_chunk`` returns, relative to the observation."""
    module = learner.module
    if not hasattr(module, "policy"):
        return list(range(module.cfg.chunk))
    return [int(i) for i in module.policy.config.action_delta_indices]


def evaluate(learner: Any, rows: NDArray[np.int64], episodes: list[int], step: int,
             seed: int = 0) -> OpenLoop:
    """The open-loop errors of ``learner``'s model on the dataset ``rows`` (held out)."""
    module = learner.module
    was_training = module.training
    module.eval()
    try:
        errs, base_errs, weights = [], [], []
        mean = torch.from_numpy(learner.columns.arrays[ACTION_KEY][rows].mean(axis=0))
        for i in range(0, rows.size, BATCH):
            batch = learner.batch(rows[i:i + BATCH])
            pred = predict_chunk(learner, batch, seed + i)
            true, valid = batch[ACTION_KEY], (~batch["action_is_pad"]).float()[..., None]
            errs.append(((pred - true).abs() * valid).sum(0))
            base_errs.append(((mean - true).abs() * valid).sum(0))
            weights.append(valid.sum(0))
    finally:
        module.train(was_training)
    n = torch.stack(weights).sum(0).clamp_min(1.0)  # (slots, 1)
    model, base = torch.stack(errs).sum(0) / n, torch.stack(base_errs).sum(0) / n

    def groups(e: torch.Tensor) -> dict[str, list[float]]:
        return {g: e[:, s].mean(-1).tolist() for g, s in GROUPS.items()}

    return OpenLoop(getattr(module, "kind", "bc"), step, episodes, int(rows.size),
                    offsets_of(learner), groups(model), groups(base))


def write(output: Path, report: OpenLoop) -> list[Path]:
    """``open_loop.json`` and ``open_loop.png`` in ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    js = output / "open_loop.json"
    js.write_text(json.dumps(report.to_json(), indent=1))
    return [js, plot(report, output / "open_loop.png")]


def plot(report: OpenLoop, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharex=True)
    for ax, unit in zip(axes, ("linear_m_s", "angular_rad_s"), strict=True):
        for arm, colour in (("right", "tab:red"), ("left", "tab:blue")):
            g = f"{arm}_{unit}"
            ax.plot(report.offsets, report.model[g], "o-", color=colour, ms=3, label=f"{arm}")
            ax.plot(report.offsets, report.baseline[g], "--", color=colour, alpha=0.6,
                    label=f"{arm}, mean action")
        ax.set_xlabel("slot (ticks after the observation)")
        ax.set_ylabel("mean |error| " + ("[m/s]" if unit.startswith("linear") else "[rad/s]"))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{report.kind}: open-loop action error on held-out episodes "
                 f"(step {report.step})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


class Validation:
    """``fit``'s ``on_save``: the open-loop error on the held-out rows at each checkpoint,
    written to ``output`` (the earlier checkpoints' averages kept as ``history``)."""

    def __init__(self, learner: Any, rows: NDArray[np.int64], episodes: list[int],
                 output: Path, seed: int = 0) -> None:
        self.learner, self.episodes, self.output, self.seed = learner, episodes, output, seed
        self.rows = validation_rows(rows)
        self.history: list[dict[str, Any]] = _previous_history(output / "open_loop.json")
        self.last: OpenLoop | None = None

    def __call__(self, step: int) -> None:
        report = evaluate(self.learner, self.rows, self.episodes, step, self.seed)
        self.history = [h for h in self.history if h["step"] < step]
        self.history.append({"step": step, **{f"{w}_{g}": float(np.mean(getattr(report, w)[g]))
                                              for w in ("model", "baseline") for g in GROUPS}})
        report.history = list(self.history)
        write(self.output, report)
        self.last = report


def _previous_history(path: Path) -> list[dict[str, Any]]:
    """A resumed training's earlier checkpoints' averages (``open_loop.json``'s history)."""
    try:
        hist = json.loads(path.read_text()).get("history", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [h for h in hist if isinstance(h, dict) and "step" in h]
