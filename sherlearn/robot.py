"""The robot-backend protocol shared by the MuJoCo pair and the real (ROS) pair, and the one
control loop that every caller (environment, record, eval, teleop) uses::

    nominal twist (12,) -> SafetyLayer.tick -> SafeCommand -> backend.apply -> backend.observe

A backend's ``apply`` accepts only a :class:`~sherlearn.safety.SafeCommand`; there is no other
way to move a robot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from sherlearn.safety import PairReport, SafeCommand, SafetyLayer

if TYPE_CHECKING:
    from sherlearn.env.sim import ArmReading

F32 = np.float32


@dataclass(frozen=True)
class PairObservation:
    """Both arms' readings at one instant of the backend's clock."""

    time_s: float
    arms: Mapping[str, ArmReading]


def quat_wxyz(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) rotation -> unit quaternion (w, x, y, z) with w >= 0 (MuJoCo's mju_mat2Quat, then
    one sign convention for every backend); NaN in, NaN out."""
    q = np.empty(4)
    if not math.isfinite(float(rot.sum())):
        q[:] = math.nan
        return q
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).reshape(-1))
    if q[0] < 0.0:
        q *= -1.0
    return q


def quat_to_rot(q_wxyz: NDArray[np.floating]) -> NDArray[np.float64]:
    """Quaternion (w, x, y, z), normalised first -> (3, 3) rotation (MuJoCo's mju_quat2Mat)."""
    q = np.array(q_wxyz, dtype=float)
    n = math.sqrt(float(q @ q)) or 1.0
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, q / n)
    return rot.reshape(3, 3)


def observation_dict(
    obs: PairObservation, target_rel_m: NDArray[np.float64], target_is_pin: float,
    trial_progress: float, handle_wrench: NDArray[np.float32], pedal: NDArray[np.float32],
) -> dict[str, NDArray[np.float32]]:
    """The ``observation.*`` keys of sherlearn.features from both arms' readings and the task
    part of the state (the right arm's target relative to its tip, in its base frame).
    ``observation.environment_state`` is the sclera force again, under the name lerobot's ACT
    and diffusion read as their environment input."""
    r, lf = obs.arms["right"], obs.arms["left"]
    state = np.concatenate([
        r.q, lf.q, r.tip_pose[:3, 3], lf.tip_pose[:3, 3], r.tip_pose[:3, 2], lf.tip_pose[:3, 2],
        [r.insertion_depth, lf.insertion_depth], target_rel_m, [target_is_pin, trial_progress],
    ])
    pose = np.concatenate([r.tip_pose[:3, 3], quat_wxyz(r.tip_pose[:3, :3]),
                           lf.tip_pose[:3, 3], quat_wxyz(lf.tip_pose[:3, :3])])
    sclera = np.concatenate([r.sclera_force, lf.sclera_force]).astype(F32)
    return {
        "observation.state": state.astype(F32),
        "observation.sclera_force": sclera,
        "observation.tip_force": np.concatenate([r.tip_force, lf.tip_force]).astype(F32),
        "observation.joint_velocity": np.concatenate([r.qd, lf.qd]).astype(F32),
        "observation.tip_pose": pose.astype(F32),
        "observation.handle_wrench": handle_wrench.copy(),
        "observation.pedal": pedal.copy(),
        "observation.environment_state": sclera.copy(),  # lerobot's ENV input (features.py)
    }


class RobotBackend(Protocol):
    """What ``record``, ``eval`` and ``teleop`` need of a robot pair."""

    @property
    def control_dt_s(self) -> float: ...

    def observe(self) -> PairObservation: ...

    def apply(self, command: SafeCommand) -> None: ...

    def close(self) -> None: ...


class ControlLoop:
    """observe -> safety -> apply, one tick at a time. Returns what the safety layer decided."""

    def __init__(self, backend: RobotBackend, safety: SafetyLayer) -> None:
        self.backend = backend
        self.safety = safety
        self.observation = backend.observe()

    def reset(self) -> PairObservation:
        self.safety.reset()
        self.observation = self.backend.observe()
        return self.observation

    def tick(self, nominal: NDArray[np.floating]) -> tuple[PairObservation, PairReport]:
        obs = self.observation
        command, report = self.safety.tick(np.asarray(nominal, dtype=float), obs.arms, obs.time_s)
        self.backend.apply(command)
        self.observation = self.backend.observe()
        return self.observation, report
