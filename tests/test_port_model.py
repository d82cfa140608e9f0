"""The surgical plant (``AllParams.surgical()``) behaves as its parameters say, measured in the
MuJoCo sim: the tools move through the safety layer, forces and offsets are read from the
simulation's state (port site against the shaft line, constraint forces, the eye's angle).

- the port's force-displacement curve stiffens as k(d) x (1 + (x / x_s)^2);
- at the same lateral offset the force grows with insertion depth as k(d);
- a fast move sees the viscoelastic branch, which relaxes with its time constant;
- the shaft slides at the friction plateau and sticks at a reversal of insertion;
- the eye's orbit has the literature's static stiffness and ~1 Hz bandwidth (step response);
- v0 (``AllParams()``) stays linear and frictionless (golden frames: test_golden_frames.py).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sherlearn.params import (
    ARMS,
    SURGICAL_ORBIT_DAMPING_NMS_PER_RAD,
    SURGICAL_ORBIT_STIFFNESS_NM_PER_RAD,
    AllParams,
)
from sherlearn.robot.sim.pair import SimPair
from sherlearn.safety import SafetyLayer

DT = 0.01


def drive(sim: SimPair, twist: dict[str, np.ndarray], seconds: float) -> None:
    """Move the tools with body twists through the safety layer in mode "off" (joint QP)."""
    layer = SafetyLayer("off", DT)
    for _ in range(round(seconds / DT)):
        nominal = np.concatenate([twist.get(a, np.zeros(6)) for a in ARMS])
        cmd, _ = layer.tick(nominal, sim.observe().arms, sim.time_s)
        sim.apply(cmd)


def lateral(v_mps: float) -> dict[str, np.ndarray]:
    return {"right": np.array([v_mps, 0, 0, 0, 0, 0])}


def axial(v_mps: float) -> dict[str, np.ndarray]:
    return {"right": np.array([0, 0, v_mps, 0, 0, 0])}


def held_eye(params: AllParams) -> SimPair:
    """A sim whose eye cannot turn: the port alone takes the tool's offset."""
    sim = SimPair(params)
    for name in ("eye_rx", "eye_ry", "eye_rz"):  # a heavy eye: it turns < 1e-4 rad in seconds
        sim.model.dof_armature[sim.model.jnt_dofadr[sim.model.joint(name).id]] = 10.0
    sim.reset()
    return sim


def port_offset(sim: SimPair, arm: str = "right") -> float:
    """Distance from the port site to the shaft line [m], from MuJoCo's kinematics."""
    d, a = sim.data, sim.arms[arm]
    tip = d.site_xpos[a.tip_site]
    axis = d.site_xmat[a.tip_site].reshape(3, 3)[:, 2]
    r = d.site_xpos[a.port_site] - tip
    return float(np.linalg.norm(r - (r @ axis) * axis))


def depth(sim: SimPair, arm: str = "right") -> float:
    """Shaft length inside the eye [m]: tip to port along the shaft, from the kinematics."""
    d, a = sim.data, sim.arms[arm]
    axis = d.site_xmat[a.tip_site].reshape(3, 3)[:, 2]
    return float((d.site_xpos[a.tip_site] - d.site_xpos[a.port_site]) @ axis)


def static_force(sim: SimPair, offset_m: float, settle_s: float = 2.0) -> tuple[float, float]:
    """Move laterally to ``offset_m`` (slowly), wait ``settle_s`` (>> the relaxation time);
    return (measured offset, |true sclera force|)."""
    x0 = port_offset(sim)
    v = 0.002
    drive(sim, lateral(v), (offset_m - x0) / v)
    drive(sim, {}, settle_s)
    return port_offset(sim), float(np.linalg.norm(sim.true_sclera_force("right")))


@pytest.fixture(scope="module")
def surgical() -> AllParams:
    return AllParams.surgical()


def test_v0_is_the_linear_frictionless_port() -> None:
    p = AllParams()
    assert p.port.model == "linear"
    sim = SimPair(p)
    ins = sim.model.joint("right/insertion").id
    assert sim.model.dof_frictionloss[sim.model.jnt_dofadr[ins]] == 0.0
    assert sim.model.jnt_stiffness[sim.model.joint("right/port_x").id] == 100.0
    assert sim.model.jnt_stiffness[sim.model.joint("eye_rx").id] == 0.014


def test_force_displacement_stiffens_as_the_formula_says(surgical: AllParams) -> None:
    sim = held_eye(surgical)
    port, d = surgical.port, depth(sim)
    curve = [static_force(sim, x) for x in (0.0005, 0.001, 0.0015, 0.002)]
    secant = [f / x for x, f in curve]
    for (x, f), k in zip(curve, secant, strict=True):
        assert f == pytest.approx(port.static_force_n(x, d), rel=0.04)
        assert k == pytest.approx(port.stiffness_npm(d) * (1 + (x / port.stiffening_length_m) ** 2),
                                  rel=0.04)
    assert all(b > a for a, b in zip(secant, secant[1:], strict=False))
    xs = port.stiffening_length_m
    ratio = (1 + (curve[-1][0] / xs) ** 2) / (1 + (curve[0][0] / xs) ** 2)
    assert secant[-1] / secant[0] == pytest.approx(ratio, rel=0.03) and ratio > 2
    # v0: the secant stiffness is constant
    v0 = held_eye(AllParams())
    k0 = [f / x for x, f in (static_force(v0, x, 0.5) for x in (0.0005, 0.002))]
    assert k0[1] == pytest.approx(k0[0], rel=0.02)


def test_force_at_the_same_offset_grows_with_depth(surgical: AllParams) -> None:
    forces, depths = [], []
    for dz in (-0.008, 0.0, 0.008):  # 4, 12 and 20 mm deep
        sim = held_eye(surgical)
        v = math.copysign(0.005, dz)
        drive(sim, axial(v), abs(dz) / 0.005)
        depths.append(depth(sim))
        x, f = static_force(sim, 0.001)
        forces.append(f / x * 0.001)  # at exactly 1 mm
    assert depths == pytest.approx([0.004, 0.012, 0.020], abs=3e-4)
    assert forces[0] < forces[1] < forces[2]
    for d, f in zip(depths, forces, strict=True):
        assert f == pytest.approx(surgical.port.static_force_n(0.001, d), rel=0.05)
    assert forces[2] / forces[0] == pytest.approx(168.0 / 40.0, rel=0.08)


def test_rate_dependence_fast_move_relaxes(surgical: AllParams) -> None:
    sim = held_eye(surgical)
    drive(sim, lateral(0.010), 0.1)  # 1 mm at 10 mm/s
    f_fast = float(np.linalg.norm(sim.true_sclera_force("right")))
    trace = []
    for _ in range(200):
        drive(sim, {}, DT)
        trace.append(float(np.linalg.norm(sim.true_sclera_force("right"))))
    f_static = trace[-1]
    assert f_static == pytest.approx(surgical.port.static_force_n(port_offset(sim), depth(sim)),
                                     rel=0.03)
    assert 1.3 < f_fast / f_static < 1.6  # ratio 0.5, less what relaxes during the 0.1 s move
    excess = (np.array(trace) - f_static) / (f_fast - f_static)
    t63 = (np.argmax(excess < math.exp(-1.0)) + 1) * DT
    assert t63 == pytest.approx(surgical.port.relax_tau_s, rel=0.15)
    # slow: the same offset at 1 mm/s carries much less extra force than at 10 mm/s
    slow = held_eye(surgical)
    drive(slow, lateral(0.001), 1.0)
    f_slow = float(np.linalg.norm(slow.true_sclera_force("right")))
    assert f_static < f_slow < f_static + 0.4 * (f_fast - f_static)


def _friction_force(sim: SimPair) -> float:
    """Axial friction the shaft feels [N]: the generalized force on the insertion slide."""
    m = sim.model
    return float(sim.data.qfrc_applied[m.jnt_dofadr[m.joint("right/insertion").id]])


def test_shaft_friction_plateau_and_stick_at_reversal(surgical: AllParams) -> None:
    sim = SimPair(surgical)
    fric, ins, lat = [], [], []
    for v in (0.001, -0.001):  # 1 mm in, then 1 mm out, at 1 mm/s
        for _ in range(100):
            drive(sim, axial(v), DT)
            fric.append(_friction_force(sim))
            ins.append(depth(sim))
            lat.append(sim.true_sclera_force("right").copy())
    f0, z0 = surgical.port.shaft_friction_n, surgical.port.presliding_m
    fric_a, ins_a, lat_a = np.array(fric), np.array(ins), np.array(lat)
    # plateau: while sliding either way the friction is the Coulomb level, opposite the motion
    assert np.allclose(fric_a[60:100], -f0, rtol=0.02)
    assert np.allclose(fric_a[160:200], f0, rtol=0.02)
    assert ins_a[99] - ins_a[0] == pytest.approx(0.001, rel=0.05)
    # stick: after the reversal the friction swings across elastically (presliding) over a
    # travel of a few z0, not at once (Coulomb) and not over the whole stroke (viscous)
    swing = np.flatnonzero(np.abs(fric_a[100:] - f0) > 0.05 * f0)[-1] + 1
    travel = ins_a[99] - ins_a[100 + swing]
    assert 1.5 * z0 < travel < 5 * z0
    k_stick = np.polyfit(ins_a[101:104], fric_a[101:104], 1)[0]  # slope right after reversal
    assert -k_stick == pytest.approx(2 * f0 / z0, rel=0.3)  # Dahl: 2 F_c / z0 from -F_c
    # what the FBG sees: the friction's component across the shaft turns the eye, a lateral
    # force of a few mN that reverses with the friction
    assert 1e-3 < np.linalg.norm(lat_a[90]) < 10e-3
    assert float(lat_a[90] @ lat_a[190]) < 0
    # v0: the shaft slides freely
    v0 = SimPair()
    drive(v0, axial(0.001), 0.3)
    assert _friction_force(v0) == 0.0


def test_shaft_friction_rises_towards_static_at_a_smooth_reversal(surgical: AllParams) -> None:
    """A sinusoidal insertion (+-1 mm, 4 s): the friction is F_c mid-stroke (1.6 mm/s) and
    rises towards F_s as the shaft slows to the turning point (Stribeck), then sticks across."""
    sim = SimPair(surgical)
    w = 2 * math.pi / 4.0
    fric = []
    for i in range(400):
        drive(sim, axial(0.001 * w * math.cos(w * i * DT)), DT)
        fric.append(_friction_force(sim))
    f = np.abs(np.array(fric))
    fc, fs = surgical.port.shaft_friction_n, surgical.port.static_friction_n
    assert f[200] == pytest.approx(fc, rel=0.02)  # mid-stroke, full speed
    assert 1.1 * fc < f[95:105].max() <= fs  # slowing into the turning point at t = 1 s
    assert f[120:130].min() < 0.2 * fc  # then the stick: the friction swings through zero


def _eye_alone(params: AllParams) -> SimPair:
    sim = SimPair(params)
    sim.model.eq_active0[:] = 0  # free the eye from both ports
    sim.reset()
    sim.data.eq_active[:] = 0
    return sim


@pytest.mark.parametrize("plant", ["v0", "surgical"])
def test_orbit_static_stiffness_and_time_constant(plant: str) -> None:
    params = AllParams.surgical() if plant == "surgical" else AllParams()
    k_want, b_want = ((SURGICAL_ORBIT_STIFFNESS_NM_PER_RAD, SURGICAL_ORBIT_DAMPING_NMS_PER_RAD)
                      if plant == "surgical" else (0.014, 4e-4))
    sim = _eye_alone(params)
    m, d = sim.model, sim.data
    dof = m.jnt_dofadr[m.joint("eye_ry").id]
    qadr = m.jnt_qposadr[m.joint("eye_ry").id]
    torque = 1e-4  # N m: ~8 mN at the eye's 12 mm radius
    d.qfrc_applied[dof] = torque
    angles = []
    for _ in range(2000):  # 2 s at 1 kHz
        mujoco.mj_step(m, d)
        angles.append(float(d.qpos[qadr]))
    theta = np.array(angles)
    k = torque / theta[-1]
    t63 = (np.argmax(theta > (1 - math.exp(-1.0)) * theta[-1]) + 1) * m.opt.timestep
    assert k == pytest.approx(k_want, rel=0.02)
    assert t63 == pytest.approx(b_want / k_want, rel=0.1)
    if plant == "surgical":
        # Simonsz 1986: 0.52-1.26 g/deg at the globe's 12 mm radius; Robinson 1964: ~1 Hz
        g_per_deg = k / 0.012 / 9.80665e-3 / math.degrees(1.0)
        assert 0.52 <= g_per_deg <= 1.26
        assert 1.0 / (2 * math.pi * t63) == pytest.approx(1.0, rel=0.1)


def test_fused_substeps_are_bit_identical_to_the_python_loop(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """sherlearn.robot.sim.substeps runs a tick's port forces and mj_steps in one compiled call;
    the same v1 episode with the Python loop gives the very same states, readings and forces."""
    from sherlearn.env.factory import make_env
    from sherlearn.robot.sim import substeps

    assert substeps.fused_substeps() is not None, "libmujoco not found beside the bindings"

    def run() -> list[np.ndarray]:
        env = make_env(version="v1", vision=False) if _has_vision() else make_env(version="v1")
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(150):
            act = np.clip(rng.normal(0.0, 1e-3, 12), -2e-3, 2e-3).astype(np.float32)
            obs, *_ = env.step(act)
            sim = env.unwrapped.sim
            out.append(np.concatenate([sim.data.qpos, sim.data.qvel,
                                       obs["observation.sclera_force"]]))
        env.close()
        return out

    fused = run()
    monkeypatch.setattr(substeps, "fused_substeps", lambda: None)
    plain = run()
    assert all(np.array_equal(a, b) for a, b in zip(fused, plain, strict=True))


def _has_vision() -> bool:
    from sherlearn.env.factory import EnvConfig

    return "vision" in EnvConfig.__dataclass_fields__
