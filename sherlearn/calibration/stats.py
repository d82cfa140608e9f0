"""The force statistics of one trial, defined once, for real logs and simulated trials alike.

Every statistic is a function of one trial's ``(time [s], sclera force norm [N], insertion depth
[m] or None)`` arrays (a :class:`Trace`). The definitions (issue 15, DESIGN.md section 3):

- the force is low-passed at 5 Hz (2nd-order Butterworth, run forward and backward:
  ``scipy.signal.filtfilt``) before anything but the per-trial maximum;
- **in the eye** = that low-passed force above 5 mN (the real logs hold the tool outside the
  eye for about half of each log, where the FBG reads ~0);
- per-trial maximum: of the raw force, over the whole trial;
- in-eye mean, % of in-eye time over 120 mN, |dF/dt| p95 and max: of the low-passed force over
  the in-eye samples (dF/dt by central differences on the time stamps);
- force-depth correlation: Pearson's r of the low-passed force and the depth over the in-eye
  samples (NaN without a depth).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

LOWPASS_HZ = 5.0
"""Cut-off of the force low-pass (issue 15: "|dF/dt| p95 after a 5 Hz low-pass")."""
IN_EYE_N = 0.005
"""Low-passed force above which the tool counts as in the eye [N] (the lead's definition:
reproduces the documented in-eye figures of the nine logs)."""
OVER_N = 0.120
"""The safe sclera force of the paper [N] (params.SCLERA_LIMIT_N)."""

STAT_NAMES: tuple[str, ...] = ("max_mN", "in_eye_mean_mN", "pct_over_120mN", "dfdt_p95_mNps",
                               "dfdt_max_mNps", "force_depth_r", "in_eye_frac", "duration_s")
"""The per-trial statistics, in mN, mN/s, %, s (reports only; the arrays are SI)."""


@dataclass(frozen=True)
class Trace:
    """One trial: time [s], sclera force norm [N], insertion depth [m] (None where not logged)."""

    time_s: Array
    force_n: Array
    depth_m: Array | None = None
    label: str = ""

    def __post_init__(self) -> None:
        n = len(self.time_s)
        if len(self.force_n) != n or (self.depth_m is not None and len(self.depth_m) != n):
            raise ValueError("Trace: time, force and depth must have the same length")
        if n < 16:
            raise ValueError(f"Trace {self.label!r}: too short ({n} samples)")


def sample_rate_hz(time_s: Array) -> float:
    """The trace's rate from the median time step."""
    return float(1.0 / np.median(np.diff(time_s)))


def lowpass(time_s: Array, force: Array, cutoff_hz: float = LOWPASS_HZ) -> Array:
    """2nd-order Butterworth low-pass at ``cutoff_hz``, zero phase (filtfilt)."""
    from scipy.signal import butter, filtfilt

    nyq = sample_rate_hz(time_s) / 2.0
    b, a = butter(2, min(cutoff_hz / nyq, 0.99))
    return np.asarray(filtfilt(b, a, np.asarray(force, dtype=float)), dtype=float)


def in_eye(time_s: Array, force: Array) -> NDArray[np.bool_]:
    """The in-eye samples: the low-passed force above :data:`IN_EYE_N`."""
    return np.asarray(lowpass(time_s, force) > IN_EYE_N)


def max_force(tr: Trace) -> float:
    """Per-trial maximum of the raw force [N]."""
    return float(np.max(tr.force_n))


def in_eye_mean(tr: Trace) -> float:
    """Mean low-passed force over the in-eye samples [N] (NaN if never in the eye)."""
    f = lowpass(tr.time_s, tr.force_n)
    m = f > IN_EYE_N
    return float(f[m].mean()) if m.any() else math.nan


def frac_over(tr: Trace, level_n: float = OVER_N) -> float:
    """Fraction of the in-eye samples whose low-passed force is over ``level_n``."""
    f = lowpass(tr.time_s, tr.force_n)
    m = f > IN_EYE_N
    return float((f[m] > level_n).mean()) if m.any() else math.nan


def force_rate(tr: Trace) -> Array:
    """|dF/dt| of the low-passed force over the in-eye samples [N/s]."""
    f = lowpass(tr.time_s, tr.force_n)
    rate = np.abs(np.gradient(f, tr.time_s))
    return np.asarray(rate[f > IN_EYE_N])


def force_depth_r(tr: Trace) -> float:
    """Pearson's r of the low-passed force and the depth, in the eye (NaN without a depth)."""
    if tr.depth_m is None:
        return math.nan
    f = lowpass(tr.time_s, tr.force_n)
    m = (f > IN_EYE_N) & np.isfinite(tr.depth_m)
    if m.sum() < 3 or np.std(tr.depth_m[m]) == 0 or np.std(f[m]) == 0:
        return math.nan
    return float(np.corrcoef(f[m], tr.depth_m[m])[0, 1])


def trial_stats(tr: Trace) -> dict[str, float]:
    """All of :data:`STAT_NAMES` for one trial, in report units (mN, mN/s, %, s)."""
    rate = force_rate(tr)
    return {
        "max_mN": 1e3 * max_force(tr),
        "in_eye_mean_mN": 1e3 * in_eye_mean(tr),
        "pct_over_120mN": 100.0 * frac_over(tr),
        "dfdt_p95_mNps": 1e3 * float(np.percentile(rate, 95)) if rate.size else math.nan,
        "dfdt_max_mNps": 1e3 * float(rate.max()) if rate.size else math.nan,
        "force_depth_r": force_depth_r(tr),
        "in_eye_frac": float(in_eye(tr.time_s, tr.force_n).mean()),
        "duration_s": float(tr.time_s[-1] - tr.time_s[0]),
    }


@dataclass(frozen=True)
class Summary:
    """A statistic over trials: mean, SD (ddof=1), min, max, n (NaN trials left out)."""

    mean: float
    sd: float
    lo: float
    hi: float
    n: int

    def to_dict(self) -> dict[str, float | int]:
        return {"mean": self.mean, "sd": self.sd, "min": self.lo, "max": self.hi, "n": self.n}


def summarize(values: Sequence[float]) -> Summary:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if not v.size:
        return Summary(math.nan, math.nan, math.nan, math.nan, 0)
    sd = float(v.std(ddof=1)) if v.size > 1 else 0.0
    return Summary(float(v.mean()), sd, float(v.min()), float(v.max()), int(v.size))


def summarize_trials(per_trial: Sequence[dict[str, float]]) -> dict[str, Summary]:
    """Each statistic of :data:`STAT_NAMES` summarized over the trials."""
    return {k: summarize([t[k] for t in per_trial]) for k in STAT_NAMES}
