"""The port model behaves as the physics says, and the eye couples the two tools."""

import numpy as np
import pytest

from sherlearn.params import ARMS
from sherlearn.robot.sim.pair import SimPair
from sherlearn.safety import SafetyLayer

DT = 0.01


def drive(sim: SimPair, twist: dict[str, np.ndarray], seconds: float) -> None:
    """Move both tools with body twists through the safety layer in mode "off" (joint QP)."""
    layer = SafetyLayer("off", DT)
    for _ in range(round(seconds / DT)):
        nominal = np.concatenate([twist.get(a, np.zeros(6)) for a in ARMS])
        cmd, report = layer.tick(nominal, sim.observe().arms, sim.time_s)
        assert all(report[a].qp_status == "ok" for a in ARMS)
        sim.apply(cmd)


def settle(sim: SimPair, seconds: float = 0.3) -> None:
    drive(sim, {}, seconds)


def test_lateral_offset_at_port_gives_stiffness_times_distance() -> None:
    sim = SimPair()
    eye = sim.model.body("eye").id
    for name in ("eye_rx", "eye_ry", "eye_rz"):  # hold the eye still: the port spring alone
        j = sim.model.joint(name).id
        sim.model.dof_armature[sim.model.jnt_dofadr[j]] = 10.0
    sim.reset()
    k = sim.params.eye.port_stiffness_npm
    pose0 = sim.reading("right").tip_pose.copy()
    drive(sim, {"right": np.array([0.005, 0, 0, 0, 0, 0])}, 0.1)  # ~0.5 mm along x_B
    settle(sim)
    pose1 = sim.reading("right").tip_pose
    delta_b = pose0[:3, :3].T @ (pose1[:3, 3] - pose0[:3, 3])  # measured by the robot's FK
    assert delta_b[0] == pytest.approx(0.0005, rel=0.15) and abs(delta_b[1]) < 1e-6
    assert np.allclose(pose0[:3, :3], pose1[:3, :3], atol=2e-4)  # a translation (servo stiffness)
    f = sim.true_sclera_force("right")
    assert f[0] == pytest.approx(k * delta_b[0], rel=0.01)  # F = k * lateral offset
    assert abs(f[1]) < 1e-3
    # the FBG reading is the same force with noise and bias of a fraction of a mN
    meas = sim.reading("right").sclera_force
    assert np.allclose(meas, f, atol=3e-3)
    assert abs(sim.truth().eye_rotation_rad) < 1e-4
    assert eye >= 0


def test_pushing_with_left_tool_rotates_eye_and_loads_right_tool() -> None:
    sim = SimPair()
    settle(sim)
    before = sim.true_sclera_force("right").copy()
    assert np.linalg.norm(before) < 2e-3
    drive(sim, {"left": np.array([0.005, 0, 0, 0, 0, 0])}, 0.2)  # 1 mm lateral push, left
    settle(sim)
    left = sim.true_sclera_force("left")
    right = sim.true_sclera_force("right")
    assert np.linalg.norm(left) > 0.03  # the left tool loads its port...
    assert sim.truth().eye_rotation_rad > np.radians(0.5)  # ...turns the eye...
    assert np.linalg.norm(right - before) > 0.01  # ...and the right tool feels it


def test_insertion_is_free_and_measured() -> None:
    sim = SimPair()
    d0 = sim.reading("right").insertion_depth
    drive(sim, {"right": np.array([0, 0, 0.005, 0, 0, 0])}, 0.4)  # 2 mm along the shaft
    settle(sim, 0.1)
    assert sim.reading("right").insertion_depth - d0 == pytest.approx(0.002, abs=2e-4)
    assert np.linalg.norm(sim.true_sclera_force("right")) < 2e-3  # sliding is free


def test_fbg_updates_at_200_hz_with_stamps() -> None:
    sim = SimPair()
    stamps = []
    for _ in range(10):
        drive(sim, {}, DT)
        stamps.append(sim.reading("right").force_stamp_s)
    assert np.allclose(np.diff(stamps), DT)  # 100 Hz control: a fresh 200 Hz update each tick
    assert all(sim.time_s - s < 1 / 200 + 1e-9 for s in stamps[-1:])


def test_islands_off_changes_nothing_the_model_has_one_island() -> None:
    """scene.xml disables constraint islands for speed; that is exact only because the model has
    a single island (both ports weld to the one eye). Pin both facts."""
    import mujoco

    off = SimPair()
    assert off.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ISLAND
    on = SimPair()
    on.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
    rng = np.random.default_rng(4)
    for _ in range(300):
        u = rng.normal(0.0, 0.003, on.model.nu)
        for s in (on, off):
            s.data.ctrl[:] = u
            mujoco.mj_step(s.model, s.data, nstep=10)
        assert on.data.nisland == 1
        np.testing.assert_array_equal(on.data.qpos, off.data.qpos)
        np.testing.assert_array_equal(on.data.qfrc_passive, off.data.qfrc_passive)
