"""The ``observation.*`` dict of :mod:`sherlearn.features`, from a backend's readings."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sherlearn.robot.readings import PairObservation, quat_wxyz

F32 = np.float32


def observation_dict(
    obs: PairObservation, target_rel_m: NDArray[np.float64], target_is_pin: float,
    trial_progress: float, handle_wrench: NDArray[np.float32], pedal: NDArray[np.float32],
) -> dict[str, NDArray[np.float32]]:
    """The ``observation.*`` keys of sherlearn.features from both arms' readings and the task
    part of the state (the right arm's target relative to its tip, in its base frame).
    ``observation.environment_state`` is the sclera force again, under the name lerobot's ACT
    and diffusion read as their environment input."""
    r, lf = obs.arms["right"], obs.arms["left"]
    sclera = np.concatenate([r.sclera_force, lf.sclera_force]).astype(F32)
    state = np.concatenate([
        r.q, lf.q, r.tip_pose[:3, 3], lf.tip_pose[:3, 3], r.tip_pose[:3, 2], lf.tip_pose[:3, 2],
        [r.insertion_depth, lf.insertion_depth], target_rel_m, [target_is_pin, trial_progress],
        sclera,  # features.STATE_FORCE_NAMES: the sclera force again, for lerobot's tools
    ])
    pose = np.concatenate([r.tip_pose[:3, 3], quat_wxyz(r.tip_pose[:3, :3]),
                           lf.tip_pose[:3, 3], quat_wxyz(lf.tip_pose[:3, :3])])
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
