"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP) and bare MCAP files -> episodes, via rosbags.

``rosbags.highlevel.AnyReader`` reads all of them without ROS. A topic map says which topics
hold which arm's readings and commands; its default is the live backend's topics
(:func:`sherlearn.robot.ros.config.default_topics`), so a ``rosbag record`` of the real pair imports as
it is. A topic map file (``sherlearn import --topic-map MAP``, YAML or JSON) overrides fields of
:class:`~sherlearn.robot.ros.config.ArmTopics` per arm::

    fps: 100                      # the dataset's frame rate (default: the control rate)
    task_topic: /sherlearn/task   # optional: the stand-in's task state (targets, progress)
    arms:
      right: {pose: /eye_robot/FrameEE, joints: /eye_robot/JointState,
              sclera_force: /eye_robot/ScleraForces, length_scale_m: 0.001}
      left:  {pose: /SHER20/eye_robot/FrameEE}       # unlisted fields keep their defaults

One bag is one episode. Frames lie on a uniform grid at ``fps`` from the first instant every
present arm has joints and a sclera force to the last such reading; each frame holds the latest
message of each topic at or before its time (zero-order hold, as a controller would have seen
it). Times are the bag's receive stamps. Commands fill ``safety.applied_twist`` (converted to
{B}); an arm without joints and sclera force in the bag is NaN, like anything else not there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, DatasetError, parse_error
from sherlearn.importers.frames import Episode, blank, put
from sherlearn.params import ARMS, CONTROL_RATE_HZ
from sherlearn.robot.ros import msgs
from sherlearn.robot.ros.config import ArmTopics, default_topics

JOINTS = ("x", "y", "z", "yaw", "pitch")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass(frozen=True)
class TopicMap:
    arms: dict[str, ArmTopics]
    task_topic: str = "/sherlearn/task"
    fps: int | None = None

    @classmethod
    def default(cls) -> TopicMap:
        return cls(default_topics())

    @classmethod
    def from_dict(cls, raw: Any, where: str = "topic map") -> TopicMap:
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}: expected a mapping with `arms:` (and optional fps, "
                              "task_topic)")
        if unknown := sorted(map(str, set(raw) - {"arms", "task_topic", "fps"})):
            raise ConfigError(f"{where}: unknown keys {', '.join(unknown)}; known: arms, "
                              "fps, task_topic")
        arms = default_topics()
        allowed = {f.name for f in fields(ArmTopics)}
        if not isinstance(raw.get("arms") or {}, dict):
            raise ConfigError(f"{where}: arms must map right/left to their topics")
        for arm, over in (raw.get("arms") or {}).items():
            if arm not in arms:
                raise ConfigError(f"{where}: unknown arm {arm!r}; arms are right, left")
            if not isinstance(over, dict):
                raise ConfigError(f"{where}: arms.{arm} must map field names to topics")
            if bad := sorted(map(str, set(over) - allowed)):
                raise ConfigError(f"{where}: arms.{arm}: unknown fields {', '.join(bad)}; "
                                  f"fields: {', '.join(sorted(allowed))}")
            if "joint_names" in over:
                over = {**over, "joint_names": tuple(over["joint_names"])}
            arms[arm] = replace(arms[arm], **over)
        fps = raw.get("fps")
        if fps is not None and (not isinstance(fps, int) or fps < 1):
            raise ConfigError(f"{where}: fps must be a positive integer")
        return cls(arms, str(raw.get("task_topic", "/sherlearn/task")), fps)


def load_topic_map(path: str | Path) -> TopicMap:
    path = Path(path)
    try:
        text = path.read_text()
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            raw = yaml.safe_load(text)
        else:
            raw = json.loads(text)
    except OSError as err:
        raise ConfigError(f"cannot read topic map {path}: {err.strerror}") from None
    except Exception as err:  # noqa: BLE001
        raise ConfigError(f"topic map does not parse: {parse_error(path, err)}") from None
    return TopicMap.from_dict(raw, str(path))


def is_bag(path: Path) -> bool:
    return (path.is_file() and path.suffix.lower() in BAG_SUFFIXES) or (
        path.is_dir() and (path / "metadata.yaml").is_file())


def bag_kind(path: Path) -> str:
    if path.is_dir():
        return "ros2_bag"
    return {".bag": "ros1_bag", ".mcap": "mcap", ".db3": "ros2_bag"}[path.suffix.lower()]


@dataclass
class _Series:
    t: NDArray[np.int64]  # [ns]
    v: NDArray[np.float64]  # (n, d)

    def hold(self, grid: NDArray[np.int64]) -> NDArray[np.float64]:
        """Latest value at or before each grid time; NaN before the first."""
        idx = np.searchsorted(self.t, grid, side="right") - 1
        out = self.v[np.clip(idx, 0, None)].astype(float)
        out[idx < 0] = np.nan
        return out


def _norm_type(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def read_bag(path: str | Path, tmap: TopicMap | None = None, fps: int | None = None) -> Episode:
    """One bag (or MCAP file) -> one :class:`Episode` on a uniform grid at ``fps``."""
    path = Path(path)
    tmap = tmap or TopicMap.default()
    fps = fps or tmap.fps or CONTROL_RATE_HZ
    raw, found = _read_messages(path, _wanted(tmap))
    present = [a for a in ARMS if raw.get(tmap.arms[a].joints) and raw.get(tmap.arms[a].sclera_force)]
    if not present:
        expect = ", ".join(t for a in ARMS for t in (tmap.arms[a].joints, tmap.arms[a].sclera_force))
        raise DatasetError(f"{path}: no arm has both joints and sclera force here (expected "
                           f"{expect}; the file has {', '.join(sorted(found)) or 'no topics'}); "
                           "pass --topic-map to name its topics")
    req = [raw[t] for a in present for t in (tmap.arms[a].joints, tmap.arms[a].sclera_force)]
    t0 = max(r[0][0] for r in req)
    t1 = min(r[-1][0] for r in req)
    if t1 < t0:
        raise DatasetError(f"{path}: the arms' readings do not overlap in time")
    n = (t1 - t0) * fps // 1_000_000_000 + 1
    grid = t0 + (np.arange(n, dtype=np.int64) * 1_000_000_000) // fps
    frames = blank(n)
    for arm in present:
        _fill_arm(frames, arm, tmap.arms[arm], raw, grid)
    if tmap.task_topic and raw.get(tmap.task_topic):
        _fill_task(frames, raw[tmap.task_topic], grid)
    condition = {"source": bag_kind(path), "file": path.name, "arms": present,
                 "start_time_s": t0 * 1e-9, "duration_s": (t1 - t0) * 1e-9,
                 "topics": sorted(t for t in raw if raw[t])}
    task = _task_text(raw.get(tmap.task_topic) or [], path)
    return Episode(frames, task, condition, None)


def _read_messages(path: Path, want: dict[str, str]
                   ) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str]]:
    """The wanted topics' messages (receive stamp [ns], message), and every topic the file
    has with its type; DatasetError on a bad file or a topic of another type."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    raw: dict[str, list[tuple[int, Any]]] = {t: [] for t in want}
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        with reader:
            found = {c.topic: _norm_type(c.msgtype) for c in reader.connections}
            for topic, type_name in want.items():
                if topic in found and type_name and found[topic] != type_name:
                    raise DatasetError(f"{path}: topic {topic} holds {found[topic]}, the topic "
                                       f"map expects {type_name}; fix the map's *_type fields")
            conns = [c for c in reader.connections if c.topic in want]
            for con, stamp_ns, data in reader.messages(connections=conns) if conns else ():
                raw[con.topic].append((int(stamp_ns), reader.deserialize(data, con.msgtype)))
    except DatasetError:
        raise
    except Exception as err:  # noqa: BLE001 - rosbags raises many kinds on a bad file
        raise DatasetError(f"{path}: cannot read as a ROS bag / MCAP file: "
                           f"{type(err).__name__}: {err}") from None
    return raw, found


def _wanted(tmap: TopicMap) -> dict[str, str]:
    """Topic -> expected message type ('' where several are accepted)."""
    want: dict[str, str] = {}
    for t in tmap.arms.values():
        for topic, type_name in ((t.pose, t.pose_type), (t.joints, "sensor_msgs/JointState"),
                                 (t.sclera_force, t.force_type), (t.tip_force, t.force_type)):
            if topic:
                want[topic] = type_name
        want.update(msgs.command_types(t))
    if tmap.task_topic:
        want[tmap.task_topic] = "std_msgs/String"
    return want


def _series(items: list[tuple[int, Any]], fn: Any) -> _Series:
    t = np.array([s for s, _ in items], dtype=np.int64)
    v = np.array([np.asarray(fn(m), dtype=float).ravel() for _, m in items])
    order = np.argsort(t, kind="stable")
    return _Series(t[order], v[order])


def _fill_arm(frames: dict[str, Any], arm: str, t: ArmTopics,
              raw: dict[str, list[tuple[int, Any]]], grid: NDArray[np.int64]) -> None:
    joints = _series(raw[t.joints], lambda m: np.concatenate(msgs.read_joints(m, t))).hold(grid)
    put(frames, "observation.state", [f"{arm}_{j}" for j in JOINTS], joints[:, :5])
    put(frames, "observation.joint_velocity", [f"{arm}_{j}_vel" for j in JOINTS], joints[:, 5:])

    def sclera(m: Any) -> NDArray[np.float64]:
        f, depth = msgs.split_sclera(msgs.read_force(m, t), t)
        return np.array([f[0], f[1], depth])

    s = _series(raw[t.sclera_force], sclera).hold(grid)
    put(frames, "observation.sclera_force", [f"{arm}_Fx", f"{arm}_Fy"], s[:, :2])
    put(frames, "observation.state", [f"{arm}_insertion_depth"], s[:, 2:])
    if t.tip_force and raw.get(t.tip_force):
        tip = _series(raw[t.tip_force], lambda m: msgs.split_tip(msgs.read_force(m, t), t))
        put(frames, "observation.tip_force", [f"{arm}_Ftx", f"{arm}_Fty", f"{arm}_Ftz"],
            tip.hold(grid))
    rot = None
    if t.pose and raw.get(t.pose):
        pose = _series(raw[t.pose], lambda m: msgs.read_pose(m, t)).hold(grid).reshape(-1, 4, 4)
        rot = pose[:, :3, :3]
        put(frames, "observation.state", [f"{arm}_tip_p{a}" for a in "xyz"], pose[:, :3, 3])
        put(frames, "observation.state", [f"{arm}_shaft_{a}" for a in "xyz"], pose[:, :3, 2])
        quat = np.array([_wxyz(r) for r in rot])
        put(frames, "observation.tip_pose",
            [f"{arm}_{n}" for n in ("px", "py", "pz", "qw", "qx", "qy", "qz")],
            np.concatenate([pose[:, :3, 3], quat], axis=1))
    cmd = _commands(t, raw, grid)
    if cmd is not None:
        if t.command_frame == "base":
            if rot is None:
                cmd[:] = np.nan
            else:
                cmd = np.array([msgs.command_to_body(c, r, t) for c, r in zip(cmd, rot,
                                                                               strict=True)])
        put(frames, "safety.applied_twist",
            [f"{arm}_{n}" for n in ("vx", "vy", "vz", "wx", "wy", "wz")], cmd)


def _wxyz(r: NDArray[np.float64]) -> list[float]:
    if not np.all(np.isfinite(r)):
        return [math.nan] * 4
    x, y, z, w = msgs.rot_to_quat(r)
    return [w, x, y, z]


def _commands(t: ArmTopics, raw: dict[str, list[tuple[int, Any]]],
              grid: NDArray[np.int64]) -> NDArray[np.float64] | None:
    if t.command_type == "vector3_pair":
        if not (raw.get(t.linear_cmd) and raw.get(t.angular_cmd)):
            return None
        lin = _series(raw[t.linear_cmd], lambda m: [m.x, m.y, m.z]).hold(grid)
        ang = _series(raw[t.angular_cmd], lambda m: [m.x, m.y, m.z]).hold(grid)
        return np.concatenate([lin * t.length_scale_m, ang * t.angular_scale_radps], axis=1)
    if not raw.get(t.linear_cmd):
        return None
    return _series(raw[t.linear_cmd], lambda m: msgs.read_command(m, None, t)).hold(grid)


def _fill_task(frames: dict[str, Any], items: list[tuple[int, Any]],
               grid: NDArray[np.int64]) -> None:
    def parse(m: Any) -> list[float]:
        try:
            d = json.loads(m.data)
            return [*d["target_rel_m"], float(d["is_pin"]), float(d["progress"])]
        except (ValueError, KeyError, TypeError):
            return [math.nan] * 5

    held = _series(items, parse).hold(grid)
    put(frames, "observation.state",
        ["target_dx", "target_dy", "target_dz", "target_is_pin", "trial_progress"], held)


def _task_text(items: list[tuple[int, Any]], path: Path) -> str:
    for _, m in items[::-1]:
        try:
            return str(json.loads(m.data)["task"])
        except (ValueError, KeyError, TypeError):
            continue
    return f"imported from {path.name}"
