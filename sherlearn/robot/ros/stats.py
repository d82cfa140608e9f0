"""What the ROS pair's command stream achieved: the rate, the period's spread and the latency
from the observation a command was computed from to its publish (``RosPair.stats()``, printed
once on close and by ``benchmarks/ros_rate.py``)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

HISTORY = 200_000
"""Commands kept for the figures (about half an hour at 100 Hz)."""


class CommandTimes:
    """Publish times and latencies of the commands one RosPair sent, and its late ticks."""

    def __init__(self, control_dt_s: float) -> None:
        self.control_dt_s = control_dt_s
        self.pub_times: deque[float] = deque(maxlen=HISTORY)
        self.latency: deque[float] = deque(maxlen=HISTORY)
        self.commands_sent = 0
        self.late_ticks = 0

    def sent(self, publish_s: float, observed_s: float) -> None:
        """A command left at ``publish_s``, computed from the observation of ``observed_s``."""
        self.commands_sent += 1
        self.pub_times.append(publish_s)
        self.latency.append(publish_s - observed_s)

    def stats(self, watchdog_late_max_s: float = math.nan) -> dict[str, float]:
        """Achieved command rate and latency (within episodes: gaps > 5 periods are skipped).

        ``latency_*``: from the observation a command was computed from to its publish.
        ``watchdog_late_max_ms``: the watchdog thread's worst wake-up lateness (jitter on its
        10 ms deadlines; the stop bound allows one period of it).
        """
        t = np.asarray(self.pub_times)
        d = np.diff(t) if t.size > 1 else np.zeros(0)
        d = d[d < 5 * self.control_dt_s]
        lat = np.asarray(self.latency)

        def pct(a: NDArray[np.float64], p: float) -> float:
            return float(np.percentile(a, p)) if a.size else math.nan

        return {
            "commands": float(self.commands_sent),
            "rate_hz": float(1.0 / d.mean()) if d.size else math.nan,
            "period_p50_ms": pct(d, 50) * 1e3, "period_p99_ms": pct(d, 99) * 1e3,
            "period_max_ms": float(d.max() * 1e3) if d.size else math.nan,
            "latency_p50_ms": pct(lat, 50) * 1e3, "latency_p99_ms": pct(lat, 99) * 1e3,
            "late_ticks": float(self.late_ticks),
            "watchdog_late_max_ms": watchdog_late_max_s * 1e3,
        }


def summary(s: dict[str, float]) -> str:
    """One line of :meth:`CommandTimes.stats`."""
    return (f"{int(s['commands'])} commands at {s['rate_hz']:.2f} Hz (period p50 "
            f"{s['period_p50_ms']:.2f} ms, p99 {s['period_p99_ms']:.2f} ms, max "
            f"{s['period_max_ms']:.1f} ms), observation->command latency p50 "
            f"{s['latency_p50_ms']:.2f} ms, p99 {s['latency_p99_ms']:.2f} ms, "
            f"{int(s['late_ticks'])} late ticks, watchdog woke up to "
            f"{s['watchdog_late_max_ms']:.1f} ms late")
