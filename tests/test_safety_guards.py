"""The guards are a certificate: for every plant of the stated set, what the QP lets through
keeps the true sclera force under 120 mN one tick later, the tip off the retina and in its port.

The plant here is the model of sherlearn.safety.guards drawn at random over PlantSet, with the
FBG errors and the model error at adversarial values inside their bounds; the tests drive the
real safety layer (ArmSafety, compiled kernel, daqp) and check the plant's next state.
"""

from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.safety import ArmSafety, Fault, SafetyConfig, SafetyMode
from sherlearn.safety.guards import GuardConfig, PlantSet, polygon_normals
from sherlearn.safety.qp import port_map

DT = 0.01
ROBOT = ROBOTS["right"]
KIN = SherKinematics.from_params(ROBOT)
LIMIT = 0.120
PLANT = PlantSet()


@dataclass
class Reading:
    q: np.ndarray
    sclera_force: np.ndarray
    insertion_depth: float
    force_stamp_s: float
    joint_stamp_s: float
    tip_pose: np.ndarray
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def tip_stamp_s(self) -> float:  # the tip force comes with the sclera force's FBG update
        return self.force_stamp_s


def unit(draw, n: int) -> np.ndarray:
    v = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(n)])
    norm = np.linalg.norm(v)
    return v / norm if norm > 1e-6 else np.eye(n)[0]


def bounded(draw, bound: float, n: int = 2) -> np.ndarray:
    """A vector of norm <= bound, often at the bound (the adversarial case)."""
    scale = draw(st.one_of(st.just(1.0), st.floats(0.0, 1.0)))
    return bound * scale * unit(draw, n)


@st.composite
def plants_and_states(draw):
    k = draw(st.floats(*PLANT.port_stiffness_npm))  # a nonlinear port: any slope in the range
    c = draw(st.floats(0.0, PLANT.port_damping_max_nspm))
    bias = bounded(draw, PLANT.fbg_bias_max_n)
    noise0, noise1 = bounded(draw, PLANT.fbg_noise_max_n), bounded(draw, PLANT.fbg_noise_max_n)
    model = bounded(draw, PLANT.model_error_n)
    frac = np.array([draw(st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 1.0, 0.0])))
                     for _ in range(5)])
    q = frac * ROBOT.q_soft_max
    depth = draw(st.floats(0.003, 0.025))
    # a true force anywhere in the invariant polygon (apothem X), up to its vertices
    x = GuardConfig().invariant_apothem_n
    ang = draw(st.floats(-np.pi, np.pi))
    rmax = x / max(np.max(polygon_normals() @ np.array([np.cos(ang), np.sin(ang)])), 1e-9)
    scale = draw(st.one_of(st.floats(0.9, 1.0), st.just(1.0), st.floats(0.0, 1.0)))
    force = scale * rmax * np.array([np.cos(ang), np.sin(ang)])
    # last two port velocities, within the acceleration box of each other
    v_prev = bounded(draw, 0.01)
    v_prev2 = v_prev + bounded(draw, GuardConfig().port_accel_mps2 * DT)
    dist_rate = bounded(draw, 2.0)  # N/s from the eye and the other arm
    twist = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(6)]) * np.r_[
        ROBOT.qd_max[:3], [ROBOT.revolute_speed_radps] * 3] * draw(st.sampled_from([0.3, 1, 3]))
    return k, c, bias, noise0, noise1, model, q, depth, force, v_prev, v_prev2, dist_rate, twist


def _far_from_retina(q: np.ndarray) -> GuardConfig:
    """An eye registered so that the tip sits 3 mm from its centre (the retina guard idle)."""
    tip = KIN.forward(q)
    centre = tip[:3, 3] - 0.003 * tip[:3, 2]
    return GuardConfig(eye_center_base_m=tuple(float(x) for x in centre))


@settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))
@given(plants_and_states(), st.sampled_from(["relax", "relax", "stop"]))
def test_sclera_force_one_tick_later_is_under_the_limit_for_every_plant(case, on_infeasible) -> None:
    (k, c, bias, noise0, noise1, model, q, depth, force, v_prev, v_prev2, dist_rate,
     twist) = case
    arm = ArmSafety(ROBOT, SafetyConfig(mode=SafetyMode.BARRIER, guards=_far_from_retina(q),
                                        on_infeasible=on_infeasible), DT)
    # the plant's last tick, as the FBG saw it
    step_true = k * DT * v_prev + c * (v_prev - v_prev2) + dist_rate * DT
    prev_read = force - step_true + bias + noise0
    arm._prev_force = (float(prev_read[0]), float(prev_read[1]), 0.0)
    arm._rates = (float(v_prev[0]), float(v_prev[1]), float(v_prev2[0]), float(v_prev2[1]))
    reading = Reading(q, force + bias + noise1, depth, DT, DT, KIN.forward(q))
    qd, rep = arm.step(twist, reading, DT)
    if rep.fault is Fault.OK:
        v = port_map(depth) @ (KIN.body_jacobian(q) @ qd)
        nxt = force + k * DT * v + c * (v - v_prev) + dist_rate * DT + model
        assert np.linalg.norm(nxt) <= LIMIT + 1e-9
        # and it stays in the invariant polygon: the guarantee holds again at the next tick
        assert np.all(polygon_normals() @ nxt <= GuardConfig().invariant_apothem_n + 1e-9)
    elif rep.fault is Fault.GUARDS_RELAXED:
        assert on_infeasible == "relax"
        # no motion certifies the tick: the least-violating one, joint limits still hard
        assert np.all(np.abs(qd) <= ROBOT.qd_max + 1e-9)
        q_next = q + qd * DT
        assert np.all(q_next <= ROBOT.q_soft_max + 1e-9)
        assert np.all(q_next >= ROBOT.q_soft_min - 1e-9)
    else:  # joint bounds crossed, or infeasible guards with on_infeasible="stop"
        assert rep.fault is Fault.INFEASIBLE and np.all(qd == 0.0)


@st.composite
def tips_near_the_retina(draw):
    frac = np.array([draw(st.floats(-0.9, 0.9)) for _ in range(5)])
    q = frac * ROBOT.q_soft_max
    cfg0 = GuardConfig()
    rho = draw(st.floats(cfg0.safe_radius_m - 0.002, cfg0.safe_radius_m))
    u = unit(draw, 3)
    twist = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(6)]) * np.r_[
        ROBOT.qd_max[:3], [ROBOT.revolute_speed_radps] * 3] * draw(st.sampled_from([1, 3]))
    depth = draw(st.floats(0.0, 0.026))
    retract = draw(st.booleans())
    return q, rho, u, twist, depth, retract


@settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck))
@given(tips_near_the_retina())
def test_tip_stays_off_the_retina_and_in_its_port(case) -> None:
    q, rho, u, twist, depth, retract = case
    tip = KIN.forward(q)[:3, 3]
    cfg = GuardConfig(eye_center_base_m=tuple(float(x) for x in tip - rho * u))
    arm = ArmSafety(ROBOT, SafetyConfig(mode=SafetyMode.BARRIER, guards=cfg), DT)
    arm.retracting = retract
    qd, rep = arm.step(twist, Reading(q, np.zeros(2), depth, 0.0, 0.0, KIN.forward(q)), 0.0)
    if rep.fault is not Fault.OK:
        return
    centre = np.asarray(cfg.eye_center_base_m)
    rho_next = np.linalg.norm(KIN.forward(q + qd * DT)[:3, 3] - centre)
    # linearised over one tick: second-order terms of the arc, well inside the 0.1 mm margin
    assert rho_next <= max(rho, cfg.safe_radius_m) + 2e-5
    # the tip's speed near the retina: an unseen contact stays under the tip-force limit
    if rho > cfg.safe_radius_m - cfg.near_zone_m:
        v_tip = KIN.body_jacobian(q)[:3] @ qd
        assert np.linalg.norm(v_tip) <= cfg.near_speed_mps(DT) + 1e-9
    d_next = depth + DT * (KIN.body_jacobian(q)[2] @ qd)
    lo, hi = cfg.depth_limits_m
    # daqp's primal tolerance is 1e-9 in the row's units (here metres: 1 nm)
    assert d_next <= max(depth, hi) + 1e-9
    if not retract:
        assert d_next >= min(depth, lo) - 1e-9


@settings(max_examples=1000, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.floats(0.0025, 0.02), st.floats(50.0, 200.0), st.builds(np.zeros, st.just(5)))
def test_tip_force_after_a_tick_stays_under_the_limit(force_mag, kc, q) -> None:
    """A contact of any stiffness in the range: pushing on is refused, the force stays under
    7.5 mN, or the tool backs off when it is over."""
    cfg = _far_from_retina(q)
    arm = ArmSafety(ROBOT, SafetyConfig(mode=SafetyMode.BARRIER, guards=cfg), DT)
    n = np.array([0.3, -0.2, -0.93])
    n /= np.linalg.norm(n)  # the force on the tool, out of the contact
    twist = np.r_[-n * ROBOT.prismatic_speed_mps, 0.0, 0.0, 0.0]  # push straight in
    rd = Reading(q, np.zeros(2), 0.012, 0.0, 0.0, KIN.forward(q), tip_force=force_mag * n)
    qd, rep = arm.step(twist, rd, 0.0)
    assert rep.fault in (Fault.OK, Fault.GUARDS_RELAXED)
    v = KIN.body_jacobian(q)[:3] @ qd
    nxt = force_mag + kc * DT * float(-n @ v)
    if rep.fault is Fault.OK:
        assert nxt <= max(cfg.tip_force_limit_n, force_mag) + 1e-12
        if force_mag <= cfg.tip_cut_n:
            assert nxt <= cfg.tip_force_limit_n
        assert "tip_force" in rep.guard_names


def test_an_old_tip_force_is_no_tip_force() -> None:
    """A contact reading older than the stale bound is not trusted: the speed cap holds even
    far from the retina, and the tip-force rows (which need the reading) are not built."""
    q = np.zeros(5)
    arm = ArmSafety(ROBOT, SafetyConfig(mode=SafetyMode.BARRIER, guards=_far_from_retina(q)), DT)

    class Old(Reading):
        @property
        def tip_stamp_s(self) -> float:
            return -1.0

    fast = np.r_[0.012, 0.0, 0.0, 0.0, 0.0, 0.0]
    qd, rep = arm.step(fast, Old(q, np.zeros(2), 0.012, 0.0, 0.0, KIN.forward(q)), 0.0)
    assert rep.fault is Fault.OK and "near_retina_speed" in rep.guard_names
    assert np.linalg.norm(KIN.body_jacobian(q)[:3] @ qd) <= GuardConfig().near_speed_mps() + 1e-9
    qd, rep = arm.step(fast, Reading(q, np.zeros(2), 0.012, 0.01, 0.01, KIN.forward(q)), 0.01)
    assert rep.fault is Fault.OK and "near_retina_speed" not in rep.guard_names  # fresh: no cap


@pytest.mark.parametrize("big", [1e30, 1e308, 5.0])
def test_out_of_range_finite_command_is_a_bad_command(big) -> None:
    arm = ArmSafety(ROBOT, SafetyConfig(), DT)
    q = np.zeros(5)
    qd, rep = arm.step(np.array([big, 0, 0, 0, 0, 0.0]),
                       Reading(q, np.zeros(2), 0.012, 0.0, 0.0, KIN.forward(q)), 0.0)
    assert rep.fault is Fault.BAD_COMMAND and np.all(qd == 0.0) and "out of range" in rep.message


def test_eye_registration_is_the_scene_at_home() -> None:
    """GuardConfig's eye centre in each base frame is where assets/scene.xml puts the eye."""
    from sherlearn.robot.sim.pair import SimPair

    sim = SimPair()
    centre = sim.data.xpos[sim.eye_body]
    for arm in ("right", "left"):
        assert np.allclose(sim.world_to_base(arm, centre), GuardConfig().eye_center_base_m,
                           atol=1e-6)


@pytest.mark.parametrize("bad", [{"on_infeasible": "pause"}, {"max_command": (0.0, 1.0)}])
def test_bad_safety_config_is_a_clear_error(bad) -> None:
    from sherlearn.errors import ConfigError

    with pytest.raises(ConfigError, match=next(iter(bad))):
        SafetyConfig(**bad)
