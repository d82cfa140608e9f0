"""The calibration figure: real vs simulated force traces, force vs depth, and the per-trial
statistics side by side."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sherlearn.calibration.stats import Array, Trace, lowpass, trial_stats

SHOWN = 3  # traces per panel


def _traces(ax: object, traces: Sequence[Trace], title: str) -> None:
    for tr in traces[:SHOWN]:
        ax.plot(tr.time_s, tr.force_n * 1e3, lw=0.8, label=tr.label)  # type: ignore[attr-defined]
    ax.axhline(120, color="r", ls="--", lw=0.8)  # type: ignore[attr-defined]
    ax.set(title=title, xlabel="time [s]", ylabel="sclera force [mN]")  # type: ignore[attr-defined]
    ax.legend(fontsize=7)  # type: ignore[attr-defined]


def _depth(ax: object, force_log: Trace | None, sim: Sequence[Trace]) -> None:
    edges = np.arange(0.0, 0.030, 0.002)

    def binned(trs: Sequence[Trace]) -> tuple[Array, Array]:
        f = np.concatenate([lowpass(t.time_s, t.force_n) for t in trs])
        d = np.concatenate([t.depth_m for t in trs if t.depth_m is not None])
        m = f > 0.005
        mids, means = [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            k = m & (d >= lo) & (d < hi)
            if k.sum() > 20:
                mids.append((lo + hi) / 2 * 1e3)
                means.append(f[k].mean() * 1e3)
        return np.array(mids), np.array(means)

    if force_log is not None:
        ax.plot(*binned([force_log]), "ko-", label="real (smoothed001.csv)")  # type: ignore[attr-defined]
    if sim:
        ax.plot(*binned(sim), "s-", color="tab:blue", label="sim")  # type: ignore[attr-defined]
    ax.set(title="in-eye force vs insertion depth (bin means)",  # type: ignore[attr-defined]
           xlabel="depth [mm]", ylabel="sclera force [mN]")
    ax.legend(fontsize=7)  # type: ignore[attr-defined]


def _stats(ax: object, real: Sequence[Trace], sim: Sequence[Trace]) -> None:
    keys = ("max_mN", "in_eye_mean_mN", "dfdt_p95_mNps")
    for i, group in enumerate((real, sim)):
        per = [trial_stats(t) for t in group]
        for j, k in enumerate(keys):
            v = [p[k] for p in per]
            x = j + (i - 0.5) * 0.3 + np.random.default_rng(j).uniform(-0.05, 0.05, len(v))
            ax.plot(x, v, "o", ms=3, color="k" if i == 0 else "tab:blue",  # type: ignore[attr-defined]
                    label=("real logs" if i == 0 else "sim") if j == 0 else None)
    ax.set_xticks(range(len(keys)), ["max mN", "in-eye mean mN", "|dF/dt| p95 mN/s"])  # type: ignore[attr-defined]
    ax.set(title="per trial", yscale="log")  # type: ignore[attr-defined]
    ax.legend(fontsize=7)  # type: ignore[attr-defined]


def calibration_figure(real: Sequence[Trace], force_log: Trace | None, sim: Sequence[Trace],
                       path: Path) -> Path:
    """Write the figure (PNG) and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    _traces(axes[0, 0], real, "real logs (right tool, one hand, no force control)")
    _traces(axes[0, 1], sim, "simulated: the same protocol, safety off")
    _depth(axes[1, 0], force_log, sim)
    _stats(axes[1, 1], real, sim)
    ymax = max([float(t.force_n.max()) * 1e3 for t in (*real[:SHOWN], *sim[:SHOWN])] + [150.0])
    for ax in axes[0]:
        ax.set_ylim(-5, ymax * 1.05)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
