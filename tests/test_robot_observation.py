"""One observation builder and one quaternion convention for every backend."""

import numpy as np
from scipy.spatial.transform import Rotation

from sherlearn.robot import quat_to_rot, quat_wxyz


def test_quaternions_match_scipy_with_w_non_negative() -> None:
    for rot in Rotation.random(500, random_state=0):
        q = quat_wxyz(rot.as_matrix())
        x, y, z, w = rot.as_quat()  # scipy orders (x, y, z, w)
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        assert q[0] >= 0.0 and np.allclose(q, ref, atol=1e-12)
        assert np.allclose(quat_to_rot(q), rot.as_matrix(), atol=1e-12)


def test_quaternion_of_a_missing_pose_is_nan_not_an_error() -> None:
    assert np.isnan(quat_wxyz(np.full((3, 3), np.nan))).all()
    assert np.allclose(quat_to_rot(np.array([2.0, 0.0, 0.0, 0.0])), np.eye(3))  # normalised
