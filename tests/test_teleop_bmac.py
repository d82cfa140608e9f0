"""BMAC: admittance from the handle wrench; the pedal lowers the impedance."""

import gymnasium as gym
import numpy as np
import pytest

import sherlearn.env  # noqa: F401
from sherlearn.env import ENV_ID
from sherlearn.errors import ConfigError
from sherlearn.teleop.bmac import BmacArm, BmacConfig
from sherlearn.teleop.operators import make_operator


def settle(arm: BmacArm, wrench, pedal, n=200):
    out = None
    for _ in range(n):
        out = arm.step(np.asarray(wrench, float), pedal)
    return out


def test_more_pedal_gives_more_velocity_per_newton() -> None:
    cfg = BmacConfig()
    w = [0.5, -0.2, 0.1, 0.0, 0.01, 0.0]
    gains = []
    for p in (0.0, 0.05, 0.2, 0.5, 0.8, 1.0):
        v = settle(BmacArm(cfg, 0.01), w, p)
        gains.append(np.linalg.norm(v[:3]) / np.linalg.norm(w[:3]))
    assert gains[0] == 0.0 and gains[1] == 0.0  # pedal up: the robot holds
    assert all(b > a for a, b in zip(gains[1:], gains[2:], strict=False))
    # full pedal, steady state: A_max * (|F| - dead band) / |F|
    f = np.linalg.norm(w[:3])
    assert gains[-1] == pytest.approx(cfg.admittance_mps_per_n * (f - cfg.deadband_n) / f,
                                      rel=1e-3)


def test_velocity_follows_the_wrench_direction_in_the_tool_frame() -> None:
    v = settle(BmacArm(BmacConfig(deadband_n=0.0), 0.01), [0.0, 1.0, 0.0, 0.02, 0.0, 0.0], 0.5)
    np.testing.assert_allclose(v, [0, 0.5 * 0.004, 0, 0.5 * 4.0 * 0.02, 0, 0], rtol=1e-6,
                               atol=1e-12)


def test_tremor_band_is_attenuated_by_the_filter() -> None:
    arm = BmacArm(BmacConfig(deadband_n=0.0), 0.01)
    t = np.arange(400) * 0.01
    out = np.array([arm.step(np.array([np.sin(2 * np.pi * 10 * x), 0, 0, 0, 0, 0]), 1.0)[0]
                    for x in t])
    assert np.abs(out[200:]).max() < 0.004 * 0.9  # 10 Hz passes at under 90 %


def test_bad_wrench_holds_and_config_validates() -> None:
    assert np.all(BmacArm().step(np.full(6, np.nan), 1.0) == 0)
    with pytest.raises(ConfigError, match="admittance_mps_per_n"):
        BmacConfig(admittance_mps_per_n=-1.0)


def test_operator_hand_writes_the_handle_wrench_and_pedal() -> None:
    env = gym.make(ENV_ID, time_limit_s=1.0).unwrapped
    op = make_operator("bmac", "sitting", seed=1)
    obs, _ = env.reset(seed=0)
    op.reset()
    for _ in range(40):
        op.before_step(env)
        obs = {**obs, "observation.handle_wrench": env.handle_wrench.copy(),
               "observation.pedal": env.pedal.copy()}
        act = op(obs)
        obs, *_ = env.step(act)
    assert np.linalg.norm(obs["observation.handle_wrench"][:3]) > 0.05  # pushing on the handle
    assert 0.5 < obs["observation.pedal"][0] <= 1.0
    assert np.linalg.norm(act[:3]) > 1e-4  # and the admittance moves the tool
    env.close()
