"""The teleop window: MuJoCo's passive viewer on the microscope, a side view, the keys on screen.

::

    env.sim (model, data) -> mujoco.viewer.launch_passive: a GLFW window, its own render thread
      main view    the scene's ``microscope`` camera on the visual axis: the fundus fills it
      bottom right a side view of the eye and both tools (mujoco.Renderer, offscreen, every
                   ``SIDE_PERIOD_S`` of wall time or less often, to take at most ``SIDE_SHARE``
                   of it; dropped with a note where it cannot render)
      top left     the keys of the devices in use and of the viewer
      bottom left  live sclera forces, time, pins (``session.status_text``)

The viewer's ``set_texts`` and ``set_images`` wait for the window's next frame (~90 ms a call
with Mesa's software GL under Xvfb here; a frame at the screen's refresh on a GPU): called on every
control tick, as before, they held the loop to 0.1x real time. A thread of the viewer's own hands
the latest overlays over, so ``show`` only copies the state (``sync``, ~20 us).

The viewer's own panels start hidden (Tab and Shift+Tab show them); ``[`` and ``]`` step through
the scene's cameras and Esc frees the camera, as in MuJoCo's viewer.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

MICROSCOPE_CAMERA = "microscope"
SIDE_SIZE = (240, 320)  # (H, W) of the side-view inset [px]
SIDE_MARGIN = 10  # inset's gap to the window's right and bottom edges [px]
SIDE_CAMERA = {"distance": 0.05, "azimuth": 120.0, "elevation": -20.0}  # [m], [deg], [deg]
SIDE_PERIOD_S = 0.25  # shortest wall-clock time between side-view renders [s]
SIDE_SHARE = 0.2  # the most of the loop's wall time the side view may take (software GL: ~0.15 s
# a render under load here, so one every 0.75 s; a GPU: every SIDE_PERIOD_S)
SCLERA_GROUP = 3  # the translucent sclera's geom group: shown in the side view only

RIGHT_KEYS = (("right arm", "Enter engages / releases"),
              ("  x, y", "Left Right, Down Up arrows"),
              ("  z (along the tool)", "Page Down / Page Up"),
              ("  turn about x, y", "End Home, Delete Insert"))
LEFT_KEYS = (("left arm (keypad)", "Enter engages / releases"),
             ("  x, y", "4 6, 2 8"),
             ("  z (along the tool)", "- / +"),
             ("  turn about x, y", "1 7, 3 9"))
VIEWER_KEYS = (("view", "[ ] cameras, Esc free, Tab panels"),
               ("stop", "close the window"))


def key_help(keyboard_arms: Sequence[str], others: dict[str, str] | None = None,
             operator: str | None = None) -> tuple[str, str]:
    """Two columns (labels, values) naming the keys of the arms driven by the keyboard.

    Args:
        keyboard_arms: the arms the keyboard drives (``"right"``, ``"left"``).
        others: arm -> device name, for the arms driven by another device.
        operator: the simulated surgeon's ``MODE:POSTURE``, when one drives instead.
    """
    rows: list[tuple[str, str]] = []
    if operator:
        rows.append(("driven by", f"a simulated surgeon ({operator})"))
    if "right" in keyboard_arms:
        rows += RIGHT_KEYS
    if "left" in keyboard_arms:
        rows += LEFT_KEYS
    for arm, device in (others or {}).items():
        rows.append((f"{arm} arm", "holds" if device == "none" else f"{device} device"))
    rows += VIEWER_KEYS
    return "\n".join(r[0] for r in rows), "\n".join(r[1] for r in rows)


class SideView:
    """An offscreen render of the eye and both tools from the side, ``SIDE_SIZE`` pixels."""

    def __init__(self, model: Any, data: Any) -> None:
        import mujoco

        self._data = data
        self._renderer = mujoco.Renderer(model, *SIDE_SIZE)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        eye = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "eye")
        self._camera.lookat[:] = data.xpos[eye] if eye >= 0 else model.stat.center
        for name, value in SIDE_CAMERA.items():
            setattr(self._camera, name, value)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[SCLERA_GROUP] = 1

    def render(self) -> Any:
        """RGB uint8 (H, W, 3), top row first."""
        self._renderer.update_scene(self._data, camera=self._camera, scene_option=self._option)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


def microscope_camera_id(model: Any) -> int:
    """The scene's microscope camera; ConfigError naming the cameras if it has none."""
    import mujoco

    from sherlearn.errors import ConfigError

    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, MICROSCOPE_CAMERA)
    if cam < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ConfigError(f"the scene has no {MICROSCOPE_CAMERA!r} camera (it has: "
                          f"{', '.join(names) or 'none'})")
    return int(cam)


class TeleopViewer:
    """The passive viewer set up for a person at the controls; ``show`` once per control tick."""

    def __init__(self, handle: Any, model: Any, data: Any, help_text: tuple[str, str],
                 side: bool = True) -> None:
        import mujoco

        self._mujoco = mujoco
        self.handle = handle
        self.help_text = help_text
        with handle.lock():
            handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            handle.cam.fixedcamid = microscope_camera_id(model)
        self.side: SideView | None = None
        if side:
            try:
                self.side = SideView(model, data)
            except Exception as err:  # noqa: BLE001 - GL back ends fail in their own ways
                print(f"sherlearn teleop: no side view ({type(err).__name__}: {err}); set "
                      "MUJOCO_GL=egl for it", file=sys.stderr)
        self._next_side = 0.0
        self._pending: dict[str, Any] = {}  # the latest overlays not yet handed to the window
        self._closed = False
        self._wake = threading.Condition()
        self._overlays = threading.Thread(target=self._hand_over, name="teleop-overlays",
                                          daemon=True)
        self._overlays.start()

    @classmethod
    def open(cls, model: Any, data: Any, help_text: tuple[str, str],
             key_callback: Callable[[int], None] | None = None,
             side: bool = True) -> TeleopViewer:
        """Open the window (GLFW; a display is needed) on the microscope view.

        The side view needs an offscreen context of its own beside the window's: set
        ``MUJOCO_GL=egl`` before mujoco is first imported (``sherlearn teleop`` does).
        """
        import mujoco.viewer

        handle = mujoco.viewer.launch_passive(model, data, key_callback=key_callback,
                                              show_left_ui=False, show_right_ui=False)
        return cls(handle, model, data, help_text, side=side)

    def is_running(self) -> bool:
        return bool(self.handle.is_running())

    def show(self, labels: str, values: str) -> None:
        """Hand the new state to the window, the keys and the live status (two columns) to the
        overlay thread; renders the side view every ``SIDE_PERIOD_S`` (here, where the state
        is whole between two ticks)."""
        mj = self._mujoco
        small, large = mj.mjtFontScale.mjFONTSCALE_100, mj.mjtFontScale.mjFONTSCALE_150
        pending: dict[str, Any] = {
            "texts": [(small, mj.mjtGridPos.mjGRID_TOPLEFT, *self.help_text),
                      (large, mj.mjtGridPos.mjGRID_BOTTOMLEFT, labels, values)]}
        now = time.monotonic()
        if self.side is not None and now >= self._next_side:
            rect = self.side_rect()
            if rect is not None:
                pending["images"] = (rect, self.side.render())
            spent = time.monotonic() - now
            self._next_side = now + max(SIDE_PERIOD_S, spent / SIDE_SHARE)
        with self._wake:
            self._pending.update(pending)
            self._wake.notify()
        self.handle.sync()

    def _hand_over(self) -> None:
        """The overlay thread: the latest texts and side image, each as the window takes it."""
        while True:
            with self._wake:
                self._wake.wait_for(lambda: bool(self._pending) or self._closed)
                if self._closed:
                    return
                pending, self._pending = self._pending, {}
            if "texts" in pending:
                self.handle.set_texts(pending["texts"])
            if "images" in pending:
                self.handle.set_images(pending["images"])

    def side_rect(self) -> Any:
        """The inset's rectangle, bottom right of the window; None while it does not fit."""
        vp = self.handle.viewport
        h, w = SIDE_SIZE
        if vp is None or vp.width < 2 * w or vp.height < 2 * h:
            return None
        return self._mujoco.MjrRect(vp.left + vp.width - w - SIDE_MARGIN,
                                    vp.bottom + SIDE_MARGIN, w, h)

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify()
        self._overlays.join(timeout=1.0)  # it may wait on a frame of a window closing
        if self.side is not None:
            self.side.close()
            self.side = None
        self.handle.close()

    def __enter__(self) -> TeleopViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
