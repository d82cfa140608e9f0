"""lerobot's flat layout of the SHER observation and action, and the bus on which a SHER robot
hands its observation to a SHER teleoperator in the same process.

lerobot's recorder folds the float observation entries into one ``observation.state`` vector;
:func:`flatten` / :func:`unflatten` translate between that and sherlearn's observation dict
(the keys of :mod:`sherlearn.features`), :func:`action_vector` lerobot's action dict into the
nominal twist (12,).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import ACTION_FEATURE, OBSERVATION_FEATURES, SAFETY_FEATURES, Feature

F32 = np.float32
SherObs = dict[str, NDArray[np.float32]]

ACTION_NAMES: tuple[str, ...] = ACTION_FEATURE.names
"""lerobot's action keys: right (vx, vy, vz, wx, wy, wz) then left [m/s, rad/s], body frame."""


def _flat_names(features: tuple[Feature, ...], prefix_strip: str) -> list[tuple[str, str, int]]:
    """(feature key, flat name, index): ``observation.state`` keeps its element names (lerobot's
    recorder strips a ``state.`` prefix), the others are ``<feature>.<element>``; a feature that
    is a copy of another (``observation.environment_state``) is left out: lerobot's recorder
    folds every float into one ``observation.state`` vector, where a copy adds nothing."""
    out = []
    for f in features:
        if f.copy_of is not None:
            continue
        short = f.key.removeprefix(prefix_strip)
        out += [(f.key, n if short == "state" else f"{short}.{n}", i)
                for i, n in enumerate(f.names)]
    return out


_OBS_NAMES = _flat_names(OBSERVATION_FEATURES, "observation.")
_SAFETY_NAMES = _flat_names(SAFETY_FEATURES, "")


def observation_names(with_safety: bool = True) -> tuple[str, ...]:
    """The flat observation keys, in the order of sherlearn.features."""
    names = [n for _, n, _ in _OBS_NAMES]
    if with_safety:
        names += [n for _, n, _ in _SAFETY_NAMES]
    return tuple(names)


def flatten(obs: SherObs, safety: dict[str, NDArray[np.float32]] | None) -> dict[str, float]:
    """sherlearn's observation dict (+ the ``safety.*`` features) -> lerobot's flat floats."""
    out = {name: float(obs[key][i]) for key, name, i in _OBS_NAMES}
    if safety is not None:
        out.update({name: float(safety[key][i]) for key, name, i in _SAFETY_NAMES})
    return out


def action_vector(action: Any) -> NDArray[np.float64]:
    """lerobot's action dict -> the nominal twist (12,). Anything but exactly the 12 names with
    numeric values gives NaN where it is wrong (all NaN for unknown names), which the safety
    layer reports as BAD_COMMAND and brakes that arm on."""
    vec = np.full(12, math.nan)
    if not hasattr(action, "keys") or set(action.keys()) - set(ACTION_NAMES):
        return vec
    for i, name in enumerate(ACTION_NAMES):
        try:
            vec[i] = float(action[name])
        except (KeyError, TypeError, ValueError):
            vec[i] = math.nan
    return vec


# ---------------------------------------------------------------- the observation bus
class ObservationBus:
    """The SHER robots' newest observations in this process, by robot id.

    lerobot builds the robot and the teleoperator apart and hands the teleoperator no
    observation, so the two meet here: :data:`BUS` is the one process-wide instance (the robot
    publishes on ``get_observation`` and forgets on ``disconnect``; nothing else is kept)."""

    def __init__(self) -> None:
        self._latest: dict[str, SherObs] = {}
        self._last_id: str | None = None

    def publish(self, robot_id: str, obs: SherObs) -> None:
        self._latest[robot_id] = obs
        self._last_id = robot_id

    def latest(self, robot_id: str | None = None) -> SherObs:
        key = robot_id if robot_id is not None else self._last_id
        if key is None or key not in self._latest:
            raise ConfigError(
                "this SHER teleoperator acts on the SHER robot's observation: run it with "
                "--robot.type=sher_sim or sher_ros in the same command"
                + (f" (no observation from robot id {robot_id!r}; set --teleop.robot_id to the "
                   "robot's --robot.id)" if robot_id is not None else ""))
        return self._latest[key]

    def forget(self, robot_id: str) -> None:
        self._latest.pop(robot_id, None)
        if self._last_id == robot_id:
            self._last_id = None


BUS = ObservationBus()


def publish_observation(robot_id: str, obs: SherObs) -> None:
    BUS.publish(robot_id, obs)


def latest_observation(robot_id: str | None = None) -> SherObs:
    """The newest observation (sherlearn's dict) of the SHER robot ``robot_id`` in this process
    (default: the one that observed last). Raises ConfigError when there is none."""
    return BUS.latest(robot_id)


def forget_observation(robot_id: str) -> None:
    BUS.forget(robot_id)


def unflatten(flat: dict[str, Any]) -> SherObs:
    """lerobot's flat observation (:func:`flatten`'s keys) -> sherlearn's observation dict."""
    out: SherObs = {f.key: np.zeros(f.dim, dtype=F32) for f in OBSERVATION_FEATURES}
    try:
        for key, name, i in _OBS_NAMES:
            out[key][i] = float(flat[name])
    except KeyError as err:
        raise ConfigError(f"not a SHER robot observation: no {err.args[0]!r}") from None
    for f in OBSERVATION_FEATURES:  # the copies (observation.environment_state)
        if f.copy_of is not None:
            out[f.key] = out[f.copy_of].copy()
    return out
