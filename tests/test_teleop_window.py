"""``sherlearn teleop`` opens a real window on a real X server (Xvfb) on the microscope view,
with a side view and the keys on screen; the test screenshots the window (Pillow's X grab).

What the screenshot must show, each a measurement of pixels:

* the eye fills the view: the fraction of the window's pixels of the fundus's colour. The
  microscope camera (fovy 14 deg) sits 91.2 mm above the 6.5 mm-radius fundus disk, so the view's
  half-height there is 91.2 tan 7 deg = 11.2 mm and the disk covers pi (6.5/11.2)^2 / (4 a) =
  0.26 / a of a window of aspect a: 0.20 of the 4:3 window; the overlays, tools and vessels take
  some. Half of it, 0.10, is the bound; the viewer's default far view has the eye a few pixels.
* the keys: white glyphs in the top-left text box, where the microscope shows grey backdrop;
* the side view: the window's bottom-right inset is the side camera's picture (compared with
  the same camera rendered offscreen here).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

EYE_FRACTION_MIN = 0.10  # measured 0.165-0.179; the viewer's default view: 0.0026
HELP_WHITE_PX_MIN = 1200  # top-left sixth of the window: measured 2,452 with the keys, 0 without
SIDE_DIFF_MAX = 12.0  # mean |difference| [0-255] to the offscreen side view: measured 0.00
# (the arms hold, so the scene is the reset's); without the inset 38
SHOTS = 10  # screenshots, one a second once the window is up, until one shows all three


def eye_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the fundus's orange (rgba 0.85 0.42 0.25, brightened by the headlight up to
    255 228 176): red above green above blue, green and blue not far below red. The vessels
    (red, green, blue, yellow), the grey backdrop, tools and text are all outside it."""
    r, g, b = (rgb[..., i].astype(np.int32) for i in range(3))
    return (r >= 150) & (r > g) & (g > b) & (g * 10 >= 4 * r) & (b * 10 >= 2 * r) & (r - b >= 40)


def white_mask(rgb: np.ndarray) -> np.ndarray:
    """Near-white, neutral pixels: the overlay's glyphs."""
    lo, hi = rgb.min(axis=-1).astype(np.int32), rgb.max(axis=-1).astype(np.int32)
    return (lo >= 200) & (hi - lo <= 30)


def _start_xvfb() -> tuple[subprocess.Popen[bytes], str]:
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (scripts/xvfb_setup.sh installs it from Debian)")
    if shutil.which("xwininfo") is None:
        pytest.skip("xwininfo is not installed (scripts/xvfb_setup.sh installs x11-utils)")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x960x24",
                             "-nolisten", "tcp"], pass_fds=(write,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number.isdigit():
        proc.kill()
        err = proc.communicate()[1].decode(errors="replace")[-500:]
        pytest.skip(f"Xvfb could not start here: {err or 'no display number'}")
    return proc, f":{number}"


def _window_geometry(display: str) -> tuple[int, int, int, int] | None:
    """(x, y, width, height) of the MuJoCo window, None while there is none."""
    tree = subprocess.run(["xwininfo", "-root", "-tree"], env={**os.environ, "DISPLAY": display},
                          capture_output=True, text=True, timeout=10).stdout
    m = re.search(r'"MuJoCo[^"]*":.*?(\d+)x(\d+)\+-?\d+\+-?\d+\s+\+(-?\d+)\+(-?\d+)', tree)
    if m is None:
        return None
    w, h, x, y = (int(v) for v in m.groups())
    return x, y, w, h


def _offscreen_side_view() -> np.ndarray:
    import gymnasium as gym

    import sherlearn.env  # noqa: F401 - registers the environment
    from sherlearn.teleop.viewer import SideView

    env = gym.make("sherlearn/VesselFollowing-v0").unwrapped
    try:
        env.reset(seed=0)
        side = SideView(env.sim.model, env.sim.data)
        img = side.render().copy()
        side.close()
        return np.asarray(img)
    finally:
        env.close()


def _measure(shot: np.ndarray, side_ref: np.ndarray) -> dict[str, float]:
    from sherlearn.teleop.viewer import SIDE_MARGIN, SIDE_SIZE

    h, w = shot.shape[:2]
    sh, sw = SIDE_SIZE
    inset = shot[h - SIDE_MARGIN - sh:h - SIDE_MARGIN, w - SIDE_MARGIN - sw:w - SIDE_MARGIN]
    return {"eye_fraction": float(eye_mask(shot).mean()),
            "help_white_px": float(white_mask(shot[:h // 3, :w // 2]).sum()),
            "side_diff": float(np.abs(inset.astype(np.int32) - side_ref).mean())}


def _good(m: dict[str, float]) -> bool:
    return (m["eye_fraction"] > EYE_FRACTION_MIN and m["help_white_px"] > HELP_WHITE_PX_MIN
            and m["side_diff"] < SIDE_DIFF_MAX)


def test_teleop_opens_on_the_microscope_with_a_side_view_and_its_keys(tmp_path: Path) -> None:
    from PIL import ImageGrab

    side_ref = _offscreen_side_view().astype(np.int32)
    xvfb, display = _start_xvfb()
    env = {**os.environ, "DISPLAY": display, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    out = tmp_path / "teleop.out"
    with open(out, "w") as f:
        teleop = subprocess.Popen([sys.executable, "-m", "sherlearn", "teleop", "--duration",
                                   "120", "--seed", "0"], env=env, stdout=f,
                                  stderr=subprocess.STDOUT)
    measured: list[dict[str, Any]] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and teleop.poll() is None and len(measured) < SHOTS:
            time.sleep(1.0)
            geom = _window_geometry(display) if "time:" in out.read_text() else None
            if geom is None:
                continue
            x, y, w, h = geom
            shot = np.asarray(ImageGrab.grab(bbox=(x, y, x + w, y + h), xdisplay=display)
                              .convert("RGB"))
            measured.append(_measure(shot, side_ref))
            if _good(measured[-1]):
                break
        else:
            pytest.fail(f"teleop exited ({teleop.returncode}) or no good screenshot; "
                        f"measured {measured[-3:]}; output:\n{out.read_text()[-2000:]}")
    finally:
        teleop.terminate()
        try:
            teleop.wait(timeout=20)
        except subprocess.TimeoutExpired:
            teleop.kill()
        xvfb.terminate()
        xvfb.wait(timeout=20)
    m = measured[-1]
    print(f"window {w}x{h}: {m} after {len(measured)} screenshot(s)")
    assert m["eye_fraction"] > EYE_FRACTION_MIN
    assert m["help_white_px"] > HELP_WHITE_PX_MIN
    assert m["side_diff"] < SIDE_DIFF_MAX


def test_the_keys_on_screen_are_those_of_the_devices_in_use() -> None:
    from sherlearn.teleop.devices import keyboard
    from sherlearn.teleop.viewer import key_help

    both = "\n".join(key_help(["right", "left"]))
    assert "Enter engages" in both and "arrows" in both and "keypad" in both
    right_only = "\n".join(key_help(["right"], {"left": "none"}))
    assert "keypad" not in right_only and "left arm" in right_only and "holds" in right_only
    surgeon = "\n".join(key_help((), operator="bmac:standing"))
    assert "bmac:standing" in surgeon and "Enter" not in surgeon
    # the keys named are the keyboard device's: arrows and Page Up/Down drive the right arm
    assert keyboard.AXIS_KEYS[keyboard.PAGE_UP][:2] == ("right", 2)
    assert keyboard.AXIS_KEYS[keyboard.KP_ADD][:2] == ("left", 2)


class SlowHandle:
    """A stand-in for the viewer's handle whose overlays wait 0.1 s for a frame, as the real
    one waits for the window's next frame (~90 ms with software GL under Xvfb here)."""

    viewport = None

    def __init__(self) -> None:
        import mujoco

        self.cam = mujoco.MjvCamera()
        self.texts: list[Any] = []
        self.syncs = 0
        self.closed = False

    def lock(self) -> Any:
        import contextlib

        return contextlib.nullcontext()

    def set_texts(self, texts: Any) -> None:
        time.sleep(0.1)
        self.texts.append(texts)

    def sync(self) -> None:
        self.syncs += 1

    def close(self) -> None:
        self.closed = True


def test_the_loop_never_waits_for_the_windows_frame() -> None:
    """Overlays set on every tick held teleop to 0.1x real time (3 s of sim: 28-40 s of wall
    time under Xvfb); ``show`` hands them to a thread and only syncs."""
    import mujoco

    from sherlearn.teleop.viewer import TeleopViewer

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><camera name="overview"/><camera name="microscope"/>'
        '<geom type="sphere" size="0.01"/></worldbody></mujoco>')
    handle = SlowHandle()
    viewer = TeleopViewer(handle, model, mujoco.MjData(model), ("keys", "Enter"), side=False)
    assert (handle.cam.type, handle.cam.fixedcamid) == (mujoco.mjtCamera.mjCAMERA_FIXED, 1)
    t0 = time.monotonic()
    for tick in range(50):
        viewer.show("time", f"tick {tick}")
    assert time.monotonic() - t0 < 1.0  # 5 s if each show waited for a frame
    assert handle.syncs == 50
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not (handle.texts and
                                               handle.texts[-1][1][3] == "tick 49"):
        time.sleep(0.05)
    assert handle.texts[-1][1][2:] == ("time", "tick 49")  # the latest reached the window
    assert handle.texts[-1][0][2:] == ("keys", "Enter")
    assert len(handle.texts) < 50  # stale ones were dropped, not queued
    viewer.close()
    assert handle.closed
