"""The paper's statistics: Welch's t-test (MATLAB's ``ttest2(..., 'Vartype', 'unequal')``) and
a Wilson score interval for success rates."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

SIGNIFICANCE = 0.05
"""The paper infers significance at p < 0.05."""


class WelchResult(NamedTuple):
    """Welch's two-sample t-test; ``p`` is NaN when a sample has fewer than two values or both
    samples are constant."""

    t: float
    p: float
    n_a: int
    n_b: int

    @property
    def significant(self) -> bool:
        return bool(self.p < SIGNIFICANCE)


def _finite(x: Sequence[float | None]) -> NDArray[np.float64]:
    a = np.array([math.nan if v is None else v for v in x], dtype=float)
    out: NDArray[np.float64] = a[np.isfinite(a)]
    return out


def welch(a: Sequence[float | None], b: Sequence[float | None]) -> WelchResult:
    """Welch's t-test of two samples (unequal variances), two-sided; None and NaN are dropped."""
    from scipy import stats

    xa, xb = _finite(a), _finite(b)
    if xa.size < 2 or xb.size < 2 or (np.ptp(xa) == 0 and np.ptp(xb) == 0):
        return WelchResult(math.nan, math.nan, int(xa.size), int(xb.size))
    res = stats.ttest_ind(xa, xb, equal_var=False)
    return WelchResult(float(res.statistic), float(res.pvalue), int(xa.size), int(xb.size))


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / n``.

    Stays inside [0, 1] and is not degenerate at 0/n or n/n (unlike the normal interval).
    """
    if n <= 0:
        raise ValueError("wilson_interval needs n >= 1 trials")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes}")
    from scipy import stats

    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        lo = 0.0
    if successes == n:
        hi = 1.0
    return lo, hi


def mean_sd(x: Sequence[float | None]) -> tuple[float, float, int]:
    """Mean, sample SD (ddof=1; 0 for one value) and count of the finite values."""
    a = _finite(x)
    if not a.size:
        return math.nan, math.nan, 0
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0, int(a.size)
