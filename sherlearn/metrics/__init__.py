"""The paper's per-episode metrics, per arm, from per-tick arrays.

One function, :func:`episode_metrics`, serves every source of an episode:

    EpisodeTrace (rollout)  --columns_from_trace-->  \\
    dataset episode (LeRobot, simulated or imported from real SHER logs) --> columns --> metrics

Columns are keyed by the dataset's feature names (:mod:`sherlearn.features`):
``observation.sclera_force`` (T, 4) [N] = right F_x, F_y, left F_x, F_y is the one required
column; ``observation.tip_force`` (T, 6) [N], ``observation.handle_wrench`` (T, 12) [N, N m],
``safety.afc_active`` (T, 4), ``safety.desired_force`` (T, 4) [N], ``safety.barrier_active``
(T, 2), ``safety.fault`` (T, 2), ``safety.correction`` (T, 2), ``safety.guards`` (T, 2) and
``timestamp`` (T,) [s] are optional (an imported real log has fewer features): a metric whose column is missing is NaN.
An imported log that holds only the force norm may give ``observation.sclera_force_norm``
(T, 2) [N] (right, left) instead of the components.

Units are in the names: ``_mN``, ``_um``, ``_s``, ``_N``, ``_Nm``; ``pct_`` is percent of the
episode's samples (the sampling is uniform: the control tick, or the log's rate).

The force levels an episode is counted against are a parameter, :class:`Limits` (default: the
sclera-force limit and the AFC threshold of :mod:`sherlearn.params`, 120 and 100 mN). The two
time-over figures are named after them in the JSON layout (``pct_time_sclera_over_120mN``,
``pct_time_sclera_over_100mN`` by default, the names of DESIGN.md section 4), and every
``to_dict`` / :func:`aggregate` output holds a ``limits`` block saying which levels it used.

How often the safety layer stepped in (the barrier, each guard, the correction; issue 16's
"safe by itself") is :mod:`sherlearn.metrics.guarding`: per episode in :class:`ArmMetrics`,
pooled over an eval's ticks in :func:`safe_by_itself`.
"""

from sherlearn.metrics.episode import (
    ARM_INDEX,
    ARM_METRICS,
    ARM_SLICE,
    EPISODE_METRICS,
    INTERVENTION_CORRECTION,
    QP_FAULTS,
    ArmMetrics,
    EpisodeMetrics,
    arm_metric_names,
    arm_metrics,
    columns_from_trace,
    episode_metrics,
    jsonable,
    outcome_from_trace,
    rising_edges,
    sclera_force_norm_mN,
)
from sherlearn.metrics.guarding import (
    GUARD_BITS,
    GUARD_COLUMNS,
    GUARD_PCT_NAMES,
    SAFE_BAR_PCT,
    SAFE_BY_ITSELF_KEY,
    guard_figures,
    pooled_guard_figures,
    safe_by_itself,
    safe_by_itself_line,
)
from sherlearn.metrics.limits import Limits, common_limits
from sherlearn.metrics.summary import aggregate

__all__ = [
    "ARM_INDEX", "ARM_METRICS", "ARM_SLICE", "EPISODE_METRICS", "GUARD_BITS", "GUARD_COLUMNS",
    "GUARD_PCT_NAMES", "INTERVENTION_CORRECTION", "QP_FAULTS", "SAFE_BAR_PCT",
    "SAFE_BY_ITSELF_KEY", "ArmMetrics", "EpisodeMetrics", "Limits", "aggregate",
    "arm_metric_names", "arm_metrics", "columns_from_trace", "common_limits", "episode_metrics",
    "guard_figures", "jsonable", "outcome_from_trace", "pooled_guard_figures", "rising_edges",
    "safe_by_itself", "safe_by_itself_line", "sclera_force_norm_mN",
]
