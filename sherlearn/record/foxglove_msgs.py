"""Foxglove's well-known message schemas, JSON-encoded, for the session log's 3D, image and log
panels (``foxglove.FrameTransforms``, ``foxglove.CompressedImage``, ``foxglove.Log``).

Foxglove reads a JSON message under a ``jsonschema`` schema whose name is a well-known one as that
message: fields as in Foxglove's message reference (docs.foxglove.dev, "Message schemas"), times
as ``{"sec", "nsec"}``, enums as their integer, ``bytes`` as base64 strings (the schema says so
with ``"contentEncoding": "base64"``; that is how Foxglove knows to decode them). The schemas
below are written from that reference; ``tests/test_foxglove_mcap.py`` validates the logged
messages against them (jsonschema) and builds each one with the Foxglove SDK's own typed
message classes (``foxglove.messages``, the official definitions), which reject unknown fields
and wrong types.

Frames (metres, quaternions x, y, z, w):

    world          the simulator's world: the eye's centre, the microscope looking down -z
      right/base   SHER 2.1's base frame {S} (static; the simulator's registration)
        right/tool the right tool-tip frame {B} (observation.tip_pose), every tick
      left/base, left/tool   the same, SHER 2.0
      eye          the eyeball, turning about its centre (simulator only: no sensor on a real eye)
      microscope   the microscope camera's optical frame (+z into the image; simulator)

On the real pair the bases are not registered to each other, so ``right/base`` and ``left/base``
are two roots (Foxglove shows one at a time as the display frame).
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

TF_TOPIC = "/tf"
IMAGE_TOPIC = "/microscope/image"
LOG_TOPIC = "/log"
IMAGE_FRAME = "microscope"
WORLD = "world"
ARMS = ("right", "left")

# foxglove.LogLevel
LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}

_TIME: dict[str, Any] = {
    "type": "object", "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
    "required": ["sec", "nsec"]}


def _xyz(title: str, names: str) -> dict[str, Any]:
    return {"title": title, "type": "object",
            "properties": {n: {"type": "number"} for n in names}, "required": list(names)}


FRAME_TRANSFORM: dict[str, Any] = {
    "title": "foxglove.FrameTransform", "type": "object",
    "description": "pose of the child frame in the parent frame",
    "properties": {
        "timestamp": {**_TIME, "description": "time of the transform (the robot's clock)"},
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": {**_xyz("foxglove.Vector3", "xyz"), "description": "[m]"},
        "rotation": _xyz("foxglove.Quaternion", "xyzw")},
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms", "type": "object",
        "description": "the tools' tip frames in their bases, the bases and the eye in the world",
        "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM}},
        "required": ["transforms"]},
    "foxglove.CompressedImage": {
        "title": "foxglove.CompressedImage", "type": "object",
        "description": "the microscope image (observation.images.microscope), JPEG",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string", "enum": ["jpeg", "png", "webp", "avif"]}},
        "required": ["timestamp", "frame_id", "data", "format"]},
    "foxglove.Log": {
        "title": "foxglove.Log", "type": "object",
        "description": "episode events, safety faults and sclera-force limit crossings",
        "properties": {
            "timestamp": _TIME,
            "level": {"title": "foxglove.LogLevel", "type": "integer",
                      "enum": sorted(LOG_LEVELS.values()),
                      "description": ", ".join(f"{v} {k}" for k, v in LOG_LEVELS.items())},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0}},
        "required": ["timestamp", "level", "message", "name", "file", "line"]},
}

TOPICS: dict[str, str] = {TF_TOPIC: "foxglove.FrameTransforms",
                          IMAGE_TOPIC: "foxglove.CompressedImage", LOG_TOPIC: "foxglove.Log"}


def stamp(t_ns: int) -> dict[str, int]:
    """A Foxglove time from nanoseconds."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def transform(ts: Mapping[str, int], parent: str, child: str, xyz: Any, xyzw: Any
              ) -> dict[str, Any] | None:
    """One FrameTransform; None when a value is not finite (a fault: Foxglove needs numbers)."""
    x, y, z = (float(v) for v in xyz)
    qx, qy, qz, qw = (float(v) for v in xyzw)
    if not math.isfinite(x + y + z + qx + qy + qz + qw):
        return None
    return {"timestamp": ts, "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": z},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def tool_transforms(ts: Mapping[str, int], tip_pose: NDArray[np.float32]
                    ) -> list[dict[str, Any]]:
    """Each tool-tip frame {B} in its base {S} from ``observation.tip_pose`` (14,): per arm
    px, py, pz [m], qw, qx, qy, qz."""
    p = tip_pose.tolist()
    out = []
    for i, arm in enumerate(ARMS):
        px, py, pz, qw, qx, qy, qz = p[7 * i: 7 * i + 7]
        tf = transform(ts, f"{arm}/base", f"{arm}/tool", (px, py, pz), (qx, qy, qz, qw))
        if tf is not None:
            out.append(tf)
    return out


def log_message(ts: Mapping[str, int], level: str, message: str, name: str,
                file: str = "", line: int = 0) -> dict[str, Any]:
    if level not in LOG_LEVELS:
        raise ValueError(f"unknown log level {level!r}; choose one of: {', '.join(LOG_LEVELS)}")
    return {"timestamp": dict(ts), "level": LOG_LEVELS[level], "message": message,
            "name": name, "file": file, "line": line}


def jpeg_image(ts: Mapping[str, int], image: NDArray[np.uint8], quality: int = 90
               ) -> dict[str, Any]:
    """A CompressedImage (JPEG) of an (H, W, 3) uint8 RGB image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image[..., :3])).save(buf, format="JPEG",
                                                               quality=quality)
    return {"timestamp": dict(ts), "frame_id": IMAGE_FRAME,
            "data": base64.b64encode(buf.getvalue()).decode("ascii"), "format": "jpeg"}


def _mat_to_xyzw(rot: NDArray[np.float64]) -> tuple[float, float, float, float]:
    from sherlearn.robot import quat_wxyz

    w, x, y, z = quat_wxyz(np.asarray(rot, dtype=float).reshape(3, 3)).tolist()
    return x, y, z, w


class SimScene:
    """The simulator's frames that a real pair cannot measure: the bases in the world and the
    eye. Read from a :class:`sherlearn.robot.sim.pair.SimPair` (``env.sim``)."""

    def __init__(self, sim: Any) -> None:
        self._sim = sim
        self._base: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self._camera: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def refresh(self) -> None:
        """Read the bases again (after a reset: they are cached there)."""
        self._base = {arm: (tuple(self._sim.arms[arm].base_pos.tolist()),
                            _mat_to_xyzw(self._sim.arms[arm].base_rot)) for arm in ARMS}
        self._camera = None
        try:
            cam = self._sim.model.camera(IMAGE_FRAME).id
        except (KeyError, AttributeError):
            return
        d = self._sim.data
        # MuJoCo's camera looks down its -z with +y up; an image's optical frame has +y down
        # and +z into the image: the same axes turned half a turn about x.
        optical = d.cam_xmat[cam].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        self._camera = (tuple(d.cam_xpos[cam].tolist()), _mat_to_xyzw(optical))

    def static(self, ts: Mapping[str, int]) -> list[dict[str, Any]]:
        if not self._base:
            self.refresh()
        out = [transform(ts, WORLD, f"{arm}/base", *self._base[arm]) for arm in ARMS]
        if self._camera is not None:
            out.append(transform(ts, WORLD, IMAGE_FRAME, *self._camera))
        return [t for t in out if t is not None]

    def eye(self) -> tuple[tuple[float, ...], tuple[float, float, float, float]]:
        """The eye's centre [m] and orientation (x, y, z, w) in the world now."""
        d, body = self._sim.data, self._sim.eye_body
        w, x, y, z = d.xquat[body].tolist()
        return tuple(d.xpos[body].tolist()), (x, y, z, w)


def scene_of(env: Any) -> SimScene | None:
    """The simulator's scene frames of ``env`` (a VesselFollowingEnv), or None (real pair)."""
    sim = getattr(env, "sim", None)
    if sim is None or not all(hasattr(sim, a) for a in ("data", "eye_body", "arms")):
        return None
    return SimScene(sim)
