"""Figures over episodes, in the metrics.json layout (DESIGN.md section 4)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sherlearn.metrics.episode import EPISODE_METRICS, EpisodeMetrics, arm_metric_names, jsonable
from sherlearn.metrics.limits import Limits, common_limits
from sherlearn.params import ARMS


def _summary(values: Sequence[float | None]) -> dict[str, float | int | None]:
    x = np.array([math.nan if v is None else v for v in values], dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"n": 0, "mean": None, "sd": None, "min": None, "max": None}
    return {"n": int(x.size), "mean": float(x.mean()),
            "sd": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "min": float(x.min()), "max": float(x.max())}


def aggregate(episodes: Sequence[EpisodeMetrics | Mapping[str, Any]],
              limits: Limits | None = None) -> dict[str, Any]:
    """Aggregate figures over episodes, in the metrics.json layout (DESIGN.md section 4).

    Each metric becomes ``{n, mean, sd, min, max}`` (SD with ddof=1, over the episodes whose
    value is known); ``success_rate`` comes with its 95% Wilson interval; ``limits`` says what
    the time-over figures counted against (:func:`common_limits` of the episodes).
    """
    from sherlearn.stats import wilson_interval

    rows = [e.to_dict() if isinstance(e, EpisodeMetrics) else dict(e) for e in episodes]
    lim = common_limits(rows, limits)
    known = [r["success"] for r in rows if r.get("success") is not None]
    k, n = int(sum(bool(s) for s in known)), len(known)
    lo, hi = wilson_interval(k, n) if n else (math.nan, math.nan)
    out: dict[str, Any] = {
        "episodes": len(rows),
        "successes": k,
        "success_rate": k / n if n else None,
        "success_rate_ci95": [lo, hi],
    }
    for name in EPISODE_METRICS:
        out[name] = _summary([r.get(name) for r in rows])
    done = [r.get("completion_time_s") for r in rows if r.get("success")]
    out["completion_time_success_s"] = _summary(done)
    out["arms"] = {arm: {m: _summary([r["arms"][arm].get(m) for r in rows])
                         for m in arm_metric_names(lim)} for arm in ARMS}
    out["limits"] = lim.to_dict()
    doc: dict[str, Any] = jsonable(out)
    return doc
