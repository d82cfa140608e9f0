"""3Dconnexion SpaceMouse (``pyspacemouse``) and gamepads (``pygame``): rate devices.

Both are imported only when opened; without the package, ``open()`` raises
MissingDependencyError naming the pip command.

SpaceMouse: drives one arm; the puck's six axes (-1..1) command the device-frame velocity
(full deflection = ``speed_mps`` / ``speed_radps``, before K); the arm is engaged while
button 0 is held (a deadman: let go and the arm holds).

Gamepad: drives both arms; left stick = left arm x/y, right stick = right arm x/y, the
triggers z (right trigger +, left -, for the engaged arm(s)); each shoulder button is that arm's
deadman (hold to move).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import ModuleType
from typing import Any

import numpy as np

from sherlearn.errors import MissingDependencyError
from sherlearn.params import ARMS
from sherlearn.teleop.devices.base import DeviceError, DeviceReading, VirtualStylus


def _import(module: str, pip: str, extra: str = "") -> ModuleType:
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingDependencyError(
            f"the {module} package is needed for this device: pip install {pip}{extra} "
            f"({err})") from None


class SpaceMouseDevice:
    name = "spacemouse"

    def __init__(self, arm: str = "right", speed_mps: float = 0.02, speed_radps: float = 0.3,
                 deadzone: float = 0.05) -> None:
        self.arms: tuple[str, ...] = (arm,)
        self.speed = np.array([speed_mps] * 3 + [speed_radps] * 3)
        self.deadzone = deadzone
        self._mod: Any = None
        self._stylus = VirtualStylus()

    def open(self) -> None:
        self._mod = _import("pyspacemouse", "pyspacemouse",
                            " (and the hidapi library: apt-get install libhidapi-hidraw0)")
        if not self._mod.open():
            self._mod = None
            raise DeviceError("no SpaceMouse found (is it plugged in, and may this user read "
                              "its hidraw device? see the pyspacemouse udev rules)")

    def close(self) -> None:
        if self._mod is not None and hasattr(self._mod, "close"):
            self._mod.close()
        self._mod = None

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        arm = self.arms[0]
        if self._mod is None:
            return {arm: DeviceReading(None, "SpaceMouse not open")}
        st = self._mod.read()
        if st is None:
            return {arm: DeviceReading(None, "SpaceMouse sent no state")}
        axes = np.array([st.x, st.y, st.z, st.roll, st.pitch, st.yaw], dtype=float)
        axes[np.abs(axes) < self.deadzone] = 0.0
        buttons = list(getattr(st, "buttons", []) or [])
        on = bool(buttons and buttons[0])
        cmd = axes * self.speed
        s = self._stylus.advance(t_s, cmd[:3], cmd[3:], on, 1.0 if on else 0.0)
        return {arm: DeviceReading(s, "")}


class GamepadDevice:
    name = "gamepad"
    arms: tuple[str, ...] = ARMS

    def __init__(self, index: int = 0, speed_mps: float = 0.02, deadzone: float = 0.1) -> None:
        self.index = index
        self.speed = speed_mps
        self.deadzone = deadzone
        self._pg: Any = None
        self._js: Any = None
        self._stylus = {a: VirtualStylus() for a in ARMS}

    def open(self) -> None:
        self._pg = _import("pygame", "pygame")
        self._pg.init()
        self._pg.joystick.init()
        if self._pg.joystick.get_count() <= self.index:
            raise DeviceError(f"no gamepad #{self.index} found "
                              f"({self._pg.joystick.get_count()} connected)")
        self._js = self._pg.joystick.Joystick(self.index)
        self._js.init()

    def close(self) -> None:
        if self._pg is not None:
            self._pg.joystick.quit()
        self._pg = self._js = None

    def _axis(self, k: int) -> float:
        v = float(self._js.get_axis(k)) if k < self._js.get_numaxes() else 0.0
        return 0.0 if abs(v) < self.deadzone else v

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        if self._js is None:
            return {a: DeviceReading(None, "gamepad not open") for a in ARMS}
        self._pg.event.pump()
        # SDL layout: 0,1 left stick; 3,4 right stick; 2,5 triggers (-1 released .. 1)
        z = 0.5 * ((self._axis(5) + 1.0) - (self._axis(2) + 1.0))
        sticks = {"left": (self._axis(0), -self._axis(1)), "right": (self._axis(3), -self._axis(4))}
        deadman = {"left": 4, "right": 5}
        out = {}
        for arm in ARMS:
            b = deadman[arm]
            on = bool(self._js.get_button(b)) if b < self._js.get_numbuttons() else False
            v = np.array([*sticks[arm], z]) * self.speed
            s = self._stylus[arm].advance(t_s, v, np.zeros(3), on, 1.0 if on else 0.0)
            out[arm] = DeviceReading(s, "")
        return out
