"""The paper's AFC, equation by equation, against hand-computed values (Eq. 6-10, Alg. 1)."""

import math

import numpy as np
import pytest

from sherlearn.errors import ConfigError
from sherlearn.safety.afc import AfcAxis, AfcConfig, desired_force, hybrid_twist

TS = 0.100


def test_eq6_7_desired_force_starts_at_threshold_and_decays_to_half() -> None:
    f, fdot = desired_force(TS, +1.0, 0.0)
    assert f == pytest.approx(0.100) and fdot == pytest.approx(-0.050)
    f, fdot = desired_force(TS, +1.0, math.log(2.0))  # e^-t = 1/2
    assert f == pytest.approx(0.075) and fdot == pytest.approx(-0.025)
    f, fdot = desired_force(TS, -1.0, 50.0)  # signed: a negative force decays to -T_s / 2
    assert f == pytest.approx(-0.050) and fdot == pytest.approx(0.0, abs=1e-12)


def test_eq8_9_velocity_and_compliance_update_by_hand() -> None:
    cfg = AfcConfig(k_f=0.1, gamma=20.0, alpha0_m_per_n=0.005)
    ax = AfcAxis(cfg)
    out = ax.step(0.12, t_s=3.0, dt_s=0.01)  # activates now: t_i = 3.0, f_d = 0.1
    # Eq. (8): v = alpha * fdot_d - K_f * (F - f_d) = 0.005 * -0.05 - 0.1 * 0.02
    assert out.active
    assert out.desired_force_n == pytest.approx(0.1)
    assert out.velocity_mps == pytest.approx(-0.00025 - 0.002)
    # Eq. (9): alpha_dot = -Gamma * fdot_d * delta_f = -20 * -0.05 * 0.02 = 0.02 /s
    assert ax.alpha == pytest.approx(0.005 + 0.02 * 0.01)
    out = ax.step(0.11, t_s=3.0 + math.log(2.0), dt_s=0.01)
    fd, fdot = 0.075, -0.025
    assert out.desired_force_n == pytest.approx(fd)
    alpha_prev = 0.005 + 0.0002
    assert out.velocity_mps == pytest.approx(alpha_prev * fdot - 0.1 * (0.11 - fd))


def test_algorithm1_hysteresis() -> None:
    ax = AfcAxis(AfcConfig())
    seq = [0.05, 0.099, 0.100, 0.09, 0.076, 0.0751, 0.075, 0.09, 0.099, -0.101, -0.08, -0.07]
    active = [ax.step(f, 0.01 * k, 0.01).active for k, f in enumerate(seq)]
    #         0.05  .099   .100  .09   .076  .0751  .075   .09    .099   -.101 -.08  -.07
    assert active == [False, False, True, True, True, True, False, False, False, True, True,
                      False]


def test_activation_time_restarts_the_trajectory() -> None:
    ax = AfcAxis(AfcConfig())
    ax.step(0.10, 1.0, 0.01)
    ax.step(0.05, 2.0, 0.01)  # released
    out = ax.step(0.10, 7.0, 0.01)  # t_i = 7.0: f_d back at T_s
    assert out.desired_force_n == pytest.approx(TS)


def test_eq10_hybrid_law() -> None:
    nominal = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    k = np.array([0.5, 0.5, 0.5, 2.0, 2.0, 2.0])
    out = hybrid_twist(nominal, k, (False, False), (9.0, 9.0))
    assert np.allclose(out, k * nominal)  # kinematic control: X_des = K X_o
    out = hybrid_twist(nominal, k, (True, False), (-0.3, 9.0))
    assert np.allclose(out, [-0.3, 1.0, 1.5, 8.0, 10.0, 12.0])
    out = hybrid_twist(nominal, k, (True, True), (-0.3, 0.2))
    assert np.allclose(out, [-0.3, 0.2, 1.5, 8.0, 10.0, 12.0])


def test_compliance_estimate_converges_on_a_spring_of_known_stiffness() -> None:
    k, dt, push = 150.0, 0.01, 0.0002  # spring [N/m]; the operator pushes at 0.2 mm/s
    ax = AfcAxis(AfcConfig(alpha0_m_per_n=0.005))
    x, t, activations = 0.0, 0.0, 0
    for _ in range(20000):
        was = ax.active
        out = ax.step(k * x, t, dt)
        activations += out.active and not was
        x += (out.velocity_mps if out.active else push) * dt
        t += dt
    assert activations > 50
    assert ax.alpha == pytest.approx(1.0 / k, rel=0.02)  # started 25 % off


def test_config_is_validated_when_built() -> None:
    with pytest.raises(ConfigError, match="k_f"):
        AfcConfig(k_f=-1.0)
    with pytest.raises(ConfigError, match="release_ratio"):
        AfcConfig(release_ratio=1.5)
