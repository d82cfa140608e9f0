"""Helpers shared by the benchmark scripts: timing statistics and the machine's description."""

from __future__ import annotations

import os
import platform

import numpy as np


def pct(samples_s: list[float] | np.ndarray, q: float) -> float:
    """Percentile in microseconds."""
    return float(np.percentile(np.asarray(samples_s) * 1e6, q))


def machine() -> str:
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
            f"load {load:.1f}, Python {platform.python_version()}")


def line(figure: str, ours: float, peer: float, unit: str, peer_name: str) -> str:
    ratio = ours / peer if peer else float("nan")
    return f"{figure}: ours={ours:.4g} peer={peer:.4g} ratio={ratio:.3g}  [{unit}; peer: {peer_name}]"
