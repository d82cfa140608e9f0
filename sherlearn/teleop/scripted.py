"""The scripted surgeon: the demonstrator that completes the vessel-following trial.

It acts from the observation alone (the keys of sherlearn.features), as a learned policy must:

- right (dominant) tool: move the tip towards the trial's current target (``target_d*`` of the
  state) at a bounded speed, while pivoting about the port: the shaft point at the port (the
  insertion depth behind the tip, on the shaft) moves so as to null the measured sclera force;
- left tool: hold the tip still and pivot the same way, so the eye is held with a small force;
  optionally re-orient the eye by holding a set sclera force.

Pivoting: with {B} at the tip and z_B along the shaft, the shaft point at depth d moves at
``v_port = v_tip + w x (-d z_B)``, so ``w_y = (v_x - v_port_x) / d``, ``w_x = (v_port_y - v_y) / d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sherlearn.features import state_index
from sherlearn.robot import quat_to_rot

F32 = np.float32
_T = state_index("target_dx")
_DEPTH_R = state_index("right_insertion_depth")
_DEPTH_L = state_index("left_insertion_depth")


def pivot_twist(v_tip_b: NDArray[np.float64], force_b: NDArray[np.floating], depth: float,
                gain: float, force_ref: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Body twist that moves the tip at ``v_tip_b`` and the port point to null the force."""
    f = np.asarray(force_b, dtype=float)
    if force_ref is not None:
        f = f - force_ref
    v_port = -gain * f
    d = max(depth, 0.003)
    wy = (v_tip_b[0] - v_port[0]) / d
    wx = (v_port[1] - v_tip_b[1]) / d
    return np.array([v_tip_b[0], v_tip_b[1], v_tip_b[2], wx, wy, 0.0])


@dataclass
class ScriptedSurgeon:
    """Callable policy: observation dict -> nominal 12-D twist (float32).

    Args:
        speed_mps: tip speed along the path.
        force_gain: port-point velocity per newton of sclera force [m/(s N)].
        eye_push_n: sclera force the left tool holds along its x_B (0: just hold).
    """

    speed_mps: float = 0.002
    force_gain: float = 0.05
    eye_push_n: float = 0.0

    def reset(self) -> None:
        pass

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        state = obs["observation.state"].astype(float)
        force = obs["observation.sclera_force"].astype(float)
        pose = obs["observation.tip_pose"].astype(float)
        rot_r = quat_to_rot(pose[3:7])
        rel_s = state[_T:_T + 3]
        dist = float(np.linalg.norm(rel_s))
        speed = min(self.speed_mps, 4.0 * dist)
        v_s = rel_s / dist * speed if dist > 1e-9 else np.zeros(3)
        v_b = rot_r.T @ v_s
        right = pivot_twist(v_b, force[:2], float(state[_DEPTH_R]), self.force_gain)
        push = np.array([self.eye_push_n, 0.0])
        left = pivot_twist(np.zeros(3), force[2:], float(state[_DEPTH_L]), self.force_gain, push)
        return np.concatenate([right, left]).astype(F32)
