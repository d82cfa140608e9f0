"""BMAT: device velocity -> {B} -> K; clutching; pedal; a clutched device leaves the robot still."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import sherlearn.env  # noqa: F401
from sherlearn.env import ENV_ID
from sherlearn.errors import ConfigError
from sherlearn.teleop.bmat import (
    BmatArm,
    BmatConfig,
    DeviceSample,
    PhantomSpec,
    SimulatedPhantom,
    map_device_twist,
)
from sherlearn.teleop.devices.base import tool_rotations

K = (0.1, 0.1, 0.1, 0.5, 0.5, 0.5)
RZ90 = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))  # {O} turned 90 deg about z_S


def sample(t, p, rotvec=(0.0, 0.0, 0.0), engaged=True, pedal=1.0):
    return DeviceSample(t, np.asarray(p, float), Rotation.from_rotvec(rotvec).as_matrix(),
                        engaged, pedal)


def test_known_handle_motion_gives_expected_body_twist() -> None:
    # stylus: +10 mm/s along x_O and 0.2 rad/s about z_O for 10 ms; {O} = Rz(90) in {S};
    # tool {B} = Rx(90) in {S}: x_O -> y_S -> -z_B ... worked out by hand below.
    arm = BmatArm(BmatConfig(scaling=K, device_to_base=RZ90))
    rot_sb = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    assert arm.update(sample(0.0, [0, 0, 0]), rot_sb).twist.tolist() == [0.0] * 6
    out = arm.update(sample(0.01, [1e-4, 0, 0], [0, 0, 0.002]), rot_sb)
    assert out.active and out.reason == ""
    # x_O = y_S; y_S in {B} (B = Rx(90): y_B = z_S, z_B = -y_S) is -z_B
    # z_O = z_S = y_B
    expected = [0.0, 0.0, -0.1 * 0.01, 0.0, 0.5 * 0.2, 0.0]
    np.testing.assert_allclose(out.twist, expected, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3),
       st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3),
       st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3))
def test_mapping_is_rotation_then_scaling(v, rv_sb, rv_so) -> None:
    v = np.asarray(v)
    r_sb, r_so = (Rotation.from_rotvec(r).as_matrix() for r in (rv_sb, rv_so))
    tw = map_device_twist(v, 2 * v, r_sb, r_so, np.asarray(K))
    np.testing.assert_allclose(r_sb @ tw[:3] / 0.1, r_so @ v, atol=1e-9)  # back in {S}
    np.testing.assert_allclose(np.linalg.norm(tw[3:]), 0.5 * 2 * np.linalg.norm(v), atol=1e-9)


def test_clutch_release_reposition_engage_integrates_only_engaged_motion() -> None:
    arm = BmatArm(BmatConfig(scaling=K))
    eye = np.eye(3)
    dt, moved, x = 0.01, 0.0, 0.0
    plan = [(+0.001, True)] * 10 + [(-0.001, False)] * 10 + [(+0.001, True)] * 10
    t = 0.0
    for dx, engaged in plan:
        x += dx
        t += dt
        out = arm.update(sample(t, [x, 0, 0], engaged=engaged), eye)
        if not engaged:
            assert not out.active and "clutch" in out.reason
            assert np.all(out.twist == 0.0)
        moved += out.twist[0] * dt
    # 10 mm engaged, 10 mm back clutched out, 10 mm engaged again (the first engaged sample of
    # each stretch is only the reference): 9 + 9 device mm -> 1.8 mm at the tool
    assert moved == pytest.approx(0.1 * 0.018, rel=1e-9)


def test_pedal_up_and_stalled_samples_give_no_motion() -> None:
    arm = BmatArm(BmatConfig(scaling=K))
    eye = np.eye(3)
    arm.update(sample(0.0, [0, 0, 0]), eye)
    out = arm.update(sample(0.01, [0.001, 0, 0], pedal=0.2), eye)
    assert not out.active and "pedal" in out.reason and np.all(out.twist == 0)
    arm.update(sample(0.02, [0.001, 0, 0]), eye)
    out = arm.update(sample(0.5, [0.002, 0, 0]), eye)
    assert not out.active and "apart" in out.reason
    assert not arm.update(None, eye).active


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="scaling"):
        BmatConfig(scaling=(0.1,) * 5)
    with pytest.raises(ConfigError, match="rotation"):
        BmatConfig(device_to_base=((2.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)))


def test_simulated_phantom_workspace_is_bounded() -> None:
    dev = SimulatedPhantom(PhantomSpec())
    dev.move(np.array([10.0, 0, 0]), np.zeros(3), 1.0)
    assert dev.position[0] == pytest.approx(0.080)
    assert dev.usage() == pytest.approx(1.0)


def test_clutched_device_does_not_move_the_robot() -> None:
    env = gym.make(ENV_ID, time_limit_s=2.0).unwrapped
    obs, _ = env.reset(seed=3)
    tip0 = obs["observation.tip_pose"].copy()
    arms = {a: BmatArm(BmatConfig(scaling=K)) for a in ("right", "left")}
    devs = {a: SimulatedPhantom() for a in ("right", "left")}
    for k in range(60):  # the hand sweeps both styluses 30 mm with the clutch open
        rots = tool_rotations(obs)
        twist = []
        for a in ("right", "left"):
            devs[a].move(np.array([0.05, -0.02, 0.01]), np.array([0.0, 0.3, 0.0]), 0.01)
            out = arms[a].update(devs[a].sample(k * 0.01, False, 1.0), rots[a])
            twist.append(out.twist)
        obs, *_ = env.step(np.concatenate(twist))
    np.testing.assert_allclose(obs["observation.tip_pose"], tip0, atol=2e-6)
    env.close()
