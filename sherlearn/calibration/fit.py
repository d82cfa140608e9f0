"""Refit the real-log operator's two amplitudes to the real logs, on the plant in use.

Two parameters, two real statistics (the rest are predictions, printed beside the logs):

- ``misalign_rad`` (the insertion line off the shaft) <- the in-eye mean force;
- ``sweep_m`` (the lateral work move at depth) <- the mean per-trial maximum.

Each round runs ``trials`` seeded trials and scales each parameter by (real / sim) ** 0.7 (the
port stiffens, so the force grows faster than linearly with either), until both are within
``tol`` or ``rounds`` are done. The spreads (``misalign_sd``, ``sweep_sd``) are kept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from sherlearn.calibration.compare import FITTED_STATS
from sherlearn.calibration.sim import run_trials
from sherlearn.calibration.stats import Summary, summarize_trials, trial_stats

FITTED: dict[str, str] = dict(zip(("misalign_rad", "sweep_m"), FITTED_STATS, strict=True))
"""Operator parameter -> the real-log statistic it is fitted to."""
GAIN = 0.7


def parse_overrides(items: list[str] | None) -> dict[str, float]:
    """``["sweep_m=0.0013", ...]`` -> {field: value} of SingleHandProfile (ConfigError if bad)."""
    from dataclasses import fields

    from sherlearn.errors import ConfigError
    from sherlearn.teleop.operators.single_hand import SingleHandProfile

    numbers = [f.name for f in fields(SingleHandProfile) if f.type in ("float", float)]
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or key not in numbers:
            raise ConfigError(f"--set {item!r}: use NAME=NUMBER, NAME one of the operator's "
                              f"numbers: {', '.join(numbers)}")
        try:
            out[key] = float(text)
        except ValueError:
            raise ConfigError(f"--set {item!r}: {text!r} is not a number") from None
    return out


def fit_profile(real: dict[str, Summary], profile: Any, trials: int = 10, seed: int = 0,
                plant: str = "surgical", rounds: int = 4, tol: float = 0.03,
                progress: Callable[[int], None] | None = None) -> tuple[Any, list[dict[str, Any]]]:
    """The fitted profile and each round's values: [{round, params, sim, real}]."""
    history: list[dict[str, Any]] = []
    for r in range(rounds):
        traces = run_trials(trials, seed=seed, plant=plant, profile=profile, progress=progress)
        sim = summarize_trials([trial_stats(t) for t in traces])
        ratio = {p: real[s].mean / sim[s].mean for p, s in FITTED.items()}
        history.append({"round": r + 1, "params": {p: getattr(profile, p) for p in FITTED},
                        "sim": {s: sim[s].mean for s in FITTED.values()},
                        "real": {s: real[s].mean for s in FITTED.values()}})
        if r == rounds - 1 or all(abs(x - 1.0) <= tol for x in ratio.values()):
            break
        profile = replace(profile, **{p: getattr(profile, p) * ratio[p] ** GAIN for p in FITTED})
    return profile, history
