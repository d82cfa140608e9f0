r"""Adaptive sclera force control (AFC) of the paper, Section II-B and Algorithm 1, per axis.

For each axis :math:`i \in \{x, y\}` of the tool frame {B}:

.. math::
    f_{di} = \frac{T_s\,\mathrm{sign}(F_{si})}{2}\left(e^{-(t-t_i)} + 1\right)  \quad (6)-(7)

    \dot X^b_{A_i} = \alpha_i \dot f_{di} - K_{fi}\,\Delta f_i  \quad (8)

    \dot\alpha_i = -\Gamma_i\,\dot f_{di}\,\Delta f_i, \qquad \Delta f_i = F_{si} - f_{di}  \quad (9)

Switching (Algorithm 1): the paper writes :math:`F_{si} \ge T_s`, but its force trajectories are
signed (Fig. 4 shows negative components being limited), so we activate on
:math:`|F_{si}| \ge T_s`, and keep the axis active while :math:`|F_{si}| > 0.75\,T_s`.

Sign convention: ``F_si`` is the force the tool applies to the sclera, in {B}; moving the tool
along +x_B raises F_sx, so the compliance alpha is positive (about 1 / port stiffness).

Gains (``AfcConfig``), chosen in simulation (see the docstring of each field and
benchmarks/afc_tuning.py): the paper publishes none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.params import AFC_THRESHOLD_N

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AfcConfig:
    """AFC gains, per axis (the same for x and y)."""

    threshold_n: float = AFC_THRESHOLD_N
    """T_s [N], paper: 100 mN (sherlearn.params.AFC_THRESHOLD_N)."""
    release_ratio: float = 0.75
    """Stay active while |F| > release_ratio * T_s (Algorithm 1)."""
    k_f: float = 0.10
    """K_f [m/(s N)]: with a ~100 N/m port the force error decays at ~10 /s.
    Chosen with ``benchmarks/afc_tuning.py`` (paper mode, 8 s of random full-speed commands,
    one seed, measured 2026-12-12): K_f = 0.03 / 0.1 / 0.3 gave peak sclera forces of
    116 / 113 / 107 mN (right) and 119 / 118 / 108 mN (left), but the AFC's lateral command
    reversed sign 0 / 25 / 55 times per second while active. 0.1 trades a few mN of peak for
    half the chatter of 0.3 (a real SHER's Galil loop would feel that chatter)."""
    gamma: float = 20.0
    """Gamma [m/N^3]: adaptation gain of Eq. (9). The same sweep found peaks within 2 mN for
    Gamma = 5, 20, 80 (an 8 s run leaves little excitation); 20 lets the estimate converge on a
    spring of known stiffness within ~1 % (tests/test_safety_afc.py) without going negative."""
    alpha0_m_per_n: float = 0.005
    """Initial compliance estimate alpha(0) [m/N] (half of 1/100 N/m, on the safe side)."""
    alpha_min_m_per_n: float = 1e-4
    alpha_max_m_per_n: float = 0.1

    def __post_init__(self) -> None:
        for name in ("threshold_n", "k_f", "gamma", "alpha0_m_per_n", "alpha_min_m_per_n"):
            if getattr(self, name) < 0 or not math.isfinite(getattr(self, name)):
                raise ConfigError(f"AfcConfig.{name} must be a finite number >= 0")
        if not 0.0 < self.release_ratio < 1.0:
            raise ConfigError("AfcConfig.release_ratio must be in (0, 1); the paper uses 0.75")
        if not self.alpha_min_m_per_n <= self.alpha0_m_per_n <= self.alpha_max_m_per_n:
            raise ConfigError("AfcConfig.alpha0_m_per_n must lie in [alpha_min, alpha_max]")


def desired_force(threshold: float, sign: float, elapsed_s: float) -> tuple[float, float]:
    """Eq. (6)-(7) and its time derivative: (f_d, f_d_dot) at ``elapsed_s`` = t - t_i."""
    e = math.exp(-elapsed_s)
    half = 0.5 * threshold * sign
    return half * (e + 1.0), -half * e


class AfcAxisOutput(NamedTuple):
    active: bool
    desired_force_n: float
    desired_force_rate_nps: float
    velocity_mps: float
    compliance_m_per_n: float


class AfcAxis:
    """One axis of the AFC with its switching state (Algorithm 1)."""

    def __init__(self, config: AfcConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.active = False
        self.t_on = 0.0
        self.alpha = self.config.alpha0_m_per_n

    def step(self, force_n: float, t_s: float, dt_s: float) -> AfcAxisOutput:
        """Advance the switching policy and, if active, Eq. (6)-(9) by one tick."""
        c = self.config
        mag = abs(force_n)
        if not self.active and mag >= c.threshold_n:
            self.active, self.t_on = True, t_s  # t_i <- t
        elif self.active and mag <= c.release_ratio * c.threshold_n:
            self.active = False
        if not self.active:
            return AfcAxisOutput(False, 0.0, 0.0, 0.0, self.alpha)
        sign = 1.0 if force_n >= 0.0 else -1.0
        f_d, f_d_dot = desired_force(c.threshold_n, sign, t_s - self.t_on)
        delta_f = force_n - f_d
        velocity = self.alpha * f_d_dot - c.k_f * delta_f  # Eq. (8)
        alpha_dot = -c.gamma * f_d_dot * delta_f  # Eq. (9)
        self.alpha = min(max(self.alpha + alpha_dot * dt_s, c.alpha_min_m_per_n),
                         c.alpha_max_m_per_n)
        return AfcAxisOutput(True, f_d, f_d_dot, velocity, self.alpha)


def hybrid_twist(
    nominal: Array, scaling: Array, active: tuple[bool, bool], afc_velocity: tuple[float, float]
) -> Array:
    r"""Eq. (10): :math:`\dot X_{des} = \mathrm{diag}((1-\Delta_x)\kappa_1, (1-\Delta_y)\kappa_2,
    \kappa_3..\kappa_6)\dot X_o + [\Delta_x \dot X_{Ax}, \Delta_y \dot X_{Ay}, 0, 0, 0, 0]`."""
    out = scaling * nominal
    for i in (0, 1):
        if active[i]:
            out[i] = afc_velocity[i]
    return out


def compliance_array(axes: tuple[AfcAxis, AfcAxis]) -> Array:
    return np.array([axes[0].alpha, axes[1].alpha])
