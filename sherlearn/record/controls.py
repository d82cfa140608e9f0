"""The controls of a record session: end early / re-record / stop, by keys or by code."""

from __future__ import annotations

import sys
import time
from typing import Any


class Controls:
    """End early / re-record / stop, set by keys (lerobot's listener) or by :meth:`poll`.

    Subclass and override :meth:`poll` to drive the controls from code (tests, scripts).
    """

    def __init__(self, keyboard: bool | None = None) -> None:
        self.events = {"exit_early": False, "rerecord_episode": False, "stop_recording": False}
        self._listener: Any = None
        use_keys = sys.stdin.isatty() if keyboard is None else keyboard
        if use_keys:
            try:
                from lerobot.utils.keyboard_input import init_keyboard_listener

                self._listener, self.events = init_keyboard_listener()
            except Exception as err:  # noqa: BLE001 - no TTY/display: run without keys
                print(f"sherlearn record: keyboard controls unavailable ({err})",
                      file=sys.stderr)

    @property
    def listening(self) -> bool:
        return self._listener is not None

    def poll(self, attempt: int, tick: int) -> None:
        """Called every control tick; the default does nothing."""

    def clear(self) -> None:
        self.events["exit_early"] = False
        self.events["rerecord_episode"] = False

    def close(self) -> None:
        if self._listener is not None:
            try:
                self._listener.stop()
            except Exception:  # noqa: BLE001, S110 - best effort on exit
                pass
            self._listener = None


def reset_phase(seconds: float, controls: Controls, out: Any) -> None:
    """The pause between episodes; the right arrow (``exit_early``) or a stop ends it."""
    print(f"reset phase: {seconds:g} s (right arrow skips)", file=out)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not controls.events["exit_early"] \
            and not controls.events["stop_recording"]:
        time.sleep(0.05)
    controls.events["exit_early"] = False
