"""Keyboard teleoperation through the MuJoCo viewer's key callback (no extra package).

The viewer reports key presses (and, on most systems, the auto-repeat of a held key) but no
releases, so a key drives its axis for ``hold_s`` after its last event. Each arm has its own
keys (GLFW codes), so both can move at once; the left arm's are on the numeric keypad:

==================  ======================  =================================
axis (device {O})   right arm               left arm (keypad)
==================  ======================  =================================
engage / release    Enter                   Keypad Enter
x -/+               Left / Right arrow      4 / 6
y -/+               Down / Up arrow         2 / 8
z -/+               Page Down / Page Up     - / +
rotate about x -/+  End / Home              1 / 7
rotate about y -/+  Delete / Insert         3 / 9
==================  ======================  =================================

Engaging closes that arm's clutch and presses its pedal; release does both. Letters, digits,
Tab, Space and Backspace are left to the viewer (they toggle its display, pause, reset).
Arrow keys also step the viewer's history while it is paused. The velocity is ``speed_mps`` /
``speed_radps`` in the device frame before the BMAT scaling K (10 mm/s here is 1 mm/s at the
tool with the default K).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import ARMS
from sherlearn.teleop.devices.base import DeviceReading, VirtualStylus

ENTER, KP_ENTER = 257, 335
INSERT, DELETE, RIGHT, LEFT, DOWN, UP, PAGE_UP, PAGE_DOWN, HOME, END = range(260, 270)
KP_1, KP_2, KP_3, KP_4, KP_6, KP_7, KP_8, KP_9 = 321, 322, 323, 324, 326, 327, 328, 329
KP_SUBTRACT, KP_ADD = 333, 334
ENGAGE = {ENTER: "right", KP_ENTER: "left"}
AXIS_KEYS: dict[int, tuple[str, int, float]] = {
    RIGHT: ("right", 0, 1.0), LEFT: ("right", 0, -1.0), UP: ("right", 1, 1.0),
    DOWN: ("right", 1, -1.0), PAGE_UP: ("right", 2, 1.0), PAGE_DOWN: ("right", 2, -1.0),
    HOME: ("right", 3, 1.0), END: ("right", 3, -1.0), INSERT: ("right", 4, 1.0),
    DELETE: ("right", 4, -1.0),
    KP_6: ("left", 0, 1.0), KP_4: ("left", 0, -1.0), KP_8: ("left", 1, 1.0),
    KP_2: ("left", 1, -1.0), KP_ADD: ("left", 2, 1.0), KP_SUBTRACT: ("left", 2, -1.0),
    KP_7: ("left", 3, 1.0), KP_1: ("left", 3, -1.0), KP_9: ("left", 4, 1.0),
    KP_3: ("left", 4, -1.0),
}


class KeyboardDevice:
    """Drives both arms from key events (``on_key`` is the viewer's key_callback)."""

    name = "keyboard"
    arms: tuple[str, ...] = ARMS

    def __init__(self, speed_mps: float = 0.010, speed_radps: float = 0.2,
                 hold_s: float = 0.15) -> None:
        self.speed = np.array([speed_mps] * 3 + [speed_radps] * 3)
        self.hold_s = hold_s
        self.engaged = {a: False for a in ARMS}
        self._last: dict[int, float] = {}
        self._now = 0.0
        self._lock = threading.Lock()
        self._stylus = {a: VirtualStylus() for a in ARMS}

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def on_key(self, keycode: int, t_s: float | None = None) -> None:
        """A key event; ``t_s`` defaults to the time of the latest read."""
        with self._lock:
            if keycode in ENGAGE:
                arm = ENGAGE[keycode]
                self.engaged[arm] = not self.engaged[arm]
            elif keycode in AXIS_KEYS:
                self._last[keycode] = self._now if t_s is None else t_s

    def command(self, arm: str, t_s: float) -> NDArray[np.float64]:
        """Device-frame velocity (6,) of ``arm`` at ``t_s``."""
        cmd = np.zeros(6)
        for key, t in self._last.items():
            key_arm, axis, sign = AXIS_KEYS[key]
            if key_arm == arm and t_s - t <= self.hold_s:
                cmd[axis] += sign
        out: NDArray[np.float64] = cmd * self.speed
        return out

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        with self._lock:
            self._now = t_s
            out = {}
            for arm in ARMS:
                cmd = self.command(arm, t_s)
                on = self.engaged[arm]
                s = self._stylus[arm].advance(t_s, cmd[:3], cmd[3:], on, 1.0 if on else 0.0)
                out[arm] = DeviceReading(s, "")
            return out
