r"""BMAC: bimanual adaptive cooperative control, hand over hand on the robots' handles.

Paper, Sections II and III-B: a 6-axis force/torque sensor (ATI Nano17) in each SHER handle
measures the user's wrench, which an admittance law turns into the tool's velocity
(Uneri et al. 2010); the more the foot pedal is pressed, the lower the impedance seen at the
handle. Per arm, each control tick::

    handle wrench W (6,) in {B}  -> first-order low-pass (f_c)  -> dead band
      -> X_o^b = A(p) (.) W,   A(p) = p * A_max   (p: pedal 0..1; below p_min the arm holds)

The sensor sits in the handle, which is fixed to the tool, so its frame is {B}'s orientation and
the admittance output is already the body twist. As in BMAT, this nominal twist then goes to
the safety layer, whose AFC replaces the x/y components while it is active (Eq. 10) with
``SafetyConfig.scaling`` = identity.

In simulation the operator's hand is a model (``sherlearn.teleop.operators``) that writes its
wrench into ``env.handle_wrench`` and its pedal into ``env.pedal``; here the controller only
reads them, as it would read the real sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_DT_S

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BmacConfig:
    """Admittance of one arm."""

    admittance_mps_per_n: float = 0.004
    """A_max, linear [m/(s N)] at full pedal: 0.5 N on the handle moves the tool 2 mm/s."""
    admittance_radps_per_nm: float = 4.0
    """A_max, angular [rad/(s N m)] at full pedal: 0.025 N m turns the tool 0.1 rad/s."""
    pedal_min: float = 0.05
    """Pedal presses at or below this hold the arm (the pedal activates the robot)."""
    cutoff_hz: float = 8.0
    """Low-pass of the wrench: with the admittance it is what steadies the hand's tremor."""
    deadband_n: float = 0.01
    """Force magnitude below which the handle reads zero (sensor noise) [N]; torque dead band
    is this times 0.01 m."""

    def __post_init__(self) -> None:
        for name in ("admittance_mps_per_n", "admittance_radps_per_nm", "cutoff_hz"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"BmacConfig.{name} must be a finite number > 0")
        if not 0.0 <= self.pedal_min < 1.0:
            raise ConfigError("BmacConfig.pedal_min must be in [0, 1)")
        if self.deadband_n < 0:
            raise ConfigError("BmacConfig.deadband_n must be >= 0 [N]")

    def admittance(self, pedal: float) -> Array:
        """A(p), (6,) [m/(s N)] x3 then [rad/(s N m)] x3: zero up to ``pedal_min``, then
        rising linearly to A_max at a full press (the impedance falls as the pedal goes down)."""
        p = float(np.clip(pedal, 0.0, 1.0)) if math.isfinite(pedal) else 0.0
        if p <= self.pedal_min:
            return np.zeros(6)
        return p * np.array([self.admittance_mps_per_n] * 3 + [self.admittance_radps_per_nm] * 3)


@dataclass
class BmacArm:
    """Admittance controller of one arm: handle wrench and pedal -> nominal twist (6,)."""

    config: BmacConfig = field(default_factory=BmacConfig)
    dt_s: float = CONTROL_DT_S

    def __post_init__(self) -> None:
        if self.dt_s <= 0:
            raise ConfigError("BmacArm.dt_s must be > 0")
        self._a = 1.0 - math.exp(-2.0 * math.pi * self.config.cutoff_hz * self.dt_s)
        self.reset()

    def reset(self) -> None:
        self._w = np.zeros(6)

    def step(self, wrench: Array, pedal: float) -> Array:
        """One tick: wrench (6,) [N, N m] in {B}, pedal 0..1 -> body twist (6,) [m/s, rad/s]."""
        w = np.asarray(wrench, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            self.reset()
            return np.zeros(6)
        self._w += self._a * (w - self._w)
        out = self._w.copy()
        db = self.config.deadband_n
        for sl, band in ((slice(0, 3), db), (slice(3, 6), db * 0.01)):
            mag = float(np.linalg.norm(out[sl]))
            out[sl] = 0.0 if mag <= band else out[sl] * (1.0 - band / mag)
        return self.config.admittance(pedal) * out
