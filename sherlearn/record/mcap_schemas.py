"""The JSON schemas of the session log's own topics (``jsonschema``, as Foxglove reads them).

The Foxglove well-known schemas (``/tf``, ``/microscope/image``, ``/log``) are in
:mod:`sherlearn.record.foxglove_msgs`; the topics are listed in :mod:`sherlearn.record.mcap_log`.
"""

from __future__ import annotations

from typing import Any

from sherlearn.features import (
    ACTION_FEATURE,
    JOINTS,
    OBSERVATION_FEATURES,
    SAFETY_FEATURES,
    VISION_FEATURE,
    Feature,
)

LOG_FORMAT = "sherlearn.session/1"
_NUM = {"type": ["number", "null"]}
_TICK_FIELDS = {
    "attempt": {"type": "integer", "description": "attempt number in the session"},
    "tick": {"type": "integer", "description": "control tick in the attempt"},
    "time_s": {"type": "number", "description": "episode time [s]"},
}
JOINT_NAMES = tuple(f"{arm}_{j}" for arm in ("right", "left") for j in JOINTS)
LOGGED_OBSERVATION = tuple(f for f in OBSERVATION_FEATURES if getattr(f, "copy_of", None) is None)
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
    arm_force = _sclera_force_schema()
    return {
        "/session": ("sherlearn.Session", _session_schema()),
        "/episode": ("sherlearn.EpisodeEvent", _episode_schema()),
        "/observation": ("sherlearn.Observation", _observation_schema()),
        "/action": ("sherlearn.Action", _action_schema()),
        "/safety": ("sherlearn.Safety",
                    _group_schema("sherlearn.Safety", SAFETY_FEATURES, "safety.")),
        "/right/sclera_force": ("sherlearn.ScleraForce", arm_force),
        "/left/sclera_force": ("sherlearn.ScleraForce", arm_force),
        "/joint_state": ("sherlearn.JointState", _joint_schema()),
    }


def _observation_schema() -> dict[str, Any]:
    """``/observation``: every logged observation feature, and ``vision`` where the
    environment has it (not required: v0's logs and those from before it have none)."""
    schema = _group_schema("sherlearn.Observation", LOGGED_OBSERVATION, "observation.")
    schema["properties"]["vision"] = _vector_schema(VISION_FEATURE)
    return schema


def _sclera_force_schema() -> dict[str, Any]:
    return {"title": "sherlearn.ScleraForce", "type": "object", "properties": {
        **_TICK_FIELDS,
        "fx_mN": {"type": ["number", "null"], "description": "F_x in the tool frame [mN]"},
        "fy_mN": {"type": ["number", "null"], "description": "F_y in the tool frame [mN]"},
        "norm_mN": {"type": ["number", "null"], "description": "|F_s| [mN]"}}}


def _joint_schema() -> dict[str, Any]:
    vec10 = {"type": "array", "items": _NUM, "minItems": 10, "maxItems": 10}
    return {"title": "sherlearn.JointState", "type": "object", "properties": {
        **_TICK_FIELDS, "name": {"type": "array", "items": {"type": "string"}},
        "position": {**vec10, "description": "[m, m, m, rad, rad] per arm"},
        "velocity": {**vec10, "description": "measured [m/s, rad/s]"},
        "applied_velocity": {**vec10, "description": "sent by the safety layer [m/s, rad/s]"}}}


def _action_schema() -> dict[str, Any]:
    return {"title": "sherlearn.Action", "type": "object", "description": ACTION_FEATURE.doc,
            "properties": {**_TICK_FIELDS, **{n: _NUM for n in ACTION_FEATURE.names}}}


def _episode_schema() -> dict[str, Any]:
    return {"title": "sherlearn.EpisodeEvent", "type": "object", "properties": {
        "attempt": {"type": "integer"},
        "event": {"type": "string", "enum": ["start", "saved", "discarded"]},
        "episode_index": {"type": ["integer", "null"]},
        "task": {"type": "string"}, "condition": {"type": "object"},
        "ticks": {"type": "integer"}, "reason": {"type": "string"}},
        "required": ["attempt", "event"]}


def _session_schema() -> dict[str, Any]:
    return {"title": "sherlearn.Session", "type": "object", "properties": {
        "format": {"type": "string"}, "control_rate_hz": {"type": "number"},
        "dataset_fps": {"type": "integer"}, "repo_id": {"type": "string"},
        "robot_type": {"type": "string"}, "features": {"type": "object"},
        "started_unix_s": {"type": "number"}}, "required": ["format", "control_rate_hz"]}
