"""PoE kinematics (paper Eq. 1-5) against finite differences and MuJoCo's own Jacobian."""

import mujoco
import numpy as np
import pytest

from sherlearn.kinematics import SherKinematics, adjoint, adjoint_inv, hat, twist_exp
from sherlearn.params import ARMS, ROBOTS
from sherlearn.robot.sim.pair import SimPair

TOL_JAC_FD = 1e-6  # central differences, h = 1e-6: truncation ~h^2, rounding ~1e-10/h
TOL_MJ = 1e-9  # same model, same geometry: only float rounding of the MJCF angles


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    lim = ROBOTS["right"].q_max
    return rng.uniform(-lim, lim, size=(n, 5))


def vee(xi_hat: np.ndarray) -> np.ndarray:
    return np.array([xi_hat[0, 3], xi_hat[1, 3], xi_hat[2, 3],
                     xi_hat[2, 1], xi_hat[0, 2], xi_hat[1, 0]])


@pytest.fixture(scope="module")
def sim() -> SimPair:
    return SimPair()


def test_adjoint_inverse_and_twist_exp_identities() -> None:
    rng = np.random.default_rng(0)
    xi = np.concatenate([rng.normal(size=3), [0.0, 0.0, 1.0]])
    g = twist_exp(xi, 0.7)
    assert np.allclose(adjoint(g) @ adjoint_inv(g), np.eye(6))
    assert np.allclose(g[:3, :3].T @ g[:3, :3], np.eye(3))
    w = rng.normal(size=3)
    x = rng.normal(size=3)
    assert np.allclose(hat(w) @ x, np.cross(w, x))


@pytest.mark.parametrize("arm", ARMS)
def test_body_jacobian_matches_finite_differences(arm: str) -> None:
    kin = SherKinematics.from_params(ROBOTS[arm])
    h = 1e-6
    for q in random_q(np.random.default_rng(1), 50):
        g = kin.forward(q)
        jac = kin.body_jacobian(q)
        for i in range(5):
            dq = np.zeros(5)
            dq[i] = h
            dg = (kin.forward(q + dq) - kin.forward(q - dq)) / (2 * h)
            col = vee(np.linalg.inv(g) @ dg)  # body twist: g^-1 dg/dq_i
            assert np.allclose(col, jac[:, i], atol=TOL_JAC_FD), (i, col, jac[:, i])


@pytest.mark.parametrize("arm", ARMS)
def test_closed_form_jacobian_equals_poe(arm: str) -> None:
    kin = SherKinematics.from_params(ROBOTS[arm])
    for q in random_q(np.random.default_rng(2), 200):
        assert np.allclose(kin.body_jacobian_closed_form(q), kin.body_jacobian(q), atol=1e-12)
        g, jac = kin.forward_and_jacobian(q)
        assert np.allclose(g, kin.forward(q)) and np.allclose(jac, kin.body_jacobian(q))


@pytest.mark.parametrize("arm", ARMS)
def test_poe_matches_mujoco_fk_and_mj_jacsite(sim: SimPair, arm: str) -> None:
    kin = SherKinematics.from_params(ROBOTS[arm])
    m, d = sim.model, sim.data
    a = sim.arms[arm]
    for q in random_q(np.random.default_rng(3), 50):
        d.qpos[a.qadr] = q
        mujoco.mj_forward(m, d)
        rot = d.site_xmat[a.tip_site].reshape(3, 3)
        pos = d.site_xpos[a.tip_site]
        g = kin.forward(q)
        assert np.allclose(a.base_rot.T @ (pos - a.base_pos), g[:3, 3], atol=TOL_MJ)
        assert np.allclose(a.base_rot.T @ rot, g[:3, :3], atol=TOL_MJ)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, a.tip_site)
        jac_mj = np.vstack([rot.T @ jacp[:, a.dadr], rot.T @ jacr[:, a.dadr]])
        assert np.allclose(jac_mj, kin.body_jacobian(q), atol=TOL_MJ)
    sim.reset()


def test_jacobian_is_6x5_without_roll() -> None:
    kin = SherKinematics.from_params(ROBOTS["right"])
    jac = kin.body_jacobian(np.zeros(5))
    assert jac.shape == (6, 5)
    assert np.linalg.matrix_rank(jac) == 5  # a 6-D twist is not always reachable
