"""The paper's figures: bar charts per condition and hand, and an AFC force trace.

Matplotlib with the Agg backend, imported lazily; each function writes one PNG and returns
its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.metrics import Limits
from sherlearn.params import CONTROL_DT_S

HANDS = (("right", "dominant (right)"), ("left", "non-dominant (left)"))


def bar_metrics(limits: Limits | None = None) -> tuple[tuple[str, str], ...]:
    """The bar charts' metrics and titles, the time over the limit named after ``limits``."""
    lim = limits or Limits()
    return (
        ("sclera_force_mean_mN", "mean sclera force [mN]"),
        ("sclera_force_max_mN", "max sclera force [mN]"),
        (lim.over_limit_key, f"time over {lim.sclera_limit_mN:g} mN [%]"),
    )


BAR_METRICS = bar_metrics()
"""The bar charts at the default limits."""


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_charts(summary: Mapping[str, Mapping[str, Mapping[str, tuple[float, float, int]]]],
               path: Path, limits: Limits | None = None) -> Path:
    """Bars of mean +- SD per condition and hand: mean, max sclera force, % time over the
    sclera-force limit (``limits``, default 120 mN; a dashed line on the max chart).

    Args:
        summary: condition -> arm -> metric -> (mean, sd, n).
    """
    plt = _plt()
    lim = limits or Limits()
    metrics = bar_metrics(lim)
    conds = list(summary)
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6))
    x = np.arange(len(conds))
    width = 0.38
    for ax, (metric, label) in zip(np.atleast_1d(axes), metrics, strict=True):
        for k, (arm, hand) in enumerate(HANDS):
            means = [summary[c][arm][metric][0] for c in conds]
            sds = [summary[c][arm][metric][1] for c in conds]
            ax.bar(x + (k - 0.5) * width, np.nan_to_num(means), width, yerr=np.nan_to_num(sds),
                   capsize=3, label=hand, color=("tab:blue", "tab:orange")[k])
        if metric == "sclera_force_max_mN":
            ax.axhline(lim.sclera_limit_mN, color="r", ls="--", lw=0.8)
        ax.set_xticks(x, conds, rotation=20, ha="right", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.set_ylim(bottom=0.0, top=max(ax.get_ylim()[1], 1.0))
        ax.grid(axis="y", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def force_trace_figure(trace: Mapping[str, NDArray[np.floating]], path: Path,
                       title: str = "", limits: Limits | None = None,
                       dt_s: float = CONTROL_DT_S) -> Path:
    """F_x, F_y, |F| per hand with the AFC threshold and the sclera-force limit (``limits``,
    default 100 / 120 mN) and the AFC's desired trajectory.

    Args:
        trace: ``observation.sclera_force`` (T, 4) [N]; optional ``time_s`` or ``timestamp``
            (T,) [s], ``safety.desired_force`` (T, 4) [N], ``safety.afc_active`` (T, 4).
        dt_s: the sample period when the trace has no times.
    """
    plt = _plt()
    lim = limits or Limits()
    f = np.asarray(trace["observation.sclera_force"], dtype=float) * 1e3
    n = len(f)
    t = trace.get("time_s", trace.get("timestamp"))
    t = np.asarray(t, dtype=float) if t is not None and len(t) == n else np.arange(n) * dt_s
    fd = trace.get("safety.desired_force")
    act = trace.get("safety.afc_active")
    fig, axes = plt.subplots(2, 1, figsize=(9.5, 5.2), sharex=True)
    for ax, (_, hand), j in zip(axes, HANDS, (0, 2), strict=True):
        fx, fy = f[:, j], f[:, j + 1]
        ax.plot(t, fx, lw=0.8, color="tab:blue", label="$F_{sx}$")
        ax.plot(t, fy, lw=0.8, color="tab:green", label="$F_{sy}$")
        ax.plot(t, np.hypot(fx, fy), lw=1.1, color="k", label="$|F_s|$")
        if fd is not None:
            d = np.asarray(fd, dtype=float)[:, j:j + 2] * 1e3
            if act is not None:
                d = np.where(np.asarray(act, dtype=float)[:, j:j + 2] > 0.5, d, np.nan)
            else:
                d = np.where(d != 0, d, np.nan)
            ax.plot(t, d[:, 0], ls="--", lw=1.0, color="tab:blue", label="$f_{dx}$ (AFC)")
            ax.plot(t, d[:, 1], ls="--", lw=1.0, color="tab:green", label="$f_{dy}$ (AFC)")
        ax.axhline(lim.sclera_limit_mN, color="r", ls="--", lw=0.8,
                   label=f"{lim.sclera_limit_mN:g} mN limit")
        ax.axhline(lim.afc_threshold_mN, color="orange", ls=":", lw=0.8,
                   label=f"{lim.afc_threshold_mN:g} mN threshold")
        ax.set_ylabel("sclera force [mN]")
        ax.set_title(f"{hand}", fontsize=9)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="center right")
    axes[1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 0.83, 1.0))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def per_trial_figure(values: Mapping[str, Mapping[str, Sequence[float | None]]], metric: str,
                     path: Path) -> Path:
    """One metric per trial, per condition and hand (the paper's Fig. 7: the mean sclera force
    of each of the 50 trials).

    Args:
        values: condition -> arm -> per-trial values (None where unknown).
    """
    plt = _plt()
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
    for ax, (arm, hand) in zip(axes, HANDS, strict=True):
        for cond, per_arm in values.items():
            y = np.array([np.nan if v is None else v for v in per_arm[arm]], dtype=float)
            ax.plot(np.arange(1, len(y) + 1), y, marker=".", lw=0.6, label=cond)
        ax.set_xlabel("trial")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(hand, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(metric)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
