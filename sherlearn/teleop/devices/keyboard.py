"""Keyboard teleoperation through the MuJoCo viewer's key callback (no extra package).

The viewer reports key presses and the system's auto-repeat while a key is held (no
releases), so a key drives its axis for ``hold_s`` after its last event. Keys (GLFW codes):

=================  ===========================================================
Tab                switch the driven arm (right <-> left)
Enter              engage / release the driven arm (clutch and pedal together)
arrows             x (left/right), y (up/down) of the device frame
Page Up / Down     z
Home / End         rotate about x;   Insert / Delete: rotate about y
=================  ===========================================================

Some keys also toggle the viewer's own display options; these were chosen to avoid letters.
The velocity commanded is ``speed_mps`` / ``speed_radps`` in the device frame before the
BMAT scaling K (so 10 mm/s here is 1 mm/s at the tool with the default K).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np

from sherlearn.params import ARMS
from sherlearn.teleop.devices.base import DeviceReading, VirtualStylus

TAB, ENTER, INSERT, DELETE = 258, 257, 260, 261
RIGHT, LEFT, DOWN, UP, PAGE_UP, PAGE_DOWN, HOME, END = 262, 263, 264, 265, 266, 267, 268, 269
AXIS_KEYS: dict[int, tuple[int, float]] = {
    RIGHT: (0, 1.0), LEFT: (0, -1.0), UP: (1, 1.0), DOWN: (1, -1.0),
    PAGE_UP: (2, 1.0), PAGE_DOWN: (2, -1.0),
    HOME: (3, 1.0), END: (3, -1.0), INSERT: (4, 1.0), DELETE: (4, -1.0),
}


class KeyboardDevice:
    """Drives one arm at a time from key events (``on_key`` is the viewer's key_callback)."""

    name = "keyboard"
    arms: tuple[str, ...] = ARMS

    def __init__(self, speed_mps: float = 0.010, speed_radps: float = 0.2,
                 hold_s: float = 0.15) -> None:
        self.speed = np.array([speed_mps] * 3 + [speed_radps] * 3)
        self.hold_s = hold_s
        self.selected = "right"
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
        with self._lock:
            t = self._now if t_s is None else t_s
            if keycode == TAB:
                self.selected = "left" if self.selected == "right" else "right"
                self._last.clear()
            elif keycode == ENTER:
                self.engaged[self.selected] = not self.engaged[self.selected]
            elif keycode in AXIS_KEYS:
                self._last[keycode] = t

    def command(self, t_s: float) -> np.ndarray:
        """Device-frame velocity (6,) of the selected arm at ``t_s``."""
        cmd = np.zeros(6)
        for key, t in self._last.items():
            if t_s - t <= self.hold_s:
                axis, sign = AXIS_KEYS[key]
                cmd[axis] += sign
        return cmd * self.speed

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        with self._lock:
            self._now = t_s
            out = {}
            for arm in ARMS:
                cmd = self.command(t_s) if arm == self.selected else np.zeros(6)
                on = self.engaged[arm]
                s = self._stylus[arm].advance(t_s, cmd[:3], cmd[3:], on, 1.0 if on else 0.0)
                out[arm] = DeviceReading(s, "")
            return out
