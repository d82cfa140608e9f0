"""The stand-in's microscope camera: offscreen renders on a thread of their own, so the 100 Hz
physics loop never waits for the GL renderer (software EGL here: ~5-30 ms a frame).

    physics loop (stand-in thread), a frame due:  camera idle? -> mjv_updateScene from the
        live MjData (CPU, well under a millisecond; the loop is the only writer of the data, so
        the scene is one consistent state) + the stamp -> hand over ; busy -> the frame is
        dropped (counted), never queued
    camera thread: its own GL context (mujoco.Renderer on the same model, as SimPair.render
        makes) -> mjr_render + read pixels (MuJoCo releases the GIL) -> publish(frame, stamp)

The frame equals ``SimPair.render`` of the same state (same model, camera and size).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError


class CameraThread:
    """Renders the scene's ``camera`` at ``size`` (height, width) and hands each frame to
    ``publish(frame, stamp)`` on its own thread.

    Raises:
        ConfigError: the renderer could not be made (no offscreen GL), in one line.
    """

    def __init__(self, model: Any, size: tuple[int, int],
                 publish: Callable[[NDArray[np.uint8], Any], None],
                 camera: str = "microscope") -> None:
        self.model, self.size, self.camera, self._publish = model, size, camera, publish
        self._renderer: Any = None
        self._stamp: Any = None
        self._job, self._idle, self._started = threading.Event(), threading.Event(), \
            threading.Event()
        self._stop = False
        self._error = ""
        self.frames = self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="standin-camera", daemon=True)
        self._thread.start()
        self._started.wait()
        if self._error:
            raise ConfigError(f"the stand-in's camera: offscreen rendering failed "
                              f"({self._error}); set MUJOCO_GL=egl")

    def offer(self, data: Any, stamp: Any) -> bool:
        """Capture ``data``'s scene now for the next frame; False (dropped) while busy."""
        if self._stop:
            return False
        if not self._idle.is_set():
            self.dropped += 1
            return False
        self._idle.clear()
        self._renderer.update_scene(data, camera=self.camera)
        self._stamp = stamp
        self._job.set()
        return True

    def _run(self) -> None:
        import mujoco

        try:
            self._renderer = mujoco.Renderer(self.model, *self.size)
        except Exception as err:  # noqa: BLE001 - GL errors have no common class
            self._error = str(err).splitlines()[0] if str(err) else type(err).__name__
        self._idle.set()
        self._started.set()
        if self._error:
            return
        try:
            while self._job.wait() and not self._stop:
                self._job.clear()
                frame: NDArray[np.uint8] = self._renderer.render()
                self._publish(frame, self._stamp)
                self.frames += 1
                self._idle.set()
        finally:
            self._renderer.close()

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (after the frame in hand) and release its renderer."""
        self._stop = True
        self._job.set()
        self._thread.join(timeout_s)
