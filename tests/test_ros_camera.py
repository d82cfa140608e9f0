"""The microscope camera on the ROS path: sensor_msgs/Image decoding, RosPair.render's frame
choice (newest, post-reset, stale, missing), and, against a real roscore, a frame through the
topic equal to the stand-in's own render.

The parts that need no roscore use messages built by hand and a fake rospy; the live ones run
the stand-in and the client in a subprocess (one rospy node per process) and skip where ROS 1
is not installed (``bash scripts/ros_setup.sh``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from sherlearn.errors import ConfigError, RobotConnectionError
from sherlearn.robot.ros import msgs
from sherlearn.robot.ros.camera import CameraFeed, frame_of
from sherlearn.robot.ros.config import RosPairConfig

ROOT = Path(__file__).resolve().parents[1]
HAS_ROS = (shutil.which("roscore") is not None and not subprocess.run(
    [sys.executable, "-c", "import rospy, sensor_msgs.msg"], capture_output=True).returncode)
needs_ros = pytest.mark.skipif(not HAS_ROS, reason="ROS 1 not installed (bash scripts/ros_setup.sh)")


def _image(rng: np.random.Generator, h: int = 5, w: int = 7) -> np.ndarray:
    return rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def _msg(pixels: np.ndarray, encoding: str, pad: int = 0, stamp: float = 0.0) -> Any:
    """A sensor_msgs/Image built by hand: ``pixels`` (H, W, C) in the encoding's channel order,
    each row padded with ``pad`` bytes (as some drivers do)."""
    h, w = pixels.shape[:2]
    rows = pixels.reshape(h, -1)
    data = np.concatenate([rows, np.full((h, pad), 77, np.uint8)], axis=1)
    header = SimpleNamespace(stamp=SimpleNamespace(to_sec=lambda: stamp), frame_id="cam")
    return SimpleNamespace(header=header, height=h, width=w, encoding=encoding, is_bigendian=0,
                           step=data.shape[1], data=data.tobytes())


# ------------------------------------------------------------------ decoding, resizing
def test_read_image_decodes_each_encoding_and_drops_row_padding() -> None:
    rgb = _image(np.random.default_rng(0))
    alpha = np.full(rgb.shape[:2] + (1,), 9, np.uint8)
    cases = {"rgb8": rgb, "bgr8": rgb[:, :, ::-1], "rgba8": np.concatenate([rgb, alpha], 2),
             "bgra8": np.concatenate([rgb[:, :, ::-1], alpha], 2)}
    for enc, pixels in cases.items():
        for pad in (0, 3):
            out = msgs.read_image(_msg(np.ascontiguousarray(pixels), enc, pad))
            assert out.dtype == np.uint8 and out.shape == rgb.shape
            np.testing.assert_array_equal(out, rgb, err_msg=f"{enc}, pad {pad}")
    gray = rgb[:, :, :1]
    np.testing.assert_array_equal(msgs.read_image(_msg(np.ascontiguousarray(gray), "mono8", 1)),
                                  np.repeat(gray, 3, axis=2))


def test_read_image_refuses_unknown_encodings_and_short_data() -> None:
    rgb = _image(np.random.default_rng(1))
    with pytest.raises(ValueError, match="encoding 'yuv422'.*rgb8, bgr8"):
        msgs.read_image(_msg(rgb, "yuv422"))
    short = _msg(rgb, "rgb8")
    short.data = short.data[:-1]
    with pytest.raises(ValueError, match="needs 5 rows of at least 21 bytes"):
        msgs.read_image(short)


def test_resize_nearest_picks_the_source_pixel_under_each_output_centre() -> None:
    frame = _image(np.random.default_rng(2), 48, 64)
    for h, w in ((48, 64), (96, 128), (24, 32), (37, 53), (128, 96)):
        ours = msgs.resize_nearest(frame, h, w)
        # brute force: each output pixel centre mapped into the source, the pixel covering it
        rc, cc = (np.arange(h) + 0.5) * 48 / h, (np.arange(w) + 0.5) * 64 / w
        src_r, src_c = np.arange(48)[None], np.arange(64)[None]
        rows = ((src_r <= rc[:, None]) & (rc[:, None] < src_r + 1)).argmax(1)
        cols = ((src_c <= cc[:, None]) & (cc[:, None] < src_c + 1)).argmax(1)
        np.testing.assert_array_equal(ours, frame[np.ix_(rows, cols)], err_msg=f"{h}x{w}")
    image_mod = pytest.importorskip("PIL.Image")
    for h, w in ((96, 128), (24, 32)):  # whole ratios: Pillow's NEAREST agrees exactly
        theirs = np.asarray(image_mod.fromarray(frame).resize((w, h), image_mod.NEAREST))
        np.testing.assert_array_equal(msgs.resize_nearest(frame, h, w), theirs)


@pytest.mark.skipif(not HAS_ROS, reason="sensor_msgs not installed")
def test_make_image_round_trips_through_rospy_serialization() -> None:
    import io

    from sensor_msgs.msg import Image

    rgb = _image(np.random.default_rng(3), 6, 4)
    msg = msgs.make_image(rgb)
    assert (msg.encoding, msg.step, msg.height, msg.width) == ("rgb8", 12, 6, 4)
    buf = io.BytesIO()
    msg.serialize(buf)
    back = Image()
    back.deserialize(buf.getvalue())
    np.testing.assert_array_equal(msgs.read_image(back), rgb)


# ------------------------------------------------------------------ which frame render() returns
class FakeRospy:
    """rospy's Subscriber, capturing the callback."""

    def __init__(self) -> None:
        self.callbacks: list[Any] = []

    def Subscriber(self, topic: str, cls: Any, cb: Any, **kw: Any) -> Any:  # noqa: N802
        self.callbacks.append(cb)
        return SimpleNamespace(unregister=lambda: None)


@pytest.fixture
def fake_msgs(monkeypatch: pytest.MonkeyPatch) -> None:
    """msg_class without rospy's generated packages (the feed only names the type)."""
    monkeypatch.setattr(msgs, "msg_class", lambda name: name)


def _feed(stale_s: float = 5.0, wait_s: float = 0.05) -> tuple[CameraFeed, Any, list[int]]:
    rospy, lost = FakeRospy(), []
    feed = CameraFeed(rospy, "/microscope/image_raw", stale_s, wait_s,
                      on_lost=lambda: lost.append(1))
    assert not rospy.callbacks  # subscribed on the first frame() only
    feed.subscribe()
    return feed, rospy.callbacks[0], lost


def test_render_waits_for_a_frame_then_names_the_topic(fake_msgs: None) -> None:
    feed, _, lost = _feed()
    with pytest.raises(RobotConnectionError, match=r"no microscope image on "
                       r"/microscope/image_raw within 0\.1 s.*sherlearn standin.*driver"):
        feed.frame(8, 8)
    assert lost == [1]  # zero velocity first


def test_render_returns_the_newest_frame_resized(fake_msgs: None) -> None:
    feed, cb, lost = _feed()
    rng = np.random.default_rng(4)
    old, new = _image(rng, 20, 30), _image(rng, 20, 30)
    cb(_msg(old, "rgb8", stamp=time.time()))
    cb(_msg(new[:, :, ::-1].copy(), "bgr8", stamp=time.time()))
    np.testing.assert_array_equal(feed.frame(20, 30), new)
    np.testing.assert_array_equal(feed.frame(10, 60), msgs.resize_nearest(new, 10, 60))
    assert not lost
    s = feed.stats()
    assert s["frames"] == 2 and s["latency_p50_ms"] >= 0.0


def test_after_a_reset_only_frames_stamped_since_count(fake_msgs: None) -> None:
    feed, cb, _ = _feed()
    rng = np.random.default_rng(5)
    before, after = _image(rng), _image(rng)
    cb(_msg(before, "rgb8", stamp=100.0))
    feed.since(100.5)  # the robot side applied the reset at 100.5 (its clock)
    with pytest.raises(RobotConnectionError, match="no microscope image"):
        feed.frame(5, 7)  # the pre-reset frame is not the new trial's view
    cb(_msg(after, "rgb8", stamp=100.6))
    np.testing.assert_array_equal(feed.frame(5, 7), after)


def test_a_stale_frame_raises_and_stops(fake_msgs: None) -> None:
    feed, cb, lost = _feed(stale_s=0.05)
    cb(_msg(_image(np.random.default_rng(6)), "rgb8", stamp=time.time()))
    feed.frame(5, 7)
    time.sleep(0.1)  # ages the frame past its bound (no timing is asserted)
    with pytest.raises(RobotConnectionError, match=r"/microscope/image_raw is 0\.\d\d s old "
                       r"\(bound 0\.05 s\): the camera stopped; zero velocity published"):
        feed.frame(5, 7)
    assert lost == [1]


def test_unreadable_frames_and_missing_cameras_are_config_errors(fake_msgs: None) -> None:
    feed, cb, _ = _feed()
    cb(_msg(_image(np.random.default_rng(7)), "bayer_rggb8"))
    with pytest.raises(ConfigError, match="camera topic /microscope/image_raw: image encoding"):
        feed.frame(5, 7)
    with pytest.raises(ConfigError, match="no camera 'microscope'.*camera_topic"):
        frame_of(None, "microscope", 5, 7)
    with pytest.raises(ConfigError, match="no camera 'side'"):
        frame_of(feed, "side", 5, 7)
    with pytest.raises(ConfigError, match="0x7"):
        feed.frame(0, 7)


def test_camera_config_is_validated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match="camera_stale_after_s"):
        RosPairConfig(camera_stale_after_s=0.0)
    with pytest.raises(ConfigError, match="camera calibration .*nope.json.* is not a file"):
        RosPairConfig(camera_calibration=str(tmp_path / "nope.json"))
    calib = tmp_path / "cam.json"
    calib.write_text("{}")
    monkeypatch.setenv("SHERLEARN_ROS_CAMERA_CALIBRATION", str(calib))
    assert RosPairConfig().camera_calibration == str(calib)
    assert RosPairConfig().camera_topic == "/microscope/image_raw"


def test_standin_camera_flags() -> None:
    from sherlearn.commands.standin import image_size

    assert image_size("96x128") == (96, 128)
    for bad in ("96", "0x10", "axb", "10x10x3"):
        with pytest.raises(argparse.ArgumentTypeError):
            image_size(bad)


# ------------------------------------------------------------------ live: roscore + stand-in
LIVE = textwrap.dedent("""
    # the stand-in on a thread of this process, the client (RosPair) on the main thread: one
    # rospy node serves both (one node per process)
    import json, os, sys, threading, time
    import numpy as np
    from sherlearn.env.standin import StandIn
    from sherlearn.errors import RobotConnectionError
    from sherlearn.robot.ros.backend import RosPair
    from sherlearn.robot.ros.config import RosPairConfig
    out, uri, key = sys.argv[1], sys.argv[2], sys.argv[3]
    cfg = RosPairConfig(master_uri=uri, key_file=key, connect_timeout_s=20.0,
                        stale_after_s=1.0, master_timeout_s=5.0)
    box, paused, resume, done = {}, threading.Event(), threading.Event(), threading.Event()
    def robot_side():
        s = box["standin"] = StandIn(cfg, seed=3, version="v1", camera_size=(96, 128))
        while not done.is_set():
            s.spin(0.2)
            if box.get("pause"):  # still: the reference render and a frame of the same state
                box["pause"] = False
                box["ref"] = s.sim.render("microscope", 96, 128)
                box["stamp"] = time.time()
                while not s.publish_frame():
                    time.sleep(0.005)
                paused.set()
                resume.wait()
                resume.clear()
        s.close()
    t = threading.Thread(target=robot_side, daemon=True)
    t.start()
    while "standin" not in box:
        time.sleep(0.05)
    pair = RosPair(cfg)
    time.sleep(0.3)
    res = {"rendered_unasked": box["standin"].camera.frames}  # nobody subscribed yet
    try:
        first = pair.render("microscope", 96, 128)
        time.sleep(1.5)  # frames flow
        res["stats"] = pair.camera.stats()
        box["pause"] = True
        paused.wait(30)
        pair.camera.since(box["stamp"])
        got = pair.render("microscope", 96, 128)
        small = pair.render("microscope", 48, 64)
        res["equal"] = bool(np.array_equal(got, box["ref"]))
        res["max_diff"] = int(np.abs(got.astype(int) - box["ref"]).max())
        res["resized_equal"] = bool(np.array_equal(small, box["ref"][1::2, 1::2]))
        time.sleep(0.8)  # no frames while paused: past the 0.5 s bound
        try:
            pair.render("microscope", 96, 128)
            res["stale"] = ""
        except RobotConnectionError as err:
            res["stale"] = str(err)
        resume.set()
        pair.reset_episode(seed=11)  # v1: another layout; frames of the new trial only
        new = pair.render("microscope", 96, 128)
        from sherlearn.env.factory import EnvConfig, make_backend
        from sherlearn.env.task_v1 import SimTaskV1
        sim = make_backend(EnvConfig(robot="sim", version="v1"))  # the same trials, here
        task = SimTaskV1(sim)
        for seed in (3, 11):  # as the stand-in ran them (layout.py grows the fundus disc to
            sim.reset(seed=seed)  # the largest layout so far: the view depends on the past)
            task.reset(np.random.default_rng(seed))
        ref11 = sim.render("microscope", 96, 128).astype(int)
        res["to_new_layout"] = float(np.abs(new.astype(int) - ref11).mean())
        res["to_old_view"] = float(np.abs(new.astype(int) - got).mean())
        nocam = RosPair(cfg, camera_topic="/no/camera", connect_timeout_s=1.0)
        try:
            nocam.render("microscope", 8, 8)
            res["missing"] = ""
        except RobotConnectionError as err:
            res["missing"] = str(err)
        nocam.close()
    finally:
        done.set()
        resume.set()
        pair.close()
        t.join(10)
    json.dump(res, open(out, "w"))
""")


@needs_ros
def test_a_frame_through_the_topic_equals_the_standins_render(tmp_path: Path) -> None:
    from sherlearn.robot.ros.auth import new_key_file
    from sherlearn.robot.ros.node import RosCore

    key = new_key_file(tmp_path / "command.key")
    out = tmp_path / "res.json"
    with RosCore() as core:
        env = {**core.env, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
        p = subprocess.run([sys.executable, "-c", LIVE, str(out), core.uri, str(key)], env=env,
                           capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(out.read_text())
    s = res["stats"]
    print(f"\ncamera through ROS (stand-in in the same process): {s}")
    assert res["rendered_unasked"] == 0  # the stand-in renders for subscribers only
    assert res["equal"], f"the frame differs from the stand-in's render by {res['max_diff']}"
    assert res["resized_equal"]  # 96x128 -> 48x64 nearest: the odd rows and columns
    assert s["frames"] >= 5 and 5.0 < s["rate_hz"] < 30.0  # 25 Hz asked; a loaded machine drops
    assert "is 0." in res["stale"] and "the camera stopped" in res["stale"]
    # after the reset: the new trial's view (seed 11 rendered here), not the last trial's
    assert res["to_new_layout"] < 0.25 * res["to_old_view"], res
    assert "no microscope image on /no/camera within 1.0 s" in res["missing"]


ENV_ON_ROS = textwrap.dedent("""
    # the environment on robot="ros" (v1: vision on) against `sherlearn standin --version v1`
    import json, sys
    import numpy as np
    from sherlearn.env.factory import make_env
    from sherlearn.features import VISION_FEATURE
    out, uri, calib = sys.argv[1], sys.argv[2], sys.argv[3]
    env = make_env(robot="ros", version="v1", time_limit_s=2.0, master_uri=uri,
                   ros={"connect_timeout_s": 20.0, "stale_after_s": 1.0,
                        "camera_calibration": calib})
    try:
        obs, _ = env.reset(seed=4)
        rows = [obs[VISION_FEATURE.key]]
        for _ in range(60):  # still: zero velocity on both arms
            obs, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            rows.append(obs[VISION_FEATURE.key])
        frame = env.microscope_frame
        res = {"space": list(env.observation_space[VISION_FEATURE.key].shape),
               "dtype": str(rows[-1].dtype), "rows": np.asarray(rows, float).tolist(),
               "frame": list(frame.shape) if frame is not None else None,
               "rate_hz": env.vision.rate_hz, "order": list(env.task.report()["order"]),
               "camera": env.vision.camera.to_dict()}
    finally:
        env.close()
    json.dump(res, open(out, "w"))
""")


@needs_ros
def test_the_environment_on_ros_produces_observation_vision(tmp_path: Path) -> None:
    pytest.importorskip("sherlearn.env.vision")
    from sherlearn.env.layout import LayoutConfig
    from sherlearn.env.vision import scene_camera
    from sherlearn.features import VISION_NAMES
    from sherlearn.params import EyeParams
    from sherlearn.perception.camera import PinholeCamera
    from sherlearn.robot.ros.auth import new_key_file
    from sherlearn.robot.ros.node import RosCore

    key = new_key_file(tmp_path / "command.key")
    out = tmp_path / "res.json"
    # the real pair's registration file: the scene's microscope at 256 px, 0.1 mm off in x
    cam, _ = scene_camera(256, 256, EyeParams(), LayoutConfig().view_half_angle_rad)
    d = cam.to_dict()
    d["pos_s_cam"] = [d["pos_s_cam"][0] + 1e-4, *d["pos_s_cam"][1:]]
    calib = tmp_path / "microscope.json"
    PinholeCamera.from_dict(d).to_json(calib)
    with RosCore() as core:
        env = {**core.env, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1",
               "SHERLEARN_ROS_KEY_FILE": str(key), "SHERLEARN_ROS_MASTER_TIMEOUT_S": "5"}
        standin = subprocess.Popen([sys.executable, "-m", "sherlearn", "standin", "--master-uri",
                                    core.uri, "--version", "v1"], env=env, cwd=ROOT,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            p = subprocess.run([sys.executable, "-c", ENV_ON_ROS, str(out), core.uri, str(calib)],
                               env=env,
                               capture_output=True, text=True, timeout=240, cwd=ROOT)
        finally:
            standin.terminate()
            log, _ = standin.communicate(timeout=30)
    assert p.returncode == 0, p.stderr[-3000:] + log[-2000:]
    res = json.loads(out.read_text())
    rows = np.asarray(res["rows"])
    v = {n: rows[:, i] for i, n in enumerate(VISION_NAMES)}
    assert res["space"] == [10] and res["dtype"] == "float32" and rows.shape == (61, 10)
    assert res["frame"] == [128, 128, 3] and res["rate_hz"] == 25.0
    assert sorted(res["order"]) == ["blue", "green", "red", "yellow"]
    assert np.all(np.isfinite(rows))
    # the still tool: its tip inside the image, the first vessel's next point seen, heading out
    assert np.all((0 < v["tip_u"]) & (v["tip_u"] < 1) & (0 < v["tip_v"]) & (v["tip_v"] < 1))
    assert v["target_seen"].mean() > 0.9 and np.all(v["to_pin"] == 1)
    assert np.all(v["vessels_done"] == 0)
    assert "camera /microscope/image_raw 128x128 at 25 Hz" in log
    # the vision step took the calibration file's camera (resized to its 128 px)
    used = PinholeCamera.from_dict(res["camera"])
    assert used == PinholeCamera.from_json(calib).resized(128, 128)
    assert used.pos_s_cam[0] == pytest.approx(cam.pos_s_cam[0] + 1e-4, abs=1e-12)
