"""One episode's metrics, per arm, from per-tick columns (see :mod:`sherlearn.metrics`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.metrics.guarding import guard_figures
from sherlearn.metrics.limits import Limits
from sherlearn.params import ARMS

Array = NDArray[np.float64]

INTERVENTION_CORRECTION = 1e-4
"""safety.correction [m/s, weighted] above which a tick counts as an intervention (ArmReport)."""
QP_FAULTS = (3, 4)  # safety.fault codes: solver failure, infeasible
ARM_SLICE = {"right": slice(0, 2), "left": slice(2, 4)}
ARM_INDEX = {"right": 0, "left": 1}


@dataclass(frozen=True)
class ArmMetrics:
    """One arm's figures for one episode (right = dominant, left = non-dominant)."""

    sclera_force_mean_mN: float
    sclera_force_max_mN: float
    pct_time_sclera_over_limit: float
    """% of samples with |F_s| over the sclera-force limit; in the JSON layout named after it:
    ``pct_time_sclera_over_120mN`` (:attr:`Limits.over_limit_key`)."""
    pct_time_sclera_over_threshold: float
    """% of samples with |F_s| over the AFC threshold: ``pct_time_sclera_over_100mN``."""
    tip_force_mean_mN: float
    tip_force_max_mN: float
    handle_force_mean_N: float
    handle_force_max_N: float
    handle_torque_mean_Nm: float
    handle_torque_max_Nm: float
    afc_activations: float  # rising edges of the switching state, summed over x and y
    pct_time_afc_active: float
    barrier_activations: float  # rising edges
    pct_time_barrier_active: float
    pct_time_intervened: float  # fault, AFC, barrier or a correction > 1e-4
    fault_ticks: float
    qp_failures: float  # ticks with a QP failure or infeasibility (fault 3 or 4)
    # % of ticks each guard bound the command (safety.guards bit i, sherlearn.metrics.guarding)
    pct_time_guard_sclera: float = math.nan
    pct_time_guard_retina: float = math.nan
    pct_time_guard_tip_force: float = math.nan
    pct_time_guard_near_retina_speed: float = math.nan
    pct_time_guard_depth: float = math.nan
    pct_time_guard_port_accel: float = math.nan
    pct_time_guarded: float = math.nan  # any guard bit or the barrier
    correction_mean_mps: float = math.nan  # safety.correction [m/s, weighted]
    correction_p95_mps: float = math.nan
    correction_max_mps: float = math.nan

    def to_dict(self, limits: Limits | None = None) -> dict[str, float]:
        """The JSON layout: the time-over figures named after ``limits`` (default limits)."""
        lim = limits or Limits()
        names = {"pct_time_sclera_over_limit": lim.over_limit_key,
                 "pct_time_sclera_over_threshold": lim.over_threshold_key}
        return {names.get(k, k): v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class EpisodeMetrics:
    """One episode's figures. ``seed`` is None for recorded or imported data."""

    seed: int | None
    success: bool | None
    completion_time_s: float
    samples: int
    pins_touched: float
    retina_contacts: float
    tracking_error_mean_um: float
    tracking_error_max_um: float
    arms: dict[str, ArmMetrics] = field(default_factory=dict)
    limits: Limits = field(default_factory=Limits)
    """The levels the arms' time-over figures were counted against."""

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if k not in ("arms", "limits")}
        out["arms"] = {a: m.to_dict(self.limits) for a, m in self.arms.items()}
        out["limits"] = self.limits.to_dict()
        doc: dict[str, Any] = jsonable(out)
        return doc


def arm_metric_names(limits: Limits | None = None) -> tuple[str, ...]:
    """The per-arm metric names of the JSON layout, counted against ``limits``."""
    lim = limits or Limits()
    names = {"pct_time_sclera_over_limit": lim.over_limit_key,
             "pct_time_sclera_over_threshold": lim.over_threshold_key}
    return tuple(names.get(k, k) for k in ArmMetrics.__dataclass_fields__)


ARM_METRICS: tuple[str, ...] = arm_metric_names()
"""The per-arm metric names at the default limits (DESIGN.md section 4)."""
EPISODE_METRICS: tuple[str, ...] = ("completion_time_s", "pins_touched", "retina_contacts",
                                    "tracking_error_mean_um", "tracking_error_max_um")


def jsonable(obj: Any) -> Any:
    """JSON-ready: NaN and inf become None, numpy scalars become Python numbers."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def rising_edges(active: NDArray[np.floating]) -> int:
    """Number of 0 -> 1 transitions of a 0/1 signal (T,) or (T, k), summed over columns.

    A signal that is already 1 at the first sample counts as one activation.
    """
    a = np.asarray(active, dtype=float) > 0.5
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[0] == 0:
        return 0
    prev = np.vstack([np.zeros((1, a.shape[1]), dtype=bool), a[:-1]])
    return int(np.sum(a & ~prev))


def _pct(mask: NDArray[np.bool_]) -> float:
    return float(100.0 * np.mean(mask)) if mask.size else math.nan


def _stat(x: Array, fn: Any) -> float:
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else math.nan


def _norm_rows(a: Array) -> Array:
    """Row norms over the components that are known (an imported log may lack one, e.g. the
    tip's F_z); NaN where a row has none."""
    known = np.isfinite(a)
    out = np.sqrt(np.sum(np.where(known, a, 0.0) ** 2, axis=1))
    return np.where(known.any(axis=1), out, np.nan)


def _known(arr: Array | None, part: slice | int) -> Array | None:
    """One arm's part of a column, or None where the data hold none of it (all NaN: an
    imported log has no safety-layer features, or not this arm)."""
    if arr is None:
        return None
    sub = arr[:, part]
    return sub if np.isfinite(sub).any() else None


def _col(columns: Mapping[str, Any], key: str, width: int) -> Array | None:
    if key not in columns or columns[key] is None:
        return None
    arr = np.asarray(columns[key], dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] < width:
        return None
    return arr


def sclera_force_norm_mN(columns: Mapping[str, Any], arm: str) -> Array:
    """|F_s| = sqrt(F_x^2 + F_y^2) of ``arm`` per sample [mN]; all-NaN if not in the data."""
    comp = _col(columns, "observation.sclera_force", 4)
    if comp is not None:
        s = ARM_SLICE[arm]
        return np.hypot(comp[:, s][:, 0], comp[:, s][:, 1]) * 1e3
    norm = _col(columns, "observation.sclera_force_norm", 2)
    if norm is not None:
        return norm[:, ARM_INDEX[arm]] * 1e3
    raise KeyError("observation.sclera_force")


def arm_metrics(columns: Mapping[str, Any], arm: str,
                limits: Limits | None = None) -> ArmMetrics:
    """The figures of one arm from an episode's columns (see the module docstring), the
    time-over figures counted against ``limits`` (default :class:`Limits`)."""
    lim = limits or Limits()
    f = sclera_force_norm_mN(columns, arm)
    i = ARM_INDEX[arm]
    s = ARM_SLICE[arm]
    nan = math.nan

    tip = _col(columns, "observation.tip_force", 6)
    tip_n = _norm_rows(tip[:, 3 * i:3 * i + 3]) * 1e3 if tip is not None else None
    wrench = _col(columns, "observation.handle_wrench", 12)
    hf = _norm_rows(wrench[:, 6 * i:6 * i + 3]) if wrench is not None else None
    ht = _norm_rows(wrench[:, 6 * i + 3:6 * i + 6]) if wrench is not None else None
    afc_arm = _known(_col(columns, "safety.afc_active", 4), s)
    bar_arm = _known(_col(columns, "safety.barrier_active", 2), i)
    fault_arm = _known(_col(columns, "safety.fault", 2), i)
    corr_arm = _known(_col(columns, "safety.correction", 2), i)

    intervened: NDArray[np.bool_] | None = None
    if afc_arm is not None and bar_arm is not None and fault_arm is not None and \
            corr_arm is not None:
        intervened = ((fault_arm != 0) | np.any(afc_arm > 0.5, axis=1) | (bar_arm > 0.5)
                      | (corr_arm > INTERVENTION_CORRECTION))
    return ArmMetrics(
        sclera_force_mean_mN=_stat(f, np.mean),
        sclera_force_max_mN=_stat(f, np.max),
        pct_time_sclera_over_limit=_pct(f[np.isfinite(f)] > lim.sclera_limit_mN),
        pct_time_sclera_over_threshold=_pct(f[np.isfinite(f)] > lim.afc_threshold_mN),
        tip_force_mean_mN=_stat(tip_n, np.mean) if tip_n is not None else nan,
        tip_force_max_mN=_stat(tip_n, np.max) if tip_n is not None else nan,
        handle_force_mean_N=_stat(hf, np.mean) if hf is not None else nan,
        handle_force_max_N=_stat(hf, np.max) if hf is not None else nan,
        handle_torque_mean_Nm=_stat(ht, np.mean) if ht is not None else nan,
        handle_torque_max_Nm=_stat(ht, np.max) if ht is not None else nan,
        afc_activations=float(rising_edges(afc_arm)) if afc_arm is not None else nan,
        pct_time_afc_active=_pct(np.any(afc_arm > 0.5, axis=1)) if afc_arm is not None else nan,
        barrier_activations=float(rising_edges(bar_arm)) if bar_arm is not None else nan,
        pct_time_barrier_active=_pct(bar_arm > 0.5) if bar_arm is not None else nan,
        pct_time_intervened=_pct(intervened) if intervened is not None else nan,
        fault_ticks=float(np.sum(fault_arm != 0)) if fault_arm is not None else nan,
        qp_failures=float(np.sum(np.isin(fault_arm, QP_FAULTS))) if fault_arm is not None
        else nan,
        **guard_figures(columns, arm),
    )


def columns_from_trace(trace: Any) -> dict[str, Array]:
    """An :class:`~sherlearn.robot.runner.EpisodeTrace` as dataset-named columns.

    The trace keeps the right tool's tip force as a norm only; it becomes the right arm's
    ``observation.tip_force`` x component (the norm is what the metric reads).
    """
    a = trace.arrays()
    n = len(a["time_s"])
    tip = np.full((n, 6), np.nan)
    tip[:, 0] = a["tip_force_norm"] if n else tip[:, 0]
    tip[:, 1:3] = 0.0
    cols = {
        "timestamp": a["time_s"],
        "observation.sclera_force": a["sclera_force"].reshape(n, 4),
        "observation.tip_force": tip,
        "observation.handle_wrench": a["handle_wrench"].reshape(n, 12),
        "safety.desired_force": a["desired_force"].reshape(n, 4),
        "safety.afc_active": a["afc_active"].reshape(n, 4),
        "safety.barrier_active": a["barrier_active"].reshape(n, 2),
        "safety.fault": a["fault"].reshape(n, 2),
        "safety.correction": a["correction"].reshape(n, 2),
        "tracking_error_m": a["tracking_error_m"],
    }
    return cols


def outcome_from_trace(trace: Any) -> dict[str, Any]:
    """The trial's outcome as the ``outcome`` argument of :func:`episode_metrics`."""
    err = np.asarray(trace.tracking_error_m, dtype=float)
    return {
        "seed": trace.seed,
        "success": bool(trace.success),
        "completion_time_s": float(trace.completion_time_s),
        "pins_touched": len(trace.pins_touched),
        "retina_contacts": int(trace.retina_contacts),
        "tracking_error_mean_um": _stat(err, np.mean) * 1e6,
        "tracking_error_max_um": _stat(err, np.max) * 1e6,
    }


def _completion_time(columns: Mapping[str, Any], n: int, dt_s: float | None) -> float:
    if dt_s is not None:
        return n * dt_s
    ts = columns.get("timestamp")
    if ts is not None and len(ts) > 1:
        t = np.asarray(ts, dtype=float)
        step = float(np.median(np.diff(t)))
        return float(t[-1] - t[0] + step)
    return math.nan


def episode_metrics(source: Any, outcome: Mapping[str, Any] | None = None,
                    dt_s: float | None = None, limits: Limits | None = None) -> EpisodeMetrics:
    """Per-episode metrics of an EpisodeTrace or of a dataset episode's columns.

    Args:
        source: an :class:`~sherlearn.robot.runner.EpisodeTrace`, or a mapping of column name to
            per-sample array (dataset feature names; see the module docstring).
        outcome: trial outcome that the columns do not hold (``seed``, ``success``,
            ``completion_time_s``, ``pins_touched``, ``retina_contacts``,
            ``tracking_error_mean_um``, ...), e.g. a recorded episode's condition entry.
            Taken from the trace when ``source`` is one.
        dt_s: sample period [s]; completion time is ``samples * dt_s`` when given, else it
            comes from ``timestamp`` (outcome's ``completion_time_s`` wins over both).
        limits: the force levels the time-over figures count against (default
            :class:`Limits`: sherlearn.params' 120 mN limit and 100 mN threshold).

    Raises:
        KeyError: the source has no sclera force (``observation.sclera_force``).
    """
    if hasattr(source, "arrays") and hasattr(source, "sclera_force"):
        columns: Mapping[str, Any] = columns_from_trace(source)
        outcome = {**outcome_from_trace(source), **(outcome or {})}
    else:
        columns = source
    out = dict(outcome or {})
    lim = limits or Limits()
    n = len(sclera_force_norm_mN(columns, "right"))
    err = columns.get("tracking_error_m")
    err_um = np.asarray(err, dtype=float) * 1e6 if err is not None else np.full(1, math.nan)
    success = out.get("success")
    return EpisodeMetrics(
        seed=None if out.get("seed") is None else int(out["seed"]),
        success=None if success is None else bool(success),
        completion_time_s=float(out.get("completion_time_s", _completion_time(columns, n, dt_s))),
        samples=n,
        pins_touched=float(out.get("pins_touched", math.nan)),
        retina_contacts=float(out.get("retina_contacts", math.nan)),
        tracking_error_mean_um=float(out.get("tracking_error_mean_um", _stat(err_um, np.mean))),
        tracking_error_max_um=float(out.get("tracking_error_max_um", _stat(err_um, np.max))),
        arms={arm: arm_metrics(columns, arm, lim) for arm in ARMS},
        limits=lim,
    )
