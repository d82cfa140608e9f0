"""The full-rate MCAP log of a recording session (every control tick, whatever the dataset fps).

JSON messages with ``jsonschema`` schemas, zstd chunks, full indexes: what Foxglove and the mcap
CLI read (``foxglove/sherlearn_layout.json`` lays out its panels for this log). Topics:

=====================  =======================================================================
``/session``           once, first: control rate, dataset fps, repo id, robot type, features
``/episode``           attempt events: ``start`` (task, condition), ``saved`` (episode index),
                       ``discarded`` (reason: re-record, interrupted, ...)
``/observation``       every tick: each ``observation.*`` feature as {element name: value} (SI)
``/action``            every tick: the nominal twist, {right_vx: ..., left_wz: ...} [m/s, rad/s]
``/safety``            every tick: each ``safety.*`` feature as {element name: value}
``/right/sclera_force`` every tick: fx_mN, fy_mN, norm_mN (for plots)
``/left/sclera_force``  same, left tool
``/joint_state``       every tick: name[10], position[10], velocity[10] (measured),
                       applied_velocity[10] (what the safety layer sent)
``/tf``                ``foxglove.FrameTransforms``, every tick: both tool-tip frames in their
                       bases; in simulation also the eye, and (once a second) the bases and
                       the microscope in the world (:mod:`sherlearn.record.foxglove_msgs`)
``/microscope/image``  ``foxglove.CompressedImage`` (JPEG), each recorded image (``--video``)
``/log``               ``foxglove.Log``: episode starts and ends, safety faults, sclera force
                       over the 120 mN limit and back
=====================  =======================================================================

Log time is the robot's clock: each attempt starts at the wall-clock time it began (or just
after the previous attempt, when the simulator runs faster than real time), and each tick is
placed at that start plus the robot's clock reading of the tick's observation since the
attempt's reset (the simulator's time in simulation), so the log's timeline is the robot's.

Every tick message has ``attempt`` (session-unique attempt number), ``tick`` (control tick in the
attempt) and ``time_s`` (episode time on the robot's clock). ``/observation``, ``/action`` and
``/safety`` hold every dataset feature except images (and features that copy another),
losslessly (float32 values written as JSON numbers, non-finite as ``null``), so
:mod:`sherlearn.record.convert` rebuilds the dataset from the log.

Messages are encoded by orjson (NaN and infinities become ``null``, as its documentation says
and ``tests/test_record_mcap.py`` checks): about ten times faster than ``json.dumps`` on the
per-tick messages, which made the log as costly as the simulation.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import orjson
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.features import (
    ACTION_FEATURE,
    FEATURE_BY_KEY,
    JOINTS,
    OBSERVATION_FEATURES,
    SAFETY_FEATURES,
    Feature,
)
from sherlearn.record import foxglove_msgs as fox

LOG_FORMAT = "sherlearn.session/1"
_MAGIC = b"\x89MCAP0\r\n"
_NUM = {"type": ["number", "null"]}
_TICK_FIELDS = {
    "attempt": {"type": "integer", "description": "attempt number in the session"},
    "tick": {"type": "integer", "description": "control tick in the attempt"},
    "time_s": {"type": "number", "description": "episode time [s]"},
}
JOINT_NAMES = [f"{arm}_{j}" for arm in ("right", "left") for j in JOINTS]
SCLERA_LIMIT_MN = 120.0  # the paper's safe limit (DESIGN.md section 2)
FAULTS = {0: "fault cleared", 1: "bad command", 2: "stale reading", 3: "solver failure",
          4: "infeasible", 5: "guards relaxed",
          -1: "fault code not a number"}  # safety.fault codes (sherlearn.features)
_LOGGED_OBSERVATION = tuple(f for f in OBSERVATION_FEATURES
                            if getattr(f, "copy_of", None) is None)
"""Observation features written to ``/observation``: those that copy another are rebuilt."""


def _vector_schema(feat: Feature) -> dict[str, Any]:
    return {"type": "object", "description": f"{feat.doc} [{feat.unit}]",
            "properties": {n: _NUM for n in feat.names}, "required": list(feat.names)}


def _group_schema(title: str, feats: tuple[Feature, ...], prefix: str) -> dict[str, Any]:
    props: dict[str, Any] = dict(_TICK_FIELDS)
    for f in feats:
        props[f.key.removeprefix(prefix)] = _vector_schema(f)
    return {"title": title, "type": "object", "properties": props,
            "required": list(props)}


def schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """topic -> (schema name, JSON schema)."""
    arm_force = {"title": "sherlearn.ScleraForce", "type": "object", "properties": {
        **_TICK_FIELDS,
        "fx_mN": {"type": ["number", "null"], "description": "F_x in the tool frame [mN]"},
        "fy_mN": {"type": ["number", "null"], "description": "F_y in the tool frame [mN]"},
        "norm_mN": {"type": ["number", "null"], "description": "|F_s| [mN]"}}}
    vec10 = {"type": "array", "items": _NUM, "minItems": 10, "maxItems": 10}
    joint = {"title": "sherlearn.JointState", "type": "object", "properties": {
        **_TICK_FIELDS, "name": {"type": "array", "items": {"type": "string"}},
        "position": {**vec10, "description": "[m, m, m, rad, rad] per arm"},
        "velocity": {**vec10, "description": "measured [m/s, rad/s]"},
        "applied_velocity": {**vec10, "description": "sent by the safety layer [m/s, rad/s]"}}}
    action = {"title": "sherlearn.Action", "type": "object", "description": ACTION_FEATURE.doc,
              "properties": {**_TICK_FIELDS, **{n: _NUM for n in ACTION_FEATURE.names}}}
    episode = {"title": "sherlearn.EpisodeEvent", "type": "object", "properties": {
        "attempt": {"type": "integer"},
        "event": {"type": "string", "enum": ["start", "saved", "discarded"]},
        "episode_index": {"type": ["integer", "null"]},
        "task": {"type": "string"}, "condition": {"type": "object"},
        "ticks": {"type": "integer"}, "reason": {"type": "string"}},
        "required": ["attempt", "event"]}
    session = {"title": "sherlearn.Session", "type": "object", "properties": {
        "format": {"type": "string"}, "control_rate_hz": {"type": "number"},
        "dataset_fps": {"type": "integer"}, "repo_id": {"type": "string"},
        "robot_type": {"type": "string"}, "features": {"type": "object"},
        "started_unix_s": {"type": "number"}}, "required": ["format", "control_rate_hz"]}
    return {
        "/session": ("sherlearn.Session", session),
        "/episode": ("sherlearn.EpisodeEvent", episode),
        "/observation": ("sherlearn.Observation",
                         _group_schema("sherlearn.Observation", _LOGGED_OBSERVATION,
                                       "observation.")),
        "/action": ("sherlearn.Action", action),
        "/safety": ("sherlearn.Safety",
                    _group_schema("sherlearn.Safety", SAFETY_FEATURES, "safety.")),
        "/right/sclera_force": ("sherlearn.ScleraForce", arm_force),
        "/left/sclera_force": ("sherlearn.ScleraForce", arm_force),
        "/joint_state": ("sherlearn.JointState", joint),
    }


def _named(feat: Feature, arr: NDArray[np.float32]) -> dict[str, float]:
    """{element name: value}; non-finite values are written as ``null`` by orjson."""
    return dict(zip(feat.names, arr.tolist(), strict=True))


class SessionLog:
    """Writes one session's MCAP log. Use as a context manager, or call :meth:`close`.

    Args:
        path: the ``.mcap`` file (its folder is created).
        control_dt_s: control period [s].
        session: what ``/session`` carries (dataset fps, repo id, robot type, ...).
        scene: the simulator's frames (:func:`sherlearn.record.foxglove_msgs.scene_of`): the
            bases, the microscope and the eye on ``/tf``; None on the real pair.
    """

    def __init__(self, path: str | Path, control_dt_s: float,
                 session: Mapping[str, Any] | None = None,
                 scene: fox.SimScene | None = None) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD,
                              chunk_size=256 * 1024)
        self._writer.start(profile="", library="sherlearn")
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        topics = {**schemas(), **{t: (n, fox.SCHEMAS[n]) for t, n in fox.TOPICS.items()}}
        for topic, (name, schema) in topics.items():
            if name not in schema_ids:
                schema_ids[name] = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[name])
        self.dt_ns = int(round(control_dt_s * 1e9))
        self._static_every = max(1, round(1.0 / control_dt_s))  # ticks: once a second
        self._scene = scene
        self._eye: tuple[Any, Any] | None = None
        self._t0_ns = time.time_ns()
        self._last_ns = self._t0_ns  # latest log time written
        self._attempt = -1
        self._attempt_t0 = self._t0_ns
        self._ticks = 0
        self._fault: list[float] = [0, 0]  # safety.fault codes of the last tick
        self._over = [False, False]
        self._closed = False
        meta = {"format": LOG_FORMAT, "control_rate_hz": 1.0 / control_dt_s,
                "started_unix_s": self._t0_ns / 1e9, **(session or {})}
        self._send("/session", meta, self._t0_ns)
        self._writer.add_metadata("sherlearn.session", {
            k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()})

    def _send(self, topic: str, msg: Mapping[str, Any], t_ns: int) -> None:
        data = orjson.dumps(msg)
        self._writer.add_message(self._channels[topic], log_time=t_ns, data=data,
                                 publish_time=t_ns)

    @property
    def attempt(self) -> int:
        return self._attempt

    def message(self, text: str, level: str = "info", name: str = "sherlearn.record",
                t_ns: int | None = None) -> None:
        """A ``foxglove.Log`` line on ``/log`` (at the latest log time unless ``t_ns``)."""
        t = self._last_ns if t_ns is None else t_ns
        self._send(fox.LOG_TOPIC, fox.log_message(fox.stamp(t), level, text, name), t)

    def start_attempt(self, task: str, condition: Mapping[str, Any]) -> int:
        """A new attempt at an episode begins (after the robot's reset); returns its number."""
        self._attempt += 1
        self._ticks = 0
        self._fault = [0, 0]
        self._over = [False, False]
        self._attempt_t0 = max(time.time_ns(), self._last_ns + self.dt_ns)
        self._last_ns = self._attempt_t0
        cond = json.loads(json.dumps(condition, default=str))
        self._send("/episode", {"attempt": self._attempt, "event": "start", "task": task,
                                "condition": cond}, self._attempt_t0)
        what = ", ".join(f"{k} {cond[k]}" for k in ("seed", "mode", "posture", "operator",
                                                     "safety") if k in cond)
        self.message(f"attempt {self._attempt} starts ({what}): {task}")
        if self._scene is not None:
            self._scene.refresh()
            self._eye = self._scene.eye()
        return self._attempt

    def log_tick(self, frame: Mapping[str, NDArray[np.float32]], tick: int, time_s: float,
                 image: NDArray[np.uint8] | None = None) -> None:
        """One control tick: observation, nominal action, safety decision, frames, image.

        Args:
            time_s: the robot's clock at the tick's observation, since the attempt's reset [s].
            image: the microscope image recorded with this tick's frame, if any.
        """
        t_ns = self._attempt_t0 + int(round(time_s * 1e9))
        self._last_ns = max(self._last_ns, t_ns)
        self._ticks = tick + 1
        head: dict[str, Any] = {"attempt": self._attempt, "tick": tick, "time_s": float(time_s)}
        obs = dict(head)
        for f in _LOGGED_OBSERVATION:
            obs[f.key.removeprefix("observation.")] = _named(f, frame[f.key])
        self._send("/observation", obs, t_ns)
        self._send("/action", {**head, **_named(ACTION_FEATURE, frame["action"])}, t_ns)
        saf = dict(head)
        for f in SAFETY_FEATURES:
            saf[f.key.removeprefix("safety.")] = _named(f, frame[f.key])
        self._send("/safety", saf, t_ns)
        fs = frame["observation.sclera_force"].astype(float) * 1e3
        for i, arm in enumerate(fox.ARMS):
            fx, fy = float(fs[2 * i]), float(fs[2 * i + 1])
            norm = math.hypot(fx, fy)
            self._send(f"/{arm}/sclera_force", {
                **head, "fx_mN": fx, "fy_mN": fy, "norm_mN": norm}, t_ns)
            if (norm > SCLERA_LIMIT_MN) != self._over[i] and math.isfinite(norm):
                self._over[i] = not self._over[i]
                self.message(f"{arm} sclera force {norm:.1f} mN: "
                             + ("over" if self._over[i] else "back under")
                             + f" the {SCLERA_LIMIT_MN:g} mN limit",
                             "warning" if self._over[i] else "info", t_ns=t_ns)
        state = frame["observation.state"]
        self._send("/joint_state", {
            **head, "name": JOINT_NAMES,
            "position": state[:10].tolist(),
            "velocity": frame["observation.joint_velocity"].tolist(),
            "applied_velocity": frame["safety.applied_joint_velocity"].tolist()}, t_ns)
        ts = fox.stamp(t_ns)
        tfs = fox.tool_transforms(ts, frame["observation.tip_pose"])
        if self._scene is not None:
            if tick % self._static_every == 0:
                tfs += self._scene.static(ts)
            if self._eye is not None and (eye := fox.transform(ts, fox.WORLD, "eye",
                                                               *self._eye)) is not None:
                tfs.append(eye)
            self._eye = self._scene.eye()  # after the step: the next tick's observation
        self._send(fox.TF_TOPIC, {"transforms": tfs}, t_ns)
        if image is not None:
            self._send(fox.IMAGE_TOPIC, fox.jpeg_image(ts, image), t_ns)
        faults = frame["safety.fault"].tolist()
        if faults == self._fault:
            return
        for i, arm in enumerate(fox.ARMS):
            code = int(faults[i]) if math.isfinite(faults[i]) else -1
            if code != self._fault[i]:
                what = FAULTS.get(code, "unknown code")
                self.message(f"{arm} arm: {what}" + (f" (safety fault {code})" if code else ""),
                             "warning" if code else "info", name="sherlearn.safety", t_ns=t_ns)
                self._fault[i] = code

    def end_attempt(self, saved_as: int | None, reason: str = "") -> None:
        """The attempt ends: saved as dataset episode ``saved_as``, or discarded (None)."""
        self._last_ns += 1
        event = "saved" if saved_as is not None else "discarded"
        self._send("/episode", {"attempt": self._attempt, "event": event,
                                "episode_index": saved_as, "ticks": self._ticks,
                                "reason": reason}, self._last_ns)
        if saved_as is not None:
            self.message(f"attempt {self._attempt} saved as episode {saved_as} "
                         f"({self._ticks} ticks){': ' + reason if reason else ''}")
        else:
            self.message(f"attempt {self._attempt} discarded ({reason or 'no reason given'}; "
                         f"{self._ticks} ticks)", "warning")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._fh.close()

    def __enter__(self) -> SessionLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------- reading
@dataclass
class Attempt:
    """One attempt read back from a log; ``frames`` are dataset rows (float32, every tick)."""

    attempt: int
    task: str
    condition: dict[str, Any]
    status: str = "open"  # open | saved | discarded
    episode_index: int | None = None
    reason: str = ""
    frames: list[dict[str, NDArray[np.float32]]] = field(default_factory=list)


@dataclass
class SessionInfo:
    meta: dict[str, Any]
    truncated: bool = False


def _vec(feat: Feature, named: Mapping[str, Any]) -> NDArray[np.float32]:
    return np.array([np.nan if (v := named.get(n)) is None else v for n in feat.names],
                    dtype=np.float32)


def _frame(obs: Mapping[str, Any], act: Mapping[str, Any],
           saf: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
    frame = {}
    for f in _LOGGED_OBSERVATION:
        frame[f.key] = _vec(f, obs[f.key.removeprefix("observation.")])
    for f in OBSERVATION_FEATURES:
        if (src := getattr(f, "copy_of", None)) is not None:
            frame[f.key] = frame[src].copy()
    frame["action"] = _vec(ACTION_FEATURE, act)
    for f in SAFETY_FEATURES:
        frame[f.key] = _vec(f, saf[f.key.removeprefix("safety.")])
    return frame


def read_session(path: str | Path, salvage: bool = False
                 ) -> tuple[SessionInfo, Iterator[Attempt]]:
    """Read a session log: its ``/session`` record, then its attempts one at a time.

    Args:
        salvage: read a truncated log (a session that was killed) up to its last complete
            record, instead of refusing it.

    Raises:
        DatasetError: not an MCAP file, corrupt, truncated (without ``salvage``), or not a
            sherlearn session log.
    """
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader, SeekingReader

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"no MCAP log at {path}")
    size = path.stat().st_size
    with open(path, "rb") as probe:
        head = probe.read(len(_MAGIC))
        probe.seek(max(0, size - len(_MAGIC)))
        tail = probe.read(len(_MAGIC))
    if head != _MAGIC:
        raise DatasetError(f"{path} is not a readable MCAP file (no MCAP magic at the start)")
    if tail != _MAGIC and not salvage:
        raise DatasetError(f"{path} is truncated (no MCAP footer: the session did not end "
                           "cleanly); pass --salvage to convert the episodes it holds")
    fh = open(path, "rb")  # noqa: SIM115 - closed by the generator
    try:
        if not salvage:
            reader = SeekingReader(fh)
            summary = reader.get_summary()
            if summary is None:
                raise DatasetError(f"{path} is truncated (no summary/footer: the session did "
                                   "not end cleanly); pass --salvage to convert what it holds")
            source = reader.iter_messages(log_time_order=False)
        else:
            source = NonSeekingReader(fh).iter_messages(log_time_order=False)
        first = next(iter(source), None)
    except DatasetError:
        fh.close()
        raise
    except (McapError, ValueError, OSError, EOFError, StopIteration, Exception) as err:  # noqa: BLE001
        fh.close()
        raise DatasetError(f"{path} is not a readable MCAP file ({type(err).__name__}: "
                           f"{err})") from None
    if first is None or first[1].topic != "/session":
        fh.close()
        raise DatasetError(f"{path} is not a sherlearn session log (no /session record first)")
    meta = json.loads(first[2].data)
    if meta.get("format") != LOG_FORMAT:
        fh.close()
        raise DatasetError(f"{path}: unknown log format {meta.get('format')!r}, expected "
                           f"{LOG_FORMAT!r}")
    info = SessionInfo(meta=meta)
    return info, _attempts(path, fh, source, info, salvage)


def _attempts(path: Path, fh: BinaryIO, source: Iterator[Any], info: SessionInfo,
              salvage: bool) -> Iterator[Attempt]:
    from mcap.exceptions import McapError

    cur: Attempt | None = None
    parts: dict[str, Any] = {}
    try:
        try:
            for _schema, channel, message in source:
                topic = channel.topic
                if topic not in ("/episode", "/observation", "/action", "/safety"):
                    continue
                msg = json.loads(message.data)
                if topic == "/episode":
                    if msg["event"] == "start":
                        cur = Attempt(msg["attempt"], msg.get("task", ""),
                                      msg.get("condition", {}))
                        parts = {}
                    elif cur is not None and msg["attempt"] == cur.attempt:
                        cur.status = msg["event"]
                        cur.episode_index = msg.get("episode_index")
                        cur.reason = msg.get("reason", "")
                        yield cur
                        cur = None
                    continue
                if cur is None or msg["attempt"] != cur.attempt:
                    continue
                tick = msg["tick"]
                slot = parts.setdefault(tick, {})
                slot[topic] = msg
                if len(slot) == 3:
                    del parts[tick]
                    cur.frames.append(_frame(slot["/observation"], slot["/action"],
                                             slot["/safety"]))
        except (McapError, EOFError, ValueError, KeyError) as err:
            if not salvage:
                raise DatasetError(f"{path} is corrupt ({type(err).__name__}: {err})") from None
            info.truncated = True
        except Exception as err:  # noqa: BLE001 - zstd/struct errors in a damaged chunk
            if not salvage:
                raise DatasetError(f"{path} is corrupt ({type(err).__name__}: {err})") from None
            info.truncated = True
        if cur is not None:  # the log ended inside an attempt
            cur.status = "open"
            cur.reason = "log ended (session killed)"
            yield cur
    finally:
        fh.close()


def feature_names_match(meta: Mapping[str, Any]) -> list[str]:
    """Differences between the log's declared features and this build's (empty: same)."""
    from sherlearn.record.dataset import feature_mismatch

    feats = meta.get("features")
    if not isinstance(feats, Mapping):
        return ["the log declares no features"]
    want = {k: v.lerobot() for k, v in FEATURE_BY_KEY.items()}
    # the log holds the float features; images and the per-episode condition string are not
    have = {k: v for k, v in feats.items() if v.get("dtype") not in ("video", "image", "string")}
    return feature_mismatch(have, want)
