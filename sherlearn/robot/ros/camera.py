"""The microscope camera of the ROS pair: the latest ``sensor_msgs/Image`` of a topic, as
``RosPair.render(camera, height, width)`` returns it to the environment's vision step.

    camera driver / stand-in --sensor_msgs/Image (rgb8 ...)--> CameraFeed (rospy thread: decode
    to (H, W, 3) uint8 RGB, stamp on arrival on this process's clock) --> frame(h, w): the
    newest frame, resized (nearest) to the asked size

The topic is subscribed on the first ``frame`` call (then kept until ``RosPair.close``): a
session without vision or video never receives an image, and the stand-in, which renders
only while someone subscribes, spends no CPU on a camera nobody reads.

Which frame: the newest one that arrived (queue of one: never an old frame from a backlog),
and, after ``RosPair.reset_episode``, one rendered after the robot side applied the reset
(:meth:`CameraFeed.since`, by the frame's header stamp), so a new trial never starts on the
last trial's view.

Frames that stop: the frame is returned as long as it is at most ``stale_after_s`` old (on
arrival; ``RosPairConfig.camera_stale_after_s``, 0.5 s, a dozen frames at 25 Hz); older, the
call raises :class:`~sherlearn.errors.RobotConnectionError` naming the topic (RosPair publishes
zero velocity first): a policy never acts on a frozen view. No frame at all within
``wait_s`` of the first call: the same error, saying that the stand-in or the microscope's
camera driver must publish the topic. The camera feeds no watchdog channel: the robots' own
readings keep the safety bounds; a pair with vision off never needs a frame.

Registration: :func:`load_calibration` reads ``RosPairConfig.camera_calibration`` (the camera
model's JSON, :class:`sherlearn.perception.camera.PinholeCamera`); ``RosPair.camera_model`` is
what the environment's vision step uses in place of the bundled scene's microscope.

Figures (:meth:`CameraFeed.stats`): frames received, their rate, and the latency from the
frame's header stamp (the publisher's wall clock at render) to its arrival here (the same
machine, or clocks kept in step with NTP/chrony on two).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, RobotConnectionError
from sherlearn.perception.camera import PinholeCamera
from sherlearn.robot.ros import msgs

HISTORY = 20_000
"""Frames kept for the figures (about 13 minutes at 25 Hz)."""


class CameraFeed:
    """The latest frame of one ``sensor_msgs/Image`` topic (see the module docstring).

    Args:
        rospy: the started rospy (:func:`sherlearn.robot.ros.node.ensure_node`).
        topic: the image topic.
        stale_after_s: the newest frame's age beyond which :meth:`frame` raises.
        wait_s: how long :meth:`frame` waits for a (post-reset) frame.
        on_lost: called before :meth:`frame` raises RobotConnectionError (RosPair: zero
            velocity on both arms).
    """

    def __init__(self, rospy: Any, topic: str, stale_after_s: float, wait_s: float,
                 on_lost: Callable[[], None] = lambda: None) -> None:
        self.topic, self.stale_after_s, self.wait_s = topic, stale_after_s, wait_s
        self._on_lost = on_lost
        self._lock = threading.Lock()
        self._latest: tuple[float, float, NDArray[np.uint8]] | None = None  # arrival, stamp, rgb
        self._since = -math.inf
        self._error = ""
        self.arrivals: deque[float] = deque(maxlen=HISTORY)
        self.latency: deque[float] = deque(maxlen=HISTORY)
        self._rospy, self._sub = rospy, None

    def subscribe(self) -> None:
        """Listen to the topic (done by the first :meth:`frame`: a pair whose environment never
        asks for a frame never subscribes, and the stand-in renders only for subscribers)."""
        if self._sub is None:  # a large buffer: rospy's 64 KiB with a queue of 1 delays images
            self._sub = self._rospy.Subscriber(
                self.topic, msgs.msg_class("sensor_msgs/Image"), self._on_image, queue_size=1,
                buff_size=1 << 24, tcp_nodelay=True)

    def _on_image(self, msg: Any) -> None:
        arrival, wall = time.monotonic(), time.time()
        try:
            rgb = msgs.read_image(msg)
        except ValueError as err:
            self._error = f"the camera topic {self.topic}: {err}"
            return
        stamp = msg.header.stamp.to_sec() if hasattr(msg.header.stamp, "to_sec") else 0.0
        with self._lock:
            self._error = ""
            self._latest = (arrival, stamp if stamp > 0 else wall, rgb)
            self.arrivals.append(arrival)
            self.latency.append(wall - stamp if stamp > 0 else math.nan)

    def since(self, stamp_s: float) -> None:
        """From now on only frames stamped at or after ``stamp_s`` (wall clock) count."""
        with self._lock:
            self._since = stamp_s

    def _usable(self) -> tuple[float, float, NDArray[np.uint8]] | None:
        with self._lock:
            got = self._latest
            return got if got is not None and got[1] >= self._since else None

    def frame(self, height: int, width: int) -> NDArray[np.uint8]:
        """The newest frame as (height, width, 3) uint8 RGB (see the module docstring).

        Raises:
            RobotConnectionError: no frame within ``wait_s``, or the newest older than
                ``stale_after_s``.
            ConfigError: the topic's frames cannot be read (their encoding), or a bad size.
        """
        if height < 1 or width < 1:
            raise ConfigError(f"render size {height}x{width}: both must be >= 1 pixel")
        self.subscribe()
        deadline = time.monotonic() + self.wait_s
        got = self._usable()
        while got is None and time.monotonic() < deadline and not self._error:
            time.sleep(0.002)
            got = self._usable()
        if self._error:
            raise ConfigError(self._error)
        if got is None:
            self._on_lost()
            raise RobotConnectionError(
                f"no microscope image on {self.topic} within {self.wait_s:.1f} s: the stand-in "
                "(`sherlearn standin`) or the microscope camera's driver must publish "
                "sensor_msgs/Image there (RosPairConfig.camera_topic); zero velocity published")
        age = time.monotonic() - got[0]
        if age > self.stale_after_s:
            self._on_lost()
            raise RobotConnectionError(
                f"the newest microscope image on {self.topic} is {age:.2f} s old (bound "
                f"{self.stale_after_s:.2f} s): the camera stopped; zero velocity published")
        return msgs.resize_nearest(got[2], height, width)

    def unregister(self) -> None:
        """Stop listening; print the figures (stderr) when frames came."""
        if self._sub is not None:
            self._sub.unregister()
            self._sub = None
        if self.arrivals:
            print(f"sherlearn ros camera: {summary(self.stats())}", file=sys.stderr)

    def stats(self) -> dict[str, float]:
        """Frames received, their rate (gaps over 1 s skipped: between episodes) and the
        stamp-to-arrival latency."""
        with self._lock:
            t, lat = np.asarray(self.arrivals), np.asarray(self.latency)
        d = np.diff(t) if t.size > 1 else np.zeros(0)
        d = d[d < 1.0]
        lat = lat[np.isfinite(lat)]

        def pct(a: NDArray[np.float64], p: float) -> float:
            return float(np.percentile(a, p)) * 1e3 if a.size else math.nan

        return {"frames": float(t.size), "rate_hz": float(1.0 / d.mean()) if d.size else math.nan,
                "gap_max_ms": float(d.max()) * 1e3 if d.size else math.nan,
                "latency_p50_ms": pct(lat, 50), "latency_p99_ms": pct(lat, 99),
                "latency_max_ms": float(lat.max()) * 1e3 if lat.size else math.nan}


def summary(s: dict[str, float]) -> str:
    """One line of :meth:`CameraFeed.stats`."""
    return (f"{int(s['frames'])} camera frames at {s['rate_hz']:.1f} Hz (largest gap "
            f"{s['gap_max_ms']:.0f} ms), stamp->arrival latency p50 {s['latency_p50_ms']:.1f} "
            f"ms, p99 {s['latency_p99_ms']:.1f} ms, max {s['latency_max_ms']:.1f} ms")


def frame_of(feed: CameraFeed | None, camera: str, height: int, width: int) -> NDArray[np.uint8]:
    """``RosPair.render``: the ``microscope`` camera's frame; ConfigError for another camera or
    a pair without one (``camera_topic`` empty)."""
    if feed is None or camera != "microscope":
        raise ConfigError(f"the ROS pair has no camera {camera!r}: it has the microscope on "
                          "RosPairConfig.camera_topic (set it; empty means none)")
    return feed.frame(height, width)


def load_calibration(path: str) -> PinholeCamera | None:
    """The real microscope's camera model and registration to the right base {S}
    (``RosPairConfig.camera_calibration``, a :meth:`PinholeCamera.to_json` file), or None:
    the environment's vision step then takes the bundled scene's own values."""
    return PinholeCamera.from_json(path) if path else None
