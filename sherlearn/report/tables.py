"""The paper's tables from report episodes: mean +- SD per condition and hand, Welch p-values
between conditions, the safety layer's figures, and the paper's values beside ours."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sherlearn.errors import ConfigError, DatasetError
from sherlearn.metrics import Limits, common_limits
from sherlearn.report.paper import PAPER_P_VALUES, PAPER_PAIRS, PAPER_VALUES
from sherlearn.report.sources import ReportEpisode
from sherlearn.stats import mean_sd, welch, wilson_interval

ARMS = ("right", "left")
HAND = {"right": "DH (right)", "left": "NDH (left)"}
Columns = tuple[tuple[str, str], ...]  # (metric name, heading)


def force_columns(limits: Limits | None = None) -> Columns:
    """The force table's columns, the time-over ones named after ``limits``."""
    lim = limits or Limits()
    return (
        ("sclera_force_mean_mN", "mean F_s [mN]"),
        ("sclera_force_max_mN", "max F_s [mN]"),
        (lim.over_limit_key, f"% time > {lim.sclera_limit_mN:g} mN"),
        (lim.over_threshold_key, f"% time > {lim.afc_threshold_mN:g} mN"),
        ("handle_force_mean_N", "handle force [N]"),
        ("handle_torque_mean_Nm", "handle torque [N m]"),
        ("tip_force_max_mN", "max tip force [mN]"),
    )


def p_metrics(limits: Limits | None = None) -> Columns:
    """The metrics compared between conditions (the paper's Tables II-IV)."""
    lim = limits or Limits()
    return (
        ("sclera_force_mean_mN", "mean sclera force"),
        ("sclera_force_max_mN", "max sclera force"),
        ("completion_time_s", "completion time"),
        (lim.over_limit_key, f"% time over {lim.sclera_limit_mN:g} mN"),
    )


def report_limits(episodes: Sequence[ReportEpisode], limits: Limits | None = None) -> Limits:
    """The one set of limits the episodes were counted against (their metrics' ``limits``
    blocks; none means the default), and ``limits`` if given; a DatasetError if they differ."""
    try:
        return common_limits([e.metrics for e in episodes], limits)
    except ConfigError as err:
        raise DatasetError(f"the report's inputs: {err}") from None


FORCE_COLUMNS = force_columns()
"""The force table's columns at the default limits."""
SAFETY_COLUMNS = (
    ("afc_activations", "AFC activations"),
    ("pct_time_afc_active", "% time AFC active"),
    ("barrier_activations", "barrier activations"),
    ("pct_time_barrier_active", "% time barrier"),
    ("pct_time_intervened", "% time intervened"),
    ("fault_ticks", "fault ticks"),
    ("qp_failures", "QP failures"),
)
EPISODE_COLUMNS = (
    ("completion_time_s", "completion time [s]"),
    ("tracking_error_mean_um", "tracking error [um]"),
    ("pins_touched", "pins touched"),
    ("retina_contacts", "retina contacts"),
)
P_METRICS = p_metrics()
"""The compared metrics at the default limits."""
Stat = tuple[float, float, int]  # mean, sd, n


def group(episodes: Sequence[ReportEpisode], keys: Sequence[str] | None = None
          ) -> dict[str, list[ReportEpisode]]:
    """Episodes by condition label (see :func:`~sherlearn.report.sources.condition_label`),
    in order of first appearance."""
    out: dict[str, list[ReportEpisode]] = {}
    for e in episodes:
        out.setdefault(e.label(keys) if keys else e.label(), []).append(e)
    return out


def values(eps: Sequence[ReportEpisode], arm: str | None, metric: str) -> list[float | None]:
    if arm is None or metric in dict(EPISODE_COLUMNS):
        return [e.metrics.get(metric) for e in eps]
    return [(e.metrics.get("arms") or {}).get(arm, {}).get(metric) for e in eps]


@dataclass(frozen=True)
class ConditionSummary:
    label: str
    n: int
    successes: int
    known: int
    ci95: tuple[float, float]
    episode: dict[str, Stat]
    arms: dict[str, dict[str, Stat]]


def summarize(groups: dict[str, list[ReportEpisode]],
              limits: Limits | None = None) -> dict[str, ConditionSummary]:
    out = {}
    arm_metrics = [m for m, _ in force_columns(limits) + SAFETY_COLUMNS]
    for label, eps in groups.items():
        known = [e.metrics.get("success") for e in eps if e.metrics.get("success") is not None]
        k = sum(bool(s) for s in known)
        ci = wilson_interval(k, len(known)) if known else (math.nan, math.nan)
        out[label] = ConditionSummary(
            label, len(eps), k, len(known), ci,
            {m: mean_sd(values(eps, None, m)) for m, _ in EPISODE_COLUMNS},
            {arm: {m: mean_sd(values(eps, arm, m)) for m in arm_metrics} for arm in ARMS},
        )
    return out


def pairs(labels: Sequence[str], max_pairs: int = 15) -> list[tuple[str, str]]:
    """The paper's comparisons where both conditions are present; else all pairs."""
    paper = [p for p in PAPER_PAIRS if p[0] in labels and p[1] in labels]
    if paper:
        return paper
    return list(itertools.combinations(labels, 2))[:max_pairs]


def p_values(groups: dict[str, list[ReportEpisode]],
             limits: Limits | None = None) -> list[dict[str, Any]]:
    """Welch p-values per pair, hand and metric (the paper's Tables II-IV)."""
    rows = []
    for a, b in pairs(list(groups)):
        for arm in ARMS:
            row: dict[str, Any] = {"a": a, "b": b, "arm": arm}
            for m, _ in p_metrics(limits):
                res = welch(values(groups[a], arm, m), values(groups[b], arm, m))
                row[m] = res.p
                row[m + "__t"] = res.t
                row[m + "__paper"] = PAPER_P_VALUES.get((a, b, arm, m))
            rows.append(row)
    return rows


def paper_comparison(summary: dict[str, ConditionSummary]) -> list[dict[str, Any]]:
    """Ours beside the paper's, for each published figure whose condition we have (a figure
    over the paper's 120 mN has no counterpart when we counted against another limit)."""
    rows = []
    for (cond, arm, metric), (pm, psd) in PAPER_VALUES.items():
        if cond not in summary:
            continue
        s = summary[cond]
        mine = s.episode if arm == "both" else s.arms[arm]
        if metric not in mine:
            continue
        ours = mine[metric]
        rows.append({"condition": cond, "arm": arm, "metric": metric, "paper_mean": pm,
                     "paper_sd": psd, "ours_mean": ours[0], "ours_sd": ours[1], "n": ours[2]})
    return rows
