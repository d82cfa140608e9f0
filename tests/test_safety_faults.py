"""Faults stop the arm (zero joint velocity), are reported, and the loop keeps running."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.safety import ArmSafety, Fault, SafetyConfig, SafetyLayer

DT = 0.01
KIN = SherKinematics.from_params(ROBOTS["right"])


@dataclass
class Reading:
    q: np.ndarray
    sclera_force: np.ndarray
    insertion_depth: float = 0.012
    force_stamp_s: float = 0.0
    joint_stamp_s: float = 0.0
    tip_stamp_s: float = 0.0
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_pose: np.ndarray = field(default_factory=lambda: KIN.forward(np.zeros(5)))


def arm(**kw) -> ArmSafety:
    return ArmSafety(ROBOTS["right"], SafetyConfig(**kw), DT)


GOOD = np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0, 0, 0, 0]), np.full(6, np.inf),
                                 np.zeros(5), np.zeros((2, 3))])
def test_bad_command_stops_the_arm(bad) -> None:
    qd, rep = arm().step(bad, Reading(np.zeros(5), np.zeros(2)), 0.0)
    assert rep.fault is Fault.BAD_COMMAND and np.all(qd == 0.0)


def test_stale_force_reading_stops_until_fresh() -> None:
    a = arm(stale_after_s=0.05)
    qd, rep = a.step(GOOD, Reading(np.zeros(5), np.zeros(2), force_stamp_s=0.0), 0.051)
    assert rep.fault is Fault.STALE_FORCE and np.all(qd == 0.0) and "ms old" in rep.message
    qd, rep = a.step(GOOD, Reading(np.zeros(5), np.zeros(2), force_stamp_s=0.05,
                                   joint_stamp_s=0.05), 0.06)
    assert rep.fault is Fault.OK and np.any(qd != 0.0)


@pytest.mark.parametrize("joint_stamp", [0.0, -np.inf, np.nan])
def test_stale_joint_reading_stops_the_arm(joint_stamp) -> None:
    """Fresh forces do not vouch for old joints: each reading has its own age."""
    a = arm(stale_after_s=0.05)
    qd, rep = a.step(GOOD, Reading(np.zeros(5), np.zeros(2), force_stamp_s=0.12,
                                   joint_stamp_s=joint_stamp), 0.12)
    assert rep.fault is Fault.STALE_FORCE and np.all(qd == 0.0) and "joint reading" in rep.message


@pytest.mark.parametrize("reading", [None, Reading(np.zeros(5), np.array([np.nan, 0.0])),
                                     Reading(np.zeros(5), np.zeros(3))])
def test_missing_force_reading_stops_the_arm(reading) -> None:
    qd, rep = arm().step(GOOD, reading, 0.0)
    assert rep.fault is Fault.STALE_FORCE and np.all(qd == 0.0)


def test_solver_failure_stops_the_arm() -> None:
    qd, rep = arm(solver="no_such_solver").step(GOOD, Reading(np.zeros(5), np.zeros(2)), 0.0)
    assert rep.fault is Fault.SOLVER_FAILURE and np.all(qd == 0.0)


def test_infeasible_problem_stops_the_arm() -> None:
    q = ROBOTS["right"].q_soft_max.copy()
    q[0] += 0.01  # 10 mm past the limit: cannot get back inside within one tick
    qd, rep = arm().step(GOOD, Reading(q, np.zeros(2)), 0.0)
    assert rep.fault is Fault.INFEASIBLE and np.all(qd == 0.0)


def test_one_arm_fault_leaves_the_other_arm_running() -> None:
    layer = SafetyLayer("barrier", DT)
    readings = {"right": Reading(np.zeros(5), np.zeros(2)), "left": None}
    cmd, rep = layer.tick(np.concatenate([GOOD, GOOD]), readings, 0.0)
    assert rep.left.fault is Fault.STALE_FORCE and np.all(cmd.joint_velocity["left"] == 0)
    assert rep.right.fault is Fault.OK and np.any(cmd.joint_velocity["right"] != 0)
    cmd, rep = layer.tick(np.zeros(11), readings, 0.01)  # wrong shape: both stop, no raise
    assert rep.right.fault is Fault.BAD_COMMAND and rep.left.fault is Fault.BAD_COMMAND


def test_every_tick_reports_what_it_decided() -> None:
    a = arm()
    qd, rep = a.step(GOOD, Reading(np.zeros(5), np.array([0.105, -0.02])), 0.0)
    assert rep.afc_active == (True, False)
    assert rep.desired_force_n[0] == pytest.approx(0.100)
    assert rep.compliance_m_per_n.shape == (2,)
    assert rep.qp_status == "ok" and rep.barrier_active in (True, False)
    assert rep.correction > 0.0 and np.allclose(rep.joint_velocity, qd)
