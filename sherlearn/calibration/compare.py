"""Sim vs real logs, statistic by statistic, against issue 15's acceptance bars.

Each row: the real logs' mean +- SD (measured from ``../shared/data`` where present, else the
documented figure of DESIGN.md section 3), the simulated trials' mean +- SD, the acceptance
range, and PASS/FAIL on the simulated mean. The bars (issue 15, "Must show", real-log condition,
safety ``off``): per-trial max 217-352 mN; in-eye mean 92 +- 38 mN; % of in-eye time over
120 mN 7-43; |dF/dt| p95 within 2x of the real one; |dF/dt| max at least 1 N/s; force-depth
correlation >= 0.5.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sherlearn.calibration.stats import STAT_NAMES, Summary, Trace, summarize, trial_stats

LABELS = {
    "max_mN": "per-trial max, mN",
    "in_eye_mean_mN": "in-eye mean, mN",
    "pct_over_120mN": "% in-eye time over 120 mN",
    "dfdt_p95_mNps": "|dF/dt| p95 (5 Hz low-pass), mN/s",
    "dfdt_max_mNps": "|dF/dt| max, mN/s",
    "force_depth_r": "force-depth correlation r",
    "in_eye_frac": "fraction of the trial in the eye",
    "duration_s": "trial length, s",
}

FITTED_STATS = ("in_eye_mean_mN", "max_mN")
"""The statistics the real-log operator's two amplitudes are fitted to (calibration.fit);
every other row is a prediction."""

DOCUMENTED: dict[str, tuple[float, float]] = {
    "max_mN": (310.0, 43.0), "in_eye_mean_mN": (92.0, 19.0), "pct_over_120mN": (25.0, 9.0),
    "dfdt_p95_mNps": (354.0, 75.0), "dfdt_max_mNps": (1500.0, 330.0),
    "force_depth_r": (0.71, math.nan), "in_eye_frac": (0.5, math.nan),
    "duration_s": (17.5, 1.7),
}
"""DESIGN.md section 3 (used where the logs are absent); r is smoothed001.csv's."""


@dataclass(frozen=True)
class Row:
    key: str
    real: Summary
    sim: Summary
    lo: float | None
    hi: float | None
    bar: str
    inside: int = 0
    """How many simulated trials have this statistic inside the bar."""

    @property
    def verdict(self) -> str:
        if self.lo is None and self.hi is None:
            return ""
        m = self.sim.mean
        return "PASS" if _inside(m, self.lo, self.hi) else "FAIL"

    def to_dict(self) -> dict[str, object]:
        return {"statistic": self.key, "label": LABELS[self.key], "real": self.real.to_dict(),
                "sim": self.sim.to_dict(), "accept_lo": self.lo, "accept_hi": self.hi,
                "bar": self.bar, "verdict": self.verdict, "trials_inside": self.inside}


def bars(real: dict[str, Summary]) -> dict[str, tuple[float | None, float | None, str]]:
    """The acceptance range of each statistic (the p95 bar from the real p95 given)."""
    p95 = real["dfdt_p95_mNps"].mean
    return {
        "max_mN": (217.0, 352.0, "217-352 (the logs' range)"),
        "in_eye_mean_mN": (54.0, 130.0, "92 +- 38"),
        "pct_over_120mN": (7.0, 43.0, "7-43"),
        "dfdt_p95_mNps": (p95 / 2, p95 * 2, f"within 2x of {p95:.0f}"),
        "dfdt_max_mNps": (1000.0, None, ">= 1000"),
        "force_depth_r": (0.5, None, ">= 0.5"),
        "in_eye_frac": (None, None, "(about half)"),
        "duration_s": (None, None, "(15-21)"),
    }


def real_summaries(robot_logs: Sequence[Trace], force_log: Trace | None) -> dict[str, Summary]:
    """The real logs' statistics: per-log over the nine robot logs; the force-depth r from
    smoothed001.csv (the one log with a depth); documented figures where the data are absent."""
    out: dict[str, Summary] = {}
    per = [trial_stats(t) for t in robot_logs]
    for k in STAT_NAMES:
        s = summarize([p[k] for p in per]) if per else Summary(math.nan, math.nan, math.nan,
                                                              math.nan, 0)
        if not s.n:
            m, sd = DOCUMENTED[k]
            s = Summary(m, sd, math.nan, math.nan, 0)
        out[k] = s
    if force_log is not None:
        r = trial_stats(force_log)["force_depth_r"]
        out["force_depth_r"] = Summary(r, math.nan, r, r, 1)
    return out


def _inside(v: float, lo: float | None, hi: float | None) -> bool:
    return math.isfinite(v) and (lo is None or v >= lo) and (hi is None or v <= hi)


def compare(real: dict[str, Summary], sim_traces: Sequence[Trace]) -> list[Row]:
    """One row per statistic: PASS/FAIL on the simulated mean; ``inside`` counts the trials."""
    per = [trial_stats(t) for t in sim_traces]
    accept = bars(real)
    return [Row(k, real[k], summarize([p[k] for p in per]), *accept[k],
                sum(_inside(p[k], *accept[k][:2]) for p in per)) for k in STAT_NAMES]


def _pm(s: Summary, digits: int) -> str:
    if not math.isfinite(s.mean):
        return "-"
    sd = f" +- {s.sd:.{digits}f}" if math.isfinite(s.sd) and s.n != 1 else ""
    rng = f" ({s.lo:.{digits}f}-{s.hi:.{digits}f})" if s.n > 1 else ""
    return f"{s.mean:.{digits}f}{sd}{rng}"


def table_text(rows: Sequence[Row]) -> str:
    """The rows as a fixed-width text table."""
    head = ("statistic", "real logs", "sim", "", "accept", "mean", "trials in")
    lines = [head]
    for r in rows:
        d = 2 if r.key in ("force_depth_r", "in_eye_frac") else 0
        k = f"{r.inside}/{r.sim.n}" if r.verdict else ""
        role = "fitted" if r.key in FITTED_STATS else "input" if r.key == "duration_s" \
            else "predicted"
        lines.append((LABELS[r.key], _pm(r.real, d), _pm(r.sim, d), role, r.bar, r.verdict, k))
    widths = [max(len(x[i]) for x in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(x, widths, strict=True)).rstrip()
                     for x in lines)
