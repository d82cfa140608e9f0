"""The watchdog of the ROS backend: zero velocity when anything goes quiet.

It runs in its own thread on absolute 10 ms deadlines, apart from the control loop, so a stuck
policy or a blocked loop cannot keep the last twist running::

    readings (per arm: joints, sclera force, pose) --age > stale_after_s--> trip
        (age = now - stamp of the last message, always, on one monotonic clock; judged while
        the loop commands, and by the backend before every publish, so a loop that resumes
        after a stall of its own meets its readings' true age at once)
    master getPid (own thread)             --silent > master_timeout_s--> trip
    commands                               --age > command_timeout_s---> publish zero (no trip)
    trip -> publish zero velocity on every arm, latch the reason; the backend then raises
            RobotConnectionError on its next observe/apply and never publishes a non-zero twist

The checks are plain methods (:meth:`Watchdog.check`) so that tests drive them with a fake clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from sherlearn.robot.ros.config import WATCHDOG_PERIOD_S


class Watchdog:
    """Ages of the required readings, the master and the commands.

    Args:
        channels: names of the readings that must stay fresh, e.g. ``"right/joints"``.
        stale_after_s: bound on a reading's age once armed.
        command_timeout_s: publish zero when no command came for this long.
        master_timeout_s: bound on the master's silence (when a master probe is given).
        zero: publishes zero velocity on every arm (must not raise).
        master_probe: blocking call that raises when the master does not answer.
        clock: monotonic seconds.

    Attributes:
        max_late_s: the thread's worst wake-up lateness on its 10 ms deadlines so far, while
            the control loop was commanding (a stalled loop's robots are already zeroed).
    """

    def __init__(self, channels: list[str], stale_after_s: float, command_timeout_s: float,
                 master_timeout_s: float, zero: Callable[[], None],
                 master_probe: Callable[[], object] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stale_after_s = stale_after_s
        self.command_timeout_s = command_timeout_s
        self.master_timeout_s = master_timeout_s
        self._zero = zero
        self._probe = master_probe
        self._clock = clock
        now = clock()
        self.seen: dict[str, float] = {c: -float("inf") for c in channels}
        self.master_ok_s = now
        self.last_command_s = now
        self.max_late_s = 0.0
        self._zeroed = True
        self.armed = False
        self.fault: str | None = None
        self.trip_s: float | None = None
        self._lock = threading.RLock()  # the backend holds it around check-and-publish
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ inputs
    def feed(self, channel: str, t_s: float) -> None:
        self.seen[channel] = t_s

    def commanded(self, t_s: float, nonzero: bool) -> None:
        """The control loop sent a command (zero or not) at ``t_s``."""
        self.last_command_s = t_s
        self._zeroed = not nonzero

    def arm(self) -> None:
        """Start judging reading ages (after the first readings came)."""
        self.armed = True

    def disarm(self) -> None:
        self.armed = False

    def clear(self) -> None:
        """Forget a trip (only after fresh readings are back: the backend's reconnect)."""
        with self._lock:
            self.fault = None
            self.trip_s = None
            self.master_ok_s = self._clock()

    # ------------------------------------------------------------------ checks
    def too_old(self, now: float) -> list[tuple[str, float]]:
        """(channel, age) of the readings older than the bound: age = now - stamp, nothing
        else (a stall of the loop or of this thread does not restart it)."""
        return [(c, now - t) for c, t in self.seen.items() if not now - t <= self.stale_after_s]

    def stale(self, now: float) -> list[tuple[str, float]]:
        """:meth:`too_old`, while the control loop commands; a loop silent for longer than
        ``command_timeout_s`` has had its robots zeroed already, and its first command after
        the silence meets the readings' true age (the backend checks before publishing)."""
        if now - self.last_command_s > self.command_timeout_s:
            return []
        return self.too_old(now)

    def stale_reason(self, old: list[tuple[str, float]]) -> str:
        names = ", ".join(f"{c} {age * 1e3:.0f} ms" for c, age in old)
        return (f"robot readings went stale ({names} old; bound {self.stale_after_s * 1e3:.0f} "
                "ms): is the robot node running?")

    def check(self, now: float) -> str | None:
        """One watchdog tick: trips (and returns the reason) or zeroes an idle command."""
        if self.fault is not None:
            return self.fault
        reason = None
        if self.armed:
            old = self.stale(now)
            if old:
                reason = self.stale_reason(old)
        if reason is None and self._probe is not None and now - self.master_ok_s > self.master_timeout_s:
            reason = (f"the ROS master stopped answering ({now - self.master_ok_s:.2f} s; bound "
                      f"{self.master_timeout_s:.2f} s)")
        if reason is not None:
            self.trip(reason, now)
            return reason
        if not self._zeroed and now - self.last_command_s > self.command_timeout_s:
            self._zero()
            self._zeroed = True
        return None

    def trip(self, reason: str, now: float | None = None) -> None:
        with self._lock:
            if self.fault is None:
                self.fault = reason
                self.trip_s = self._clock() if now is None else now
        self._zero()
        self._zeroed = True

    # ------------------------------------------------------------------ threads
    def start(self) -> None:
        self._stop.clear()
        self._threads = [threading.Thread(target=self._run, name="sherlearn-watchdog",
                                          daemon=True)]
        if self._probe is not None:
            self._threads.append(threading.Thread(target=self._poll_master,
                                                  name="sherlearn-master-probe", daemon=True))
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)

    def _run(self) -> None:
        next_s = self._clock()
        while not self._stop.is_set():
            now = self._clock()
            if now - self.last_command_s <= self.command_timeout_s:  # while the loop commands
                self.max_late_s = max(self.max_late_s, now - next_s)
            self.check(now)
            next_s += WATCHDOG_PERIOD_S
            delay = next_s - self._clock()
            if delay < -WATCHDOG_PERIOD_S:  # fell behind: realign, never burst
                next_s = self._clock()
                delay = 0.0
            self._stop.wait(max(0.0, delay))

    def _poll_master(self) -> None:
        assert self._probe is not None
        while not self._stop.is_set():
            try:
                self._probe()
                self.master_ok_s = self._clock()
            except Exception:  # noqa: BLE001 - any failure counts as silence
                pass
            self._stop.wait(0.1)
