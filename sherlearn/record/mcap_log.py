"""The full-rate MCAP log of a recording session (every control tick, whatever the dataset fps).

JSON messages with ``jsonschema`` schemas, zstd chunks, full indexes: what Foxglove and the mcap
CLI read (``foxglove/sherlearn_layout.json`` lays out its panels for this log). Topics:

=====================  =======================================================================
``/session``           once, first: control rate, dataset fps, repo id, robot type, features
``/episode``           attempt events: ``start`` (task, condition), ``saved`` (episode index),
                       ``discarded`` (reason: re-record, interrupted, ...)
``/observation``       every tick: each ``observation.*`` feature as {element name: value} (SI);
                       ``vision`` (``observation.vision``) where the environment has it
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
                       over the limit (``params.SCLERA_LIMIT_N``, 120 mN) and back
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

This module writes the log (:class:`SessionLog`); :mod:`sherlearn.record.mcap_read` reads it
back (:func:`read_session`, re-exported here) and :mod:`sherlearn.record.mcap_schemas` holds the
topics' schemas.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import orjson
from numpy.typing import NDArray

from sherlearn.features import ACTION_FEATURE, SAFETY_FEATURES, VISION_FEATURE, Feature
from sherlearn.params import SCLERA_LIMIT_N
from sherlearn.record import foxglove_msgs as fox
from sherlearn.record.mcap_read import Attempt, SessionInfo, feature_names_match, read_session
from sherlearn.record.mcap_schemas import JOINT_NAMES, LOG_FORMAT, LOGGED_OBSERVATION, schemas

__all__ = ["FAULTS", "LOG_FORMAT", "SCLERA_LIMIT_MN", "Attempt", "SessionInfo", "SessionLog",
           "feature_names_match", "read_session", "schemas"]

SCLERA_LIMIT_MN = SCLERA_LIMIT_N * 1e3  # the paper's safe limit [mN] (DESIGN.md section 2)
FAULTS = {0: "fault cleared", 1: "bad command", 2: "stale reading", 3: "solver failure",
          4: "infeasible", 5: "guards relaxed",
          -1: "fault code not a number"}  # safety.fault codes (sherlearn.features)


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
        self._log_features(frame, head, t_ns)
        self._log_sclera_forces(frame, head, t_ns)
        state = frame["observation.state"]
        self._send("/joint_state", {
            **head, "name": JOINT_NAMES,
            "position": state[:10].tolist(),
            "velocity": frame["observation.joint_velocity"].tolist(),
            "applied_velocity": frame["safety.applied_joint_velocity"].tolist()}, t_ns)
        ts = fox.stamp(t_ns)
        self._send(fox.TF_TOPIC, {"transforms": self._transforms(frame, tick, ts)}, t_ns)
        if image is not None:
            self._send(fox.IMAGE_TOPIC, fox.jpeg_image(ts, image), t_ns)
        self._log_faults(frame["safety.fault"].tolist(), t_ns)

    def _log_features(self, frame: Mapping[str, NDArray[np.float32]], head: dict[str, Any],
                      t_ns: int) -> None:
        """``/observation``, ``/action``, ``/safety``: the dataset features, by element name."""
        obs = dict(head)
        for f in LOGGED_OBSERVATION:
            obs[f.key.removeprefix("observation.")] = _named(f, frame[f.key])
        if (vision := frame.get(VISION_FEATURE.key)) is not None:
            obs["vision"] = _named(VISION_FEATURE, vision)
        self._send("/observation", obs, t_ns)
        self._send("/action", {**head, **_named(ACTION_FEATURE, frame["action"])}, t_ns)
        saf = dict(head)
        for f in SAFETY_FEATURES:
            saf[f.key.removeprefix("safety.")] = _named(f, frame[f.key])
        self._send("/safety", saf, t_ns)

    def _log_sclera_forces(self, frame: Mapping[str, NDArray[np.float32]],
                           head: dict[str, Any], t_ns: int) -> None:
        """``/<arm>/sclera_force`` [mN], and a ``/log`` line where one crosses the limit."""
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

    def _transforms(self, frame: Mapping[str, NDArray[np.float32]], tick: int,
                    ts: dict[str, int]) -> list[dict[str, Any]]:
        """The tool tips in their bases; in simulation also the eye and, once a second, the
        bases and the microscope in the world."""
        tfs = fox.tool_transforms(ts, frame["observation.tip_pose"])
        if self._scene is not None:
            if tick % self._static_every == 0:
                tfs += self._scene.static(ts)
            if self._eye is not None and (eye := fox.transform(ts, fox.WORLD, "eye",
                                                               *self._eye)) is not None:
                tfs.append(eye)
            self._eye = self._scene.eye()  # after the step: the next tick's observation
        return tfs

    def _log_faults(self, faults: list[float], t_ns: int) -> None:
        """A ``/log`` line where an arm's ``safety.fault`` code changes."""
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
