"""Helpers shared by the benchmark scripts: timing statistics and the machine's description."""

from __future__ import annotations

import os
import platform
import time
from typing import Any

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


def timed_episodes(env: Any, policy: Any, seeds: range) -> tuple[int, float]:
    """Run one episode per seed; (ticks, seconds spent inside env.step). The policy's own time
    (its ``reset`` and ``before_step`` too, where it has them) is left out."""
    reset = getattr(policy, "reset", None)
    before = getattr(policy, "before_step", None)
    ticks, busy = 0, 0.0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        if callable(reset):
            reset()
        while True:
            if callable(before):
                before(env)
            act = policy(obs)
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = env.step(act)
            busy += time.perf_counter() - t0
            ticks += 1
            if term or trunc:
                break
    return ticks, busy
