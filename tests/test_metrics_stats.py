"""Welch's t-test against scipy and a hand computation; Wilson intervals at the edges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from sherlearn.stats import mean_sd, welch, wilson_interval


def test_welch_matches_scipy_and_hand_formula() -> None:
    a = [31.2, 28.9, 35.1, 30.4, 33.0, 29.7, 32.8]
    b = [40.1, 45.3, 38.2, 36.9, 47.5, 41.0]
    res = welch(a, b)
    ref = sps.ttest_ind(a, b, equal_var=False)
    assert res.p == pytest.approx(ref.pvalue, rel=1e-12)
    assert res.t == pytest.approx(ref.statistic, rel=1e-12)
    # Welch by hand: t and Welch-Satterthwaite degrees of freedom
    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    t = (np.mean(a) - np.mean(b)) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    assert res.t == pytest.approx(t)
    assert res.p == pytest.approx(2 * sps.t.sf(abs(t), df))
    assert res.significant and res.n_a == 7 and res.n_b == 6


def test_welch_known_value() -> None:
    # var 2.5 and 10, n 5 and 5: t = -3 / sqrt(0.5 + 2) = -1.8974, Welch df = 6.25 / 1.0625
    # = 5.882, two-sided p = 0.1075 (MATLAB ttest2(a, b, 'Vartype', 'unequal') gives the same)
    res = welch([1, 2, 3, 4, 5], [2, 4, 6, 8, 10])
    assert res.t == pytest.approx(-1.8973665961, rel=1e-9)
    assert res.p == pytest.approx(0.1075, abs=5e-5)
    assert not res.significant


def test_welch_drops_missing_and_refuses_tiny_samples() -> None:
    assert welch([1.0, None, 2.0, float("nan"), 3.0], [4.0, 5.0, 7.0]).n_a == 3
    assert math.isnan(welch([1.0], [2.0, 3.0]).p)
    assert math.isnan(welch([1.0, 1.0], [1.0, 1.0]).p)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # scipy: nearly identical samples
@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=20),
       st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=20))
def test_welch_equals_scipy_on_random_samples(a: list[float], b: list[float]) -> None:
    res = welch(a, b)
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        assert math.isnan(res.p)
        return
    with np.errstate(all="ignore"):
        ref = sps.ttest_ind(a, b, equal_var=False)
    assert res.p == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-300, nan_ok=True)


@pytest.mark.parametrize("n", [1, 5, 50])
def test_wilson_at_zero_and_all(n: int) -> None:
    lo, hi = wilson_interval(0, n)
    assert lo == 0.0 and 0.0 < hi < 1.0
    lo, hi = wilson_interval(n, n)
    assert hi == 1.0 and 0.0 < lo < 1.0
    # symmetric: the interval of k/n mirrors that of (n-k)/n
    assert wilson_interval(0, n)[1] == pytest.approx(1.0 - wilson_interval(n, n)[0])


def test_wilson_known_values() -> None:
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    lo, hi = wilson_interval(0, 50)  # z^2 / (n + z^2)
    z = sps.norm.ppf(0.975)
    assert hi == pytest.approx(z * z / (50 + z * z))
    with pytest.raises(ValueError):
        wilson_interval(1, 0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 500), st.data())
def test_wilson_contains_the_estimate(n: int, data: st.DataObject) -> None:
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_mean_sd() -> None:
    m, sd, n = mean_sd([1.0, 2.0, None, 3.0])
    assert (m, n) == (2.0, 3) and sd == pytest.approx(1.0)
    assert mean_sd([4.0]) == (4.0, 0.0, 1)
    assert math.isnan(mean_sd([])[0])
