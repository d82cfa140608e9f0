"""The mid-level optimizer: matrices built apart from solving; invariants over random inputs."""

from dataclasses import dataclass, field

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.safety import ArmSafety, Fault, SafetyConfig, SafetyMode
from sherlearn.safety.qp import build_joint_qp, joint_bounds, solve_joint_qp

DT = 0.01
ROBOT = ROBOTS["right"]
KIN = SherKinematics.from_params(ROBOT)
LIMIT = 0.110


@dataclass
class Reading:
    q: np.ndarray
    sclera_force: np.ndarray
    insertion_depth: float
    force_stamp_s: float
    joint_stamp_s: float = 0.0
    tip_stamp_s: float = 0.0
    tip_pose: np.ndarray = None  # type: ignore[assignment]
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.tip_pose is None:
            self.tip_pose = KIN.forward(self.q)


def test_matrices_are_the_weighted_least_squares_problem() -> None:
    q = np.array([0.01, -0.02, 0.005, 0.1, -0.2])
    jac = KIN.body_jacobian(q)
    w = np.array([1, 1, 1, 0.02, 0.02, 0.002])
    twist = np.array([0.001, 0.002, -0.001, 0.01, 0.0, 0.0])
    lb, ub = -ROBOT.qd_max, ROBOT.qd_max
    qp = build_joint_qp(jac, twist, w, 1e-8, lb, ub)
    assert np.allclose(qp.P, jac.T @ np.diag(w**2) @ jac + 1e-8 * np.eye(5))
    assert np.allclose(qp.q, -jac.T @ np.diag(w**2) @ twist)
    assert qp.G.shape == (0, 5)
    sol = solve_joint_qp(qp)
    assert sol.status == "ok"
    exact = np.linalg.solve(qp.P, -qp.q)  # no bound active: the damped least-squares optimum
    assert np.all(np.abs(exact) < ub)
    assert np.allclose(sol.qd, exact, rtol=1e-6, atol=1e-9)


def test_joint_bounds_respect_speed_stop_distance_and_one_tick() -> None:
    q_max, q_min = ROBOT.q_soft_max, ROBOT.q_soft_min
    q = q_max - np.array([1e-4, 0.01, 0.0, 1e-3, 0.2])
    lb, ub = joint_bounds(q, q_min, q_max, ROBOT.qd_max, ROBOT.qdd_max, DT)
    room = q_max - q
    assert np.all(ub <= ROBOT.qd_max + 1e-15)
    assert np.all(ub <= np.sqrt(2 * ROBOT.qdd_max * room) + 1e-15)
    assert np.all(q + ub * DT <= q_max + 1e-15)
    assert ub[2] == 0.0  # at the limit: may not move further


joint_frac = st.floats(-1.0, 1.0)
near_limit = st.sampled_from([-1.0, -0.999, 0.999, 1.0, 0.0, 0.5])


@st.composite
def states(draw):
    lim = ROBOT.q_soft_max
    frac = np.array([draw(st.one_of(joint_frac, near_limit)) for _ in range(5)])
    q = frac * lim
    ang = draw(st.floats(-np.pi, np.pi))
    mag = draw(st.floats(0.0, 0.13))
    force = mag * np.array([np.cos(ang), np.sin(ang)])
    depth = draw(st.floats(0.003, 0.025))
    scale = draw(st.sampled_from([0.1, 1.0, 3.0]))
    twist = np.array([draw(st.floats(-1, 1)) for _ in range(6)]) * scale * np.r_[
        ROBOT.qd_max[:3], [ROBOT.revolute_speed_radps] * 3]
    return q, force, depth, twist


@settings(max_examples=10_000, deadline=None, suppress_health_check=list(HealthCheck))
@given(states())
@example((np.array([0.0, 0.0, 0.0, -0.40718107, 0.0]), np.array([-0.1109751, 0.04565662]), 0.003,
          np.array([0.0, 0.01839793, 0.0, 0.30571602, -0.92456543, -0.19634954])))
def test_qp_invariants_over_random_states_and_commands(sample) -> None:
    q, force, depth, twist = sample
    arm = ArmSafety(ROBOT, SafetyConfig(mode=SafetyMode.BARRIER), DT)
    qd, report = arm.step(twist, Reading(q, force, depth, 0.0), 0.0)
    if report.fault not in (Fault.OK, Fault.GUARDS_RELAXED):
        assert report.fault is Fault.INFEASIBLE and np.all(qd == 0.0)
        return
    # joint limits are hard constraints, also when the guards are relaxed
    assert np.all(np.abs(qd) <= ROBOT.qd_max + 1e-9)  # joint speed limits
    q_next = q + qd * DT
    assert np.all(q_next <= ROBOT.q_soft_max + 1e-9) and np.all(q_next >= ROBOT.q_soft_min - 1e-9)
