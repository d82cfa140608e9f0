"""The input-device protocol, and the policy that turns device readings into the nominal twist.

Every device, simulated or real, reports per arm it drives a :class:`DeviceReading`: a pose
sample of its stylus (or of a virtual stylus that integrates a rate device's command), its
clutch and foot pedal, or no sample and the reason why. :class:`DeviceTeleop` runs each arm's
readings through the BMAT mapping (:class:`sherlearn.teleop.bmat.BmatArm`: into {B}, scaled by
K) and yields the nominal 12-D twist::

    device.read(t) -> {arm: DeviceReading} -> BmatArm.update(sample, R_SB) -> twist (12,)
                                            -> env.step -> safety layer -> robot

An arm whose device is missing, failed, or stopped sending gets a zero twist, and
``DeviceTeleop.status[arm]`` says why; the other arm goes on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sherlearn.errors import SherlearnError
from sherlearn.params import ARMS
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.bmat import BmatArm, BmatConfig, DeviceSample

Array = NDArray[np.float64]


class DeviceError(SherlearnError, RuntimeError):
    """An input device (or the viewer's display) is absent, failed, or stopped answering."""


@dataclass(frozen=True)
class DeviceReading:
    """What a device says about one arm at one instant: a sample, or why there is none."""

    sample: DeviceSample | None
    reason: str = ""


class InputDevice(Protocol):
    """A teleoperation input. ``arms``: the arms it drives (``"right"``, ``"left"``)."""

    name: str
    arms: tuple[str, ...]

    def open(self) -> None:
        """Connect; raises MissingDependencyError or DeviceError with the fix in the message."""

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        """The latest reading per driven arm (``t_s``: the caller's monotonic clock)."""

    def close(self) -> None: ...


class VirtualStylus:
    """Integrates a rate device's velocity command into a stylus pose (no workspace bound),
    so rate devices and pose devices share the BMAT path."""

    def __init__(self) -> None:
        self.position: Array = np.zeros(3)
        self.rotation: Array = np.eye(3)
        self._t: float | None = None

    def advance(self, t_s: float, v: Array, w: Array, engaged: bool,
                pedal: float) -> DeviceSample:
        dt = 0.0 if self._t is None else max(0.0, t_s - self._t)
        self._t = t_s
        self.position = self.position + np.asarray(v, dtype=float) * dt
        self.rotation = Rotation.from_rotvec(np.asarray(w, dtype=float) * dt).as_matrix() @ \
            self.rotation
        return DeviceSample(t_s, self.position.copy(), self.rotation.copy(), engaged, pedal)


def tool_rotations(obs: Mapping[str, NDArray[np.float32]]) -> dict[str, Array]:
    pose = np.asarray(obs["observation.tip_pose"], dtype=float)
    return {"right": quat_to_rot(pose[3:7]), "left": quat_to_rot(pose[10:14])}


class DeviceTeleop:
    """Policy-like: input devices -> nominal 12-D twist, through the BMAT mapping.

    Args:
        devices: the device of each arm (one device may drive both; an arm left out holds).
        configs: the BMAT mapping (R_SO, K, pedal) per arm; default :class:`BmatConfig`.
        strict: ``open()`` raises when a device cannot open; otherwise that arm holds and
            ``status`` says why.
        clock: monotonic time source [s].
    """

    def __init__(self, devices: Mapping[str, InputDevice],
                 configs: Mapping[str, BmatConfig] | None = None, strict: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.devices = dict(devices)
        self.arms = {a: BmatArm((configs or {}).get(a, BmatConfig())) for a in ARMS}
        self.strict = strict
        self.clock = clock
        self.status: dict[str, str] = {a: ("no device" if a not in self.devices else "")
                                       for a in ARMS}
        self._failed: dict[int, str] = {}

    def _unique(self) -> list[InputDevice]:
        seen: dict[int, InputDevice] = {}
        for d in self.devices.values():
            seen.setdefault(id(d), d)
        return list(seen.values())

    def open(self) -> None:
        for dev in self._unique():
            try:
                dev.open()
            except SherlearnError as err:
                if self.strict:
                    raise
                self._failed[id(dev)] = f"{dev.name}: {err}"

    def close(self) -> None:
        for dev in self._unique():
            try:
                dev.close()
            except Exception:  # noqa: BLE001 - closing must not mask the session's own error
                pass

    def reset(self) -> None:
        for a in self.arms.values():
            a.reset()

    def _readings(self) -> dict[str, DeviceReading]:
        t = self.clock()
        out: dict[str, DeviceReading] = {}
        for dev in self._unique():
            arms = [a for a, d in self.devices.items() if d is dev]
            if id(dev) in self._failed:
                for a in arms:
                    out[a] = DeviceReading(None, self._failed[id(dev)])
                continue
            try:
                got = dev.read(t)
            except Exception as err:  # noqa: BLE001 - a driver fault stops that device's arms
                got = {a: DeviceReading(None, f"{dev.name} failed: {err}") for a in arms}
            for a in arms:
                out[a] = got.get(a, DeviceReading(None, f"{dev.name} sent nothing for {a}"))
        return out

    def __call__(self, obs: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        rots = tool_rotations(obs)
        readings = self._readings()
        twist = np.zeros(12)
        for i, arm in enumerate(ARMS):
            rd = readings.get(arm)
            if rd is None:
                self.arms[arm].reset()
                continue
            res = self.arms[arm].update(rd.sample, rots[arm])
            self.status[arm] = rd.reason if rd.sample is None else res.reason
            twist[6 * i:6 * i + 6] = res.twist
        return twist.astype(np.float32)
