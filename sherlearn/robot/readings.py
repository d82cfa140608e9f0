"""What a robot backend reports: one arm's reading, both arms' at one instant, and the
quaternion convention every backend shares (SI units)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ArmReading:
    """What one FBG tool and its robot report at one tick (SI units).

    Attributes:
        q: (5,) joint positions [m, m, m, rad, rad].
        qd: (5,) joint velocities.
        tip_pose: (4, 4) tool-tip frame {B} in the robot's base frame {S}.
        sclera_force: (2,) F_x, F_y [N] the tool applies to the sclera, in {B} (FBG reading).
        tip_force: (3,) force on the tool tip [N], in {B} (FBG reading).
        insertion_depth: [m] from the port to the tip along the shaft (FBG estimate).
        force_stamp_s: time of the FBG update the forces come from.
        joint_stamp_s: time the joint positions (and the pose from them) were read, on the
            same clock (the control clock of the backend; a monotonic one on ROS).
        tip_stamp_s: time of the tip-force reading (the FBG update in simulation; its own topic
            on ROS). An old one makes the safety layer treat the tip force as unknown.
    """

    q: Array
    qd: Array
    tip_pose: Array
    sclera_force: Array
    tip_force: Array
    insertion_depth: float
    force_stamp_s: float
    joint_stamp_s: float
    tip_stamp_s: float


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
