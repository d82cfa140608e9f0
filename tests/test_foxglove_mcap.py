"""The session log as Foxglove reads it: well-known schemas (foxglove.FrameTransforms,
CompressedImage, Log) whose messages validate against their JSON schemas and build as the
Foxglove SDK's own typed messages; frames that compose to the simulator's world; log time on the
robot's clock; the layout in foxglove/ against a real log."""

from __future__ import annotations

import base64
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

from sherlearn.features import FEATURES  # noqa: E402
from sherlearn.record import foxglove_msgs as fox  # noqa: E402
from sherlearn.record.mcap_log import SessionLog  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FOX_TOPICS = (fox.TF_TOPIC, fox.IMAGE_TOPIC, fox.LOG_TOPIC)
STRIDE = 5  # an image every 5 ticks, as a 20 fps --video recording at 100 Hz


def _quat_xyzw_to_mat(q: dict[str, float]) -> np.ndarray:
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _messages(path: Path, topics: tuple[str, ...] | None = None) -> list[tuple[Any, Any, Any]]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return list(make_reader(fh).iter_messages(topics=list(topics) if topics else None))


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Two attempts of the scripted surgeon on the simulated pair (the first cut short and
    discarded), logged with the scene and a microscope image every STRIDE ticks; the
    simulator's truth at each logged observation kept beside."""
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.env.factory import EnvConfig, make_env
    from sherlearn.robot.runner import iterate, make_frame

    os.environ.setdefault("MUJOCO_GL", "egl")
    root = tmp_path_factory.mktemp("fx") / "d"
    env = make_env(EnvConfig(time_limit_s=0.25, render_mode="rgb_array", height=48, width=48))
    try:
        env.render()
    except Exception as err:  # noqa: BLE001 - no EGL here
        pytest.skip(f"no offscreen rendering ({err})")
    dt = float(env.control_dt_s)
    op = make_agent(parse_agent("scripted"), seed=0, control_dt_s=dt)
    path = root.parent / "s.mcap"
    truth: list[dict[str, Any]] = []
    images: dict[tuple[int, int], np.ndarray] = {}
    sim = env.sim
    with SessionLog(path, dt, {"dataset_fps": 20}, scene=fox.scene_of(env)) as log:
        for attempt, (seed, stop) in enumerate(((3, 12), (4, None))):
            obs, info = env.reset(seed=seed)
            op.reset()
            log.start_attempt(info["task"], {"seed": seed, "mode": "bmat"})
            clock = float(info["time_s"])
            image = env.render()

            def snap() -> dict[str, Any]:
                return {"tip": {a: sim.data.site_xpos[sim.arms[a].tip_site].copy()
                                for a in fox.ARMS},
                        "tip_rot": {a: sim.data.site_xmat[sim.arms[a].tip_site].reshape(3, 3)
                                    .copy() for a in fox.ARMS},
                        "eye": sim.data.xquat[sim.eye_body].copy()}

            state = snap()
            for tick, (o, action, step_info) in enumerate(iterate(env, op, obs)):
                frame = make_frame(o, action, step_info["safety"])
                shown = image if tick % STRIDE == 0 else None
                if shown is not None:
                    images[(attempt, tick)] = shown
                log.log_tick(frame, tick, clock, image=shown)
                truth.append({"attempt": attempt, "tick": tick, "clock": clock, **state})
                state = snap()
                clock = float(step_info["time_s"])
                if (tick + 1) % STRIDE == 0:
                    image = env.render()
                if stop is not None and tick + 1 == stop:
                    break
            log.end_attempt(None if stop else 0, "re-record" if stop else "")
    env.close()
    return {"path": path, "truth": truth, "images": images, "dt": dt}


def test_well_known_schemas_and_their_messages(logged: dict[str, Any]) -> None:
    """Each Foxglove topic carries its well-known schema name with a JSON schema; every
    message validates against the schema in the file and builds as the SDK's typed message."""
    jsonschema = pytest.importorskip("jsonschema", reason="pip install jsonschema")
    from mcap.reader import make_reader

    with open(logged["path"], "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    found = {}
    for cid, ch in summary.channels.items():
        if ch.topic in FOX_TOPICS:
            sch = summary.schemas[ch.schema_id]
            assert (sch.encoding, ch.message_encoding) == ("jsonschema", "json")
            found[ch.topic] = (sch.name, summary.statistics.channel_message_counts[cid])
            jsonschema.Draft202012Validator.check_schema(json.loads(sch.data))
    n_ticks = len(logged["truth"])
    assert found == {fox.TF_TOPIC: ("foxglove.FrameTransforms", n_ticks),
                     fox.IMAGE_TOPIC: ("foxglove.CompressedImage", len(logged["images"])),
                     fox.LOG_TOPIC: ("foxglove.Log", 4)}
    counts: dict[str, int] = {}
    for schema, ch, msg in _messages(logged["path"], FOX_TOPICS):
        data = json.loads(msg.data)
        jsonschema.validate(data, json.loads(schema.data),
                            cls=jsonschema.Draft202012Validator)
        assert data.get("timestamp", data.get("transforms", [{}])[0].get("timestamp")) == \
            fox.stamp(msg.log_time)
        _sdk_message(schema.name, data)
        counts[ch.topic] = counts.get(ch.topic, 0) + 1
    assert counts[fox.TF_TOPIC] == n_ticks


def _sdk_message(name: str, data: dict[str, Any]) -> Any:
    """``data`` as the Foxglove SDK's typed message (its constructors reject unknown fields and
    wrong types), encoded to protobuf: the official definition of the schema ``name``."""
    fm = pytest.importorskip("foxglove.messages", reason="pip install 'lerobot[viz]'")

    def ts(t: dict[str, int]) -> Any:
        return fm.Timestamp(sec=t["sec"], nsec=t["nsec"])

    if name == "foxglove.FrameTransforms":
        msg = fm.FrameTransforms(transforms=[fm.FrameTransform(
            timestamp=ts(t["timestamp"]), parent_frame_id=t["parent_frame_id"],
            child_frame_id=t["child_frame_id"], translation=fm.Vector3(**t["translation"]),
            rotation=fm.Quaternion(**t["rotation"])) for t in data["transforms"]])
    elif name == "foxglove.CompressedImage":
        msg = fm.CompressedImage(**{**data, "timestamp": ts(data["timestamp"]),
                                    "data": base64.b64decode(data["data"], validate=True)})
    elif name == "foxglove.Log":
        level = {v: getattr(fm.LogLevel, k.capitalize()) for k, v in fox.LOG_LEVELS.items()}
        msg = fm.Log(**{**data, "timestamp": ts(data["timestamp"]),
                        "level": level[data["level"]]})
    else:
        raise AssertionError(name)
    assert len(msg.encode()) > 0
    return msg


def test_frames_compose_to_the_simulators_world(logged: dict[str, Any]) -> None:
    """world -> base -> tool on /tf lands on the simulator's tool tip (position and axes) at
    the tick's observation; world -> eye is the eye's orientation then."""
    msgs = [json.loads(m.data) for _, _, m in _messages(logged["path"], (fox.TF_TOPIC,))]
    assert len(msgs) == len(logged["truth"])
    static: dict[str, dict[str, Any]] = {}
    for data, truth in zip(msgs, logged["truth"], strict=True):
        tfs = {t["child_frame_id"]: t for t in data["transforms"]}
        static.update({k: v for k, v in tfs.items() if v["parent_frame_id"] == fox.WORLD
                       and k != "eye"})
        for arm in fox.ARMS:
            base, tool = static[f"{arm}/base"], tfs[f"{arm}/tool"]
            assert tool["parent_frame_id"] == f"{arm}/base"
            r_b = _quat_xyzw_to_mat(base["rotation"])
            p = np.array(list(base["translation"].values())) + r_b @ np.array(
                list(tool["translation"].values()))
            np.testing.assert_allclose(p, truth["tip"][arm], atol=2e-7)  # float32 poses
            np.testing.assert_allclose(r_b @ _quat_xyzw_to_mat(tool["rotation"]),
                                       truth["tip_rot"][arm], atol=2e-6)
        w, x, y, z = truth["eye"]
        got = tfs["eye"]["rotation"]
        assert tfs["eye"]["parent_frame_id"] == fox.WORLD
        np.testing.assert_allclose([got["x"], got["y"], got["z"], got["w"]], [x, y, z, w],
                                   atol=1e-12)
    assert set(static) == {"right/base", "left/base", fox.IMAGE_FRAME}
    cam = _quat_xyzw_to_mat(static[fox.IMAGE_FRAME]["rotation"])
    np.testing.assert_allclose(cam[:, 2], [0, 0, -1], atol=1e-9)  # looking down at the eye


def test_log_time_is_the_robots_clock(logged: dict[str, Any]) -> None:
    """Each tick's log time is its attempt's start plus the robot's clock at the observation;
    attempts follow one another; the log lasts as long as the robot ran (plus one tick per
    attempt boundary), not longer."""
    per: dict[int, list[tuple[int, float]]] = {}
    for _, _, m in _messages(logged["path"], ("/right/sclera_force",)):
        d = json.loads(m.data)
        per.setdefault(d["attempt"], []).append((m.log_time, d["time_s"]))
    clocks = [t["clock"] for t in logged["truth"]]
    assert [s for a in sorted(per) for _, s in per[a]] == clocks
    ends = []
    for a in sorted(per):
        t0 = per[a][0][0] - round(per[a][0][1] * 1e9)
        for log_ns, clock in per[a]:
            assert log_ns - t0 == round(clock * 1e9)
        ends.append((per[a][0][0], per[a][-1][0]))
    assert ends[1][0] > ends[0][1]  # no overlap
    dt_ns = round(logged["dt"] * 1e9)
    span = ends[-1][1] - ends[0][0]
    robot = sum(e - s for s, e in ends)
    assert robot == (len(clocks) - len(ends)) * dt_ns
    assert span < robot + 10 * dt_ns + 5e9  # the wall clock between attempts is short here


def test_log_time_follows_the_robots_clock_not_the_tick_count(tmp_path: Path) -> None:
    """A robot whose ticks come late or early (a real pair over ROS): each tick is logged at
    the clock reading it came with, not at tick x period."""
    frame = {f.key: np.zeros(f.dim, np.float32) for f in FEATURES}
    clock = np.cumsum(np.r_[0.0, np.random.default_rng(1).uniform(0.006, 0.019, 29)])
    path = tmp_path / "jitter.mcap"
    with SessionLog(path, 0.01) as log:
        log.start_attempt("t", {})
        for tick, t in enumerate(clock):
            log.log_tick(frame, tick, float(t))
        log.end_attempt(0)
    got = [m.log_time for _, _, m in _messages(path, ("/observation",))]
    tf = [m.log_time for _, _, m in _messages(path, (fox.TF_TOPIC,))]
    assert got == tf
    np.testing.assert_array_equal(np.array(got) - got[0], np.round(clock * 1e9).astype(int))


def test_microscope_images_decode(logged: dict[str, Any]) -> None:
    from PIL import Image

    got = {}
    for _, _, m in _messages(logged["path"], (fox.IMAGE_TOPIC, "/episode")):
        d = json.loads(m.data)
        if "event" in d:
            attempt = d["attempt"]
            continue
        img = np.asarray(Image.open(io.BytesIO(base64.b64decode(d["data"]))).convert("RGB"))
        got[m.log_time] = (attempt, img)
    assert len(got) == len(logged["images"]) >= 4
    ticks = {(t["attempt"], t["tick"]) for t in logged["truth"]}
    for (attempt, img), key in zip(got.values(), sorted(logged["images"]), strict=True):
        assert key in ticks and key[0] == attempt
        want = logged["images"][key]
        assert img.shape == want.shape
        assert np.abs(img.astype(float) - want).mean() < 4.0  # JPEG quality 90
        assert want.std() > 5  # a picture, not a blank


def test_log_lines_for_events_faults_and_force_limit(tmp_path: Path) -> None:
    """/log says when attempts start and end, when an arm faults and recovers, and when a
    sclera force goes over the 120 mN limit and back (warnings for the bad news)."""
    rng = np.random.default_rng(0)
    frame = {f.key: np.zeros(f.dim, np.float32) for f in FEATURES}
    frame["observation.tip_pose"][[3, 10]] = 1.0
    path = tmp_path / "ev.mcap"
    with SessionLog(path, 0.01) as log:
        log.start_attempt("t", {"seed": 5, "mode": "bmac"})
        for tick in range(6):
            f = {k: v.copy() for k, v in frame.items()}
            if tick in (1, 2):
                f["safety.fault"][1] = 2.0
            if tick == 3:
                f["observation.sclera_force"][:2] = [0.1, 0.08]  # 128 mN
            f["observation.state"][:] = rng.standard_normal(len(f["observation.state"]))
            log.log_tick(f, tick, tick * 0.01)
        log.end_attempt(0)
        log.start_attempt("t", {"seed": 6})
        log.end_attempt(None, "interrupted")
    lines = [(json.loads(m.data)["level"], json.loads(m.data)["message"])
             for _, _, m in _messages(path, (fox.LOG_TOPIC,))]
    info, warn = fox.LOG_LEVELS["info"], fox.LOG_LEVELS["warning"]
    assert lines == [
        (info, "attempt 0 starts (seed 5, mode bmac): t"),
        (warn, "left arm: stale reading (safety fault 2)"),
        (warn, "right sclera force 128.1 mN: over the 120 mN limit"),  # tick 3: force first
        (info, "left arm: fault cleared"),
        (info, "right sclera force 0.0 mN: back under the 120 mN limit"),
        (info, "attempt 0 saved as episode 0 (6 ticks)"),
        (info, "attempt 1 starts (seed 6): t"),
        (warn, "attempt 1 discarded (interrupted; 0 ticks)"),
    ]


def test_record_logs_the_scene_and_images(tmp_path: Path) -> None:
    """`sherlearn record --video` itself logs the tool, base and eye frames and one image per
    dataset frame, at the robot's clock."""
    from sherlearn.record.session import Controls, RecordConfig, record_session
    from sherlearn.teleop.scripted import ScriptedSurgeon

    log = tmp_path / "s.mcap"
    try:
        res = record_session(RecordConfig(root=tmp_path / "d", episodes=1, episode_time_s=0.1,
                                          fps=50, video=True, video_size=(32, 32),
                                          progress=False, log_path=log),
                             ScriptedSurgeon(), controls=Controls(keyboard=False))
    except Exception as err:  # noqa: BLE001
        if "offscreen rendering failed" in str(err):
            pytest.skip("no EGL offscreen rendering on this machine")
        raise
    assert res.saved == [0]
    tf = [json.loads(m.data) for _, _, m in _messages(log, (fox.TF_TOPIC,))]
    frames = {t["child_frame_id"] for d in tf for t in d["transforms"]}
    assert len(tf) == 10 and frames == {"right/tool", "left/tool", "right/base", "left/base",
                                        "eye", fox.IMAGE_FRAME}
    imgs = _messages(log, (fox.IMAGE_TOPIC, "/right/sclera_force"))
    at = {m.log_time for _, ch, m in imgs if ch.topic == fox.IMAGE_TOPIC}
    ticks = [m.log_time for _, ch, m in imgs if ch.topic != fox.IMAGE_TOPIC]
    assert len(at) == 5 and at == set(ticks[::2])  # 50 fps of a 100 Hz loop
    times = [json.loads(m.data)["time_s"] for _, ch, m in imgs if ch.topic != fox.IMAGE_TOPIC]
    np.testing.assert_allclose(np.diff(ticks), np.diff(times) * 1e9, atol=1)


# ---------------------------------------------------------------------------- the layout
LAYOUT = REPO / "foxglove" / "sherlearn_layout.json"


def _value(msg: dict[str, Any], path: str) -> Any:
    for part in path.split("."):
        msg = msg[part]
    return msg


def test_layout_plots_forces_with_reference_lines_and_shows_3d_image_log(
        logged: dict[str, Any]) -> None:
    sys.path.insert(0, str(LAYOUT.parent))
    try:
        import make_layout
    finally:
        sys.path.remove(str(LAYOUT.parent))
    doc = json.loads(LAYOUT.read_text())
    assert doc == make_layout.layout(), "run python foxglove/make_layout.py"
    panels = doc["configById"]

    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(
            node["second"])

    assert sorted(leaves(doc["layout"])) == sorted(panels)
    kinds = {k.split("!")[0] for k in panels}
    assert kinds == {"Plot", "3D", "Image", "RosOut"}

    latest: dict[str, dict[str, Any]] = {}
    schema_of: dict[str, str] = {}
    for schema, ch, m in _messages(logged["path"]):
        latest[ch.topic] = json.loads(m.data)
        schema_of[ch.topic] = schema.name
    sclera = panels["Plot!sclera"]["paths"]
    refs = sorted(float(p["value"]) for p in sclera if not p["value"].startswith("/"))
    assert refs == [100.0, 120.0]
    plotted = [p["value"] for k, v in panels.items() if k.startswith("Plot")
               for p in v["paths"] if p["value"].startswith("/")]
    assert {"/right/sclera_force.norm_mN", "/left/sclera_force.norm_mN"} <= set(plotted)
    for path in plotted:
        topic = next(t for t in latest if path.startswith(t + "."))
        assert isinstance(_value(latest[topic], path[len(topic) + 1:]), (int, float)), path
    three_d = panels["3D!scene"]
    assert schema_of[next(iter(three_d["topics"]))] == "foxglove.FrameTransforms"
    tf_frames = {f for t in latest[fox.TF_TOPIC]["transforms"]
                 for f in (t["parent_frame_id"], t["child_frame_id"])}
    assert three_d["followTf"] in tf_frames and three_d["layers"]["grid"]["frameId"] == "world"
    assert schema_of[panels["Image!microscope"]["imageMode"]["imageTopic"]] == \
        "foxglove.CompressedImage"
    assert schema_of[panels["RosOut!log"]["topicToRender"]] == "foxglove.Log"


def test_layout_fields_are_the_foxglove_sdks() -> None:
    """Each panel config uses only field names of the Foxglove SDK's layout classes."""
    fl = pytest.importorskip("foxglove.layouts", reason="pip install 'lerobot[viz]'")
    panels = json.loads(LAYOUT.read_text())["configById"]

    def keys(cls: Any, **req: Any) -> set[str]:
        return set(cls(**req)._to_dict()) | {"foxglovePanelTitle"}

    def check(cfg: dict[str, Any], cls: Any, **req: Any) -> None:
        assert set(cfg) <= keys(cls, **req), (cls.__name__, set(cfg) - keys(cls, **req))

    for name, cfg in panels.items():
        if name.startswith("Plot"):
            check(cfg, fl.PlotConfig)
            for p in cfg["paths"]:
                check(p, fl.PlotSeries)
        elif name.startswith("3D"):
            check(cfg, fl.ThreeDeeConfig)
            check(cfg["scene"], fl.BaseRendererSceneSettings)
            check(cfg["scene"]["transforms"], fl.BaseRendererTransforms)
            check(cfg["cameraState"], fl.ThreeDeeCameraState)
            check(cfg["layers"]["grid"], fl.BaseRendererGridLayerSettings)
        elif name.startswith("Image"):
            check(cfg, fl.ImageConfig)
            check(cfg["imageMode"], fl.ImageModeConfig)
        else:
            check(cfg, fl.LogConfig)
