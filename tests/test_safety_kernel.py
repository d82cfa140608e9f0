"""The compiled arithmetic (sherlearn.safety.kernel) is the readable definition, to round-off."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.safety import kernel
from sherlearn.safety.guards import GuardConfig, GuardInput, guard_rows, redundant
from sherlearn.safety.qp import build_joint_qp, joint_bounds, solve_joint_qp

DT = 0.01
WEIGHTS = np.array([1.0, 1.0, 1.0, 0.02, 0.02, 0.002])
CFG = GuardConfig()


def _rot(a: float, b: float, c: float) -> np.ndarray:
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rx = np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return rz @ ry @ rx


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
    if draw(st.booleans()):
        twist[:3] = 0.0  # the speed box's cube without a direction
    vec = lambda lo, hi, n: np.array([draw(st.floats(lo, hi)) for _ in range(n)])  # noqa: E731
    centre = np.asarray(CFG.eye_center_base_m)
    tip_r = draw(st.floats(0.0, 0.0115))
    u = vec(-1, 1, 3)
    u = u / max(np.linalg.norm(u), 1e-6)
    tip_force = vec(-0.01, 0.01, 3)
    if draw(st.integers(0, 4)) == 0:
        tip_force[:] = np.nan
    g = GuardInput(force, vec(-0.02, 0.02, 2), vec(-0.02, 0.02, 2), vec(-0.02, 0.02, 2),
                   draw(st.floats(0.0, 0.026)), centre + tip_r * u,
                   _rot(*vec(-np.pi, np.pi, 3)), tip_force, draw(st.booleans()))
    return robot, q, twist, g, draw(st.booleans())


def _run_kernel(robot, q, twist, g, guards_on):
    kin = SherKinematics.from_params(robot)
    b = kernel.Buffers()
    b.limits[:] = (robot.q_soft_min, robot.q_soft_max, robot.qd_max, robot.qdd_max)
    b.set_guards(CFG, DT, guards_on)
    s = b.scalars
    s[kernel.S_DT], s[kernel.S_DEPTH], s[kernel.S_RETRACT] = DT, g.depth_m, float(g.retracting)
    s[kernel.S_LENGTH], s[kernel.S_PITCH_OFFSET] = kin.tool_length, kin.pitch_offset
    s[kernel.S_DAMPING] = 1e-8
    st_ = b.state
    st_[kernel.G_STEP:kernel.G_STEP + 2] = g.force_step_n
    st_[kernel.G_RATE:kernel.G_RATE + 2] = g.port_rate
    st_[kernel.G_RATE_PREV:kernel.G_RATE_PREV + 2] = g.port_rate_prev
    st_[kernel.G_TIP_POS:kernel.G_TIP_POS + 3] = g.tip_pos_m
    st_[kernel.G_TIP_ROT:kernel.G_TIP_ROT + 9] = g.tip_rot.ravel()
    st_[kernel.G_TIP_FORCE:kernel.G_TIP_FORCE + 3] = g.tip_force_n
    rows = kernel.prepare(q, g.force_n, twist, WEIGHTS, b.limits, s, b.state, b.jac, b.P, b.c,
                          b.G, b.upper, b.lower, b.groups)
    return kin, b, rows


@settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck))
@given(cases())
def test_prepare_is_the_definition(case) -> None:
    robot, q, twist, g, guards_on = case
    kin, b, rows = _run_kernel(*case)
    jac = kin.body_jacobian(q)  # the PoE form, Eq. (4)
    assert np.allclose(b.jac, jac, atol=1e-12)
    lb, ub = joint_bounds(q, robot.q_soft_min, robot.q_soft_max, robot.qd_max, robot.qdd_max, DT)
    assert np.array_equal(b.lower[:5], lb) and np.array_equal(b.upper[:5], ub)
    if rows < 0:  # crossed joint bounds
        assert (lb > ub + 1e-12).any()
        return
    G, h, groups = guard_rows(jac, g, CFG, DT, twist)
    keep = ~redundant(G, h, lb, ub)
    G, h, groups = G[keep], h[keep], groups[keep]
    if not guards_on:
        G, h, groups = G[:0], h[:0], groups[:0]
    assert rows == G.shape[0]
    assert np.array_equal(b.groups[:rows], groups)
    assert np.allclose(b.G[:rows], G, rtol=1e-11, atol=1e-13)
    assert np.allclose(b.upper[5 : 5 + rows], h, rtol=1e-11, atol=1e-13)
    assert np.all(b.lower[5:] == kernel.NO_LOWER)
    qp = build_joint_qp(jac, twist, WEIGHTS, 1e-8, lb, ub, (G, h))
    assert np.allclose(b.P, qp.P, rtol=1e-12, atol=1e-15)
    assert np.allclose(b.c, qp.q, rtol=1e-12, atol=1e-15)


@settings(max_examples=500, deadline=None, suppress_health_check=list(HealthCheck))
@given(cases())
def test_finish_clips_and_measures_like_the_definition(case) -> None:
    robot, q, twist, g, guards_on = case
    kin, b, rows = _run_kernel(*case)
    if rows < 0:
        return
    jac = kin.body_jacobian(q)
    qp = build_joint_qp(jac, twist, WEIGHTS, 1e-8, b.lower[:5].copy(), b.upper[:5].copy(),
                        (b.G[:rows].copy(), b.upper[5 : 5 + rows].copy()))
    res = solve_joint_qp(qp)
    if res.qd is None:
        return
    x = res.qd + 1e-3  # off the solution on purpose, so that clipping has work to do
    depth = g.depth_m
    qd, applied, rx, ry, guards, corr = kernel.finish(x, b.jac, b.P, b.G, b.upper, b.lower,
                                                      rows, b.groups, WEIGHTS, twist, depth,
                                                      True)
    expect = np.minimum(np.maximum(x, qp.lb), qp.ub)
    assert np.array_equal(qd, expect)
    assert np.allclose(applied, jac @ expect, atol=1e-14)
    assert np.isclose(rx, applied[0] - depth * applied[4]) and np.isclose(ry, applied[1] + depth * applied[3])
    active = qp.G @ expect >= qp.h - 1e-9
    want = 0
    for grp in b.groups[:rows][active]:
        want |= 1 << int(grp)
    assert guards == want
    jw = jac * WEIGHTS[:, None]
    free = np.linalg.solve(qp.P, jw.T @ (WEIGHTS * twist))
    err = WEIGHTS * (jac @ (expect - free))
    assert np.isclose(corr, np.sqrt(err @ err), rtol=1e-9, atol=1e-12)
