"""The compiled arithmetic (sherlearn.safety.kernel) is the readable definition, to round-off."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.safety import kernel
from sherlearn.safety.qp import (
    BarrierInput,
    barrier_rows,
    build_joint_qp,
    joint_bounds,
    solve_joint_qp,
)

DT = 0.01
WEIGHTS = np.array([1.0, 1.0, 1.0, 0.02, 0.02, 0.002])


@st.composite
def cases(draw):
    robot = ROBOTS[draw(st.sampled_from(["right", "left"]))]
    frac = np.array([draw(st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 1.0, 0.0])))
                     for _ in range(5)])
    q = frac * robot.q_soft_max
    ang, mag = draw(st.floats(-np.pi, np.pi)), draw(st.floats(0.0, 0.13))
    force = mag * np.array([np.cos(ang), np.sin(ang)])
    twist = np.array([draw(st.floats(-0.02, 0.02)) for _ in range(3)]
                     + [draw(st.floats(-1.0, 1.0)) for _ in range(3)])
    dist = np.array([draw(st.floats(-2.0, 2.0)), draw(st.floats(-2.0, 2.0))])
    k_hat = draw(st.floats(100.0, 1e4))
    depth = draw(st.floats(0.0, 0.025))
    barrier = draw(st.booleans())
    return robot, q, force, twist, dist, k_hat, depth, barrier


def _run_kernel(robot, q, force, twist, dist, k_hat, depth, barrier):
    kin = SherKinematics.from_params(robot)
    b = kernel.Buffers()
    b.limits[:] = (robot.q_soft_min, robot.q_soft_max, robot.qd_max, robot.qdd_max)
    s = b.scalars
    s[kernel.S_DT], s[kernel.S_K_HAT], s[kernel.S_DEPTH] = DT, k_hat, depth
    s[kernel.S_LIMIT], s[kernel.S_ENGAGE] = 0.11, 0.055
    s[kernel.S_DIST_X], s[kernel.S_DIST_Y] = dist
    s[kernel.S_LENGTH], s[kernel.S_PITCH_OFFSET] = kin.tool_length, kin.pitch_offset
    s[kernel.S_DAMPING], s[kernel.S_BARRIER] = 1e-8, float(barrier)
    rows = kernel.prepare(q, force, twist, WEIGHTS, b.limits, s, b.jac, b.P, b.c, b.G, b.upper,
                          b.lower)
    return kin, b, rows


@settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck))
@given(cases())
def test_prepare_is_the_definition(case) -> None:
    robot, q, force, twist, dist, k_hat, depth, barrier = case
    kin, b, rows = _run_kernel(*case)
    jac = kin.body_jacobian(q)  # the PoE form, Eq. (4)
    assert np.allclose(b.jac, jac, atol=1e-12)
    lb, ub = joint_bounds(q, robot.q_soft_min, robot.q_soft_max, robot.qd_max, robot.qdd_max, DT)
    assert np.array_equal(b.lower[:5], lb) and np.array_equal(b.upper[:5], ub)
    g, h = barrier_rows(jac, BarrierInput(force, dist, k_hat, depth, 0.11, 0.055), DT)
    if not barrier:
        g, h = g[:0], h[:0]
    assert rows == g.shape[0]
    assert np.allclose(b.G[:rows], g, rtol=1e-12, atol=1e-12)
    assert np.allclose(b.upper[5 : 5 + rows], h, rtol=1e-12, atol=1e-14)
    assert np.all(b.lower[5:] == kernel.NO_LOWER)
    qp = build_joint_qp(jac, twist, WEIGHTS, 1e-8, lb, ub, (g, h))
    assert np.allclose(b.P, qp.P, rtol=1e-12, atol=1e-15)
    assert np.allclose(b.c, qp.q, rtol=1e-12, atol=1e-15)


@settings(max_examples=500, deadline=None, suppress_health_check=list(HealthCheck))
@given(cases())
def test_finish_clips_and_measures_like_the_definition(case) -> None:
    robot, q, force, twist, dist, k_hat, depth, barrier = case
    kin, b, rows = _run_kernel(*case)
    jac = kin.body_jacobian(q)
    qp = build_joint_qp(jac, twist, WEIGHTS, 1e-8, b.lower[:5].copy(), b.upper[:5].copy(),
                        (b.G[:rows].copy(), b.upper[5 : 5 + rows].copy()))
    res = solve_joint_qp(qp)
    if res.qd is None:
        return
    x = res.qd + 1e-3  # off the solution on purpose, so that clipping has work to do
    qd, applied, rx, ry, on, corr = kernel.finish(x, b.jac, b.P, b.G, b.upper, b.lower, rows,
                                                   WEIGHTS, twist, depth, True)
    expect = np.minimum(np.maximum(x, qp.lb), qp.ub)
    assert np.array_equal(qd, expect)
    assert np.allclose(applied, jac @ expect, atol=1e-14)
    assert np.isclose(rx, applied[0] - depth * applied[4]) and np.isclose(ry, applied[1] + depth * applied[3])
    assert on == bool(rows and (qp.G @ expect >= qp.h - 1e-9).any())
    jw = jac * WEIGHTS[:, None]
    free = np.linalg.solve(qp.P, jw.T @ (WEIGHTS * twist))
    err = WEIGHTS * (jac @ (expect - free))
    assert np.isclose(corr, np.sqrt(err @ err), rtol=1e-9, atol=1e-12)
