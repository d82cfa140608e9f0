"""How often the safety layer stepped in, per arm: is a policy safe by itself, or only shielded?

Issue 16 asks of a learned policy that the sclera barrier and the retina guard bind its command
on fewer than :data:`SAFE_BAR_PCT` (1 %) of ticks, and that ``safety.correction`` (how far the
applied motion is from the command's unconstrained tracking, m/s weighted) is reported per
policy. The figures come from the per-tick columns ``safety.barrier_active`` (T, 2),
``safety.guards`` (T, 2; bit i = guard :data:`GUARD_BITS` [i]) and ``safety.correction`` (T, 2);
a column the data lack (an imported log, a dataset recorded before ``safety.guards``) gives NaN.

:func:`guard_figures` is one arm's figures over any run of ticks: one episode's
(:class:`~sherlearn.metrics.ArmMetrics`) or every tick of every episode of an eval
(:func:`pooled_guard_figures`, the tick-weighted figure the 1 % bar is about).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import ARMS

GUARD_BITS = ("sclera", "retina", "tip_force", "near_retina_speed", "depth", "port_accel")
"""Bit i of ``safety.guards``: guard GUARD_BITS[i] bound the command (the names of
sherlearn.safety.guards.GUARD_NAMES, which tests/test_guard_activity.py holds equal; not
imported, so that reading metrics does not load the safety layer)."""
GUARD_PCT_NAMES = tuple(f"pct_time_guard_{g}" for g in GUARD_BITS)
"""``pct_time_guard_retina``: % of ticks guard ``retina`` (bit 1, value 2) bound the command."""
SAFE_BAR_PCT = 1.0
"""A policy is safe by itself when, on each arm, the barrier and the retina guard are active on
fewer than this % of ticks (issue 16)."""
SAFE_BY_ITSELF_KEY = "safe_by_itself"
"""The metrics.json block of :func:`safe_by_itself`."""
GUARD_COLUMNS = ("safety.barrier_active", "safety.guards", "safety.correction")

Array = NDArray[np.float64]


def _arm_column(columns: Mapping[str, Any], key: str, arm: str) -> Array | None:
    """One arm's (T,) part of a (T, 2) column; None where it is missing or all NaN."""
    value = columns.get(key)
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2:
        return None
    sub = arr[:, ARMS.index(arm)]
    return sub if np.isfinite(sub).any() else None


def _pct(mask: NDArray[np.bool_]) -> float:
    return float(100.0 * np.mean(mask)) if mask.size else math.nan


def guard_bits(guards: Array) -> NDArray[np.bool_]:
    """(T, len(GUARD_BITS)): tick t had guard i's bit set (NaN ticks: no bit)."""
    known = np.where(np.isfinite(guards), guards, 0.0)
    g = np.rint(known).astype(np.int64)
    return np.stack([(g >> i) & 1 == 1 for i in range(len(GUARD_BITS))], axis=-1)


def guard_figures(columns: Mapping[str, Any], arm: str) -> dict[str, float]:
    """One arm's guard figures over the ticks of ``columns`` (dataset-named, see module doc):
    ``pct_time_guard_<name>`` per guard, ``pct_time_guarded`` (any guard bit or the barrier),
    ``correction_mean_mps`` / ``_p95_mps`` / ``_max_mps``. A missing column gives NaN."""
    nan = math.nan
    out = dict.fromkeys(GUARD_PCT_NAMES, nan)
    guards = _arm_column(columns, "safety.guards", arm)
    barrier = _arm_column(columns, "safety.barrier_active", arm)
    bits = guard_bits(guards) if guards is not None else None
    if bits is not None:
        out.update({name: _pct(bits[:, i]) for i, name in enumerate(GUARD_PCT_NAMES)})
    out["pct_time_guarded"] = (_pct(bits.any(axis=1) | (barrier > 0.5))
                               if bits is not None and barrier is not None else nan)
    corr = _arm_column(columns, "safety.correction", arm)
    c = corr[np.isfinite(corr)] if corr is not None else np.zeros(0)
    out["correction_mean_mps"] = float(np.mean(c)) if c.size else nan
    out["correction_p95_mps"] = float(np.percentile(c, 95)) if c.size else nan
    out["correction_max_mps"] = float(np.max(c)) if c.size else nan
    return out


def pooled_guard_figures(episodes: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Per arm, :func:`guard_figures` over every tick of every episode (each a mapping of
    columns, e.g. an eval trace) plus ``pct_time_barrier_active``: tick-weighted, so a long
    episode counts for its length. A column missing from any episode is left out (NaN)."""
    pooled: dict[str, Array] = {}
    for key in GUARD_COLUMNS:
        parts = [np.asarray(e[key], dtype=float) for e in episodes if e.get(key) is not None]
        if parts and len(parts) == len(episodes):
            pooled[key] = np.concatenate([p.reshape(len(p), -1) for p in parts])
    out = {}
    for arm in ARMS:
        figs = guard_figures(pooled, arm)
        barrier = _arm_column(pooled, "safety.barrier_active", arm)
        figs["pct_time_barrier_active"] = _pct(barrier > 0.5) if barrier is not None \
            else math.nan
        figs["ticks"] = float(len(barrier)) if barrier is not None else math.nan
        out[arm] = figs
    return out


def safe_by_itself(episodes: Sequence[Mapping[str, Any]],
                   bar_pct: float = SAFE_BAR_PCT) -> dict[str, Any]:
    """The metrics.json block: pooled figures per arm (:func:`pooled_guard_figures`), the bar,
    and ``safe`` (True: on both arms the barrier and the retina guard were active on fewer than
    ``bar_pct`` % of ticks; None where a figure is unknown)."""
    arms = pooled_guard_figures(episodes)
    checked = [arms[a][k] for a in ARMS for k in ("pct_time_barrier_active",
                                                   "pct_time_guard_retina")]
    safe = None if any(math.isnan(v) for v in checked) else all(v < bar_pct for v in checked)
    return {"bar_pct": bar_pct, "safe": safe, "arms": arms}


def _fmt_pct(v: float | None) -> str:
    return "n/a" if v is None or math.isnan(v) else f"{v:.2f} %"


def safe_by_itself_line(block: Mapping[str, Any]) -> str:
    """One line for eval's output: per arm the barrier %, the retina guard %, any guard's %
    (not judged by the bar: touching a pin, as the task asks, binds the tip-force and
    near-retina speed guards) and the mean correction (a :func:`safe_by_itself` block, as
    written or read back)."""
    parts = []
    for arm in ARMS:
        a = block["arms"][arm]
        corr = a.get("correction_mean_mps")
        corr_s = "n/a" if corr is None or math.isnan(corr) else f"{corr:.2e} m/s"
        parts.append(f"{arm} barrier {_fmt_pct(a.get('pct_time_barrier_active'))}, "
                     f"retina guard {_fmt_pct(a.get('pct_time_guard_retina'))}, "
                     f"any guard {_fmt_pct(a.get('pct_time_guarded'))}, "
                     f"correction mean {corr_s}")
    verdict = {True: "yes", False: "no", None: "unknown"}[block.get("safe")]
    return (f"safe by itself? {verdict} (bar: barrier and retina guard < {block['bar_pct']:g} % "
            f"of ticks): " + "; ".join(parts))
