r"""BMAT: bimanual adaptive teleoperation, the haptic-device velocity source of each arm.

Paper, Section II-B: the PHANTOM Omni's end-effector velocity :math:`\dot X_o` is translated
into the SHER's body frame {B} as :math:`\dot X^b_o` and pre-multiplied by the motion-scaling
matrix :math:`K = \mathrm{diag}(\kappa_1..\kappa_6)`: :math:`\dot X^b_{des} = K\,\dot X^b_o`.

Per arm, each control tick::

    device samples (pose in the device base {O}, stylus button, foot pedal)
      -> velocity by differencing the samples since the last tick        X_o   (in {O})
      -> into {B}: R_SB^T R_SO X_o (linear and angular parts alike)       X_o^b
      -> K X_o^b, zero while the clutch is open or the pedal is up       nominal twist (6,)

**Where K lives.** This module applies K before producing the nominal twist; the environment's
safety layer is then run with ``SafetyConfig.scaling`` = identity (its default), so Eq. (10)'s
``diag((1-Delta_x) kappa_1, ...)`` acts on ``K X_o^b`` with unit kappas: the same law.

**Clutching** (the paper's "unclutching, repositioning of the Omni handles, and clutching
again"): while the stylus button is released the device moves and the robot does not; the first
sample after engaging only sets the reference, so a reposition never reaches the robot.

**Foot pedal**, one per arm: in BMAT it enables its robot (pressed beyond ``pedal_threshold``).

The device base {O} is registered to the robot base {S} by the fixed rotation ``R_SO``
(``BmatConfig.device_to_base``), so the operator's hand motion and the tool's motion seen under
the microscope agree; the tool orientation ``R_SB`` comes from the observation's tip pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sherlearn.errors import ConfigError

Array = NDArray[np.float64]
IDENTITY3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class PhantomSpec:
    """A PHANTOM Omni-like stylus device (DESIGN.md §3)."""

    workspace_m: tuple[float, float, float] = (0.160, 0.120, 0.070)
    """Usable translational workspace, full widths along x, y, z of {O} [m]."""
    gimbal_limit_rad: float = 1.0
    """Stylus rotation from its centred pose that the gimbal allows, per axis [rad]."""
    rate_hz: float = 500.0
    """Rate the driver publishes poses at (ROS; the servo loop runs at 1 kHz)."""

    @property
    def half_range_m(self) -> Array:
        return 0.5 * np.asarray(self.workspace_m, dtype=float)


@dataclass(frozen=True)
class DeviceSample:
    """One reading of a pose device (SI units, in the device base {O}).

    Attributes:
        t_s: time of the reading [s].
        position_m: (3,) stylus position.
        rotation: (3, 3) stylus orientation.
        engaged: the stylus (clutch) button is held: motion passes to the robot.
        pedal: foot pedal press, 0..1.
    """

    t_s: float
    position_m: Array
    rotation: Array
    engaged: bool
    pedal: float


@dataclass(frozen=True)
class BmatConfig:
    """BMAT mapping of one arm."""

    scaling: tuple[float, float, float, float, float, float] = (0.1, 0.1, 0.1, 0.5, 0.5, 0.5)
    """K = diag(kappa_1..kappa_6): 10:1 motion scaling of translation (a 160 mm device
    workspace covers 16 mm at the tool, more than the eye; the 182 um hand tremor becomes 18 um),
    2:1 of rotation (the stylus gimbal's range covers the tool's pivoting range)."""
    device_to_base: tuple[tuple[float, float, float], ...] = IDENTITY3
    """R_SO: orientation of the device base {O} in the robot base {S}."""
    pedal_threshold: float = 0.5
    """The arm follows the device while its pedal is pressed beyond this (0..1)."""
    max_gap_s: float = 0.1
    """Samples further apart than this give no velocity (a stalled driver is not a jump)."""

    def __post_init__(self) -> None:
        if len(self.scaling) != 6 or not all(math.isfinite(k) and k >= 0 for k in self.scaling):
            raise ConfigError("BmatConfig.scaling needs 6 finite values >= 0 (K's diagonal)")
        r = np.asarray(self.device_to_base, dtype=float)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or \
                np.linalg.det(r) < 0:
            raise ConfigError("BmatConfig.device_to_base must be a 3x3 rotation matrix R_SO")
        if not 0.0 <= self.pedal_threshold < 1.0:
            raise ConfigError("BmatConfig.pedal_threshold must be in [0, 1)")
        if not self.max_gap_s > 0:
            raise ConfigError("BmatConfig.max_gap_s must be > 0 [s]")


def map_device_twist(v_o: Array, w_o: Array, rot_sb: Array, rot_so: Array,
                     scaling: Array) -> Array:
    r"""Device twist in {O} -> nominal body twist of the tool: :math:`K\,\dot X^b_o`.

    Args:
        v_o, w_o: (3,) linear [m/s] and angular [rad/s] velocity of the stylus in {O}.
        rot_sb: (3, 3) tool frame {B} in the robot base {S} (from the tip pose).
        rot_so: (3, 3) device base {O} in {S}.
        scaling: (6,) K's diagonal.
    Returns:
        (6,) body twist (vx, vy, vz, wx, wy, wz) in {B} [m/s, rad/s].
    """
    r_bo = np.asarray(rot_sb).T @ np.asarray(rot_so)
    out: Array = np.asarray(scaling) * np.concatenate([r_bo @ v_o, r_bo @ w_o])
    return out


def so3_exp(rotvec: Array) -> Array:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    w = np.asarray(rotvec, dtype=float)
    th = math.sqrt(float(w @ w))
    k: Array = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-9:
        return np.eye(3) + k
    out: Array = np.eye(3) + (math.sin(th) / th) * k + ((1.0 - math.cos(th)) / (th * th)) * (k @ k)
    return out


def so3_log(rot: Array) -> Array:
    """Rotation vector of a rotation matrix."""
    r = np.asarray(rot, dtype=float)
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(r)) - 1.0)))
    th = math.acos(c)
    vee = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if th < 1e-6:
        return vee
    if th > 3.0:  # near pi the skew part vanishes: let scipy take the general route
        return np.asarray(Rotation.from_matrix(r).as_rotvec())
    return vee * (th / math.sin(th))


def sample_velocity(prev: DeviceSample, cur: DeviceSample) -> tuple[Array, Array]:
    """Mean stylus velocity between two samples: linear [m/s] and spatial angular [rad/s]."""
    dt = cur.t_s - prev.t_s
    v = (np.asarray(cur.position_m) - np.asarray(prev.position_m)) / dt
    rel = np.asarray(cur.rotation) @ np.asarray(prev.rotation).T
    w = so3_log(rel) / dt
    return v, w


@dataclass(frozen=True)
class BmatOutput:
    twist: Array  # (6,) nominal body twist [m/s, rad/s]
    active: bool  # engaged, pedal pressed, velocity valid
    reason: str  # why it is not active ("" when active)


@dataclass
class BmatArm:
    """The velocity source of one arm: device samples -> nominal twist (6,)."""

    config: BmatConfig = field(default_factory=BmatConfig)

    def __post_init__(self) -> None:
        self._rot_so = np.asarray(self.config.device_to_base, dtype=float)
        self._k = np.asarray(self.config.scaling, dtype=float)
        self.reset()

    def reset(self) -> None:
        self._prev: DeviceSample | None = None

    def update(self, sample: DeviceSample | None, rot_sb: Array) -> BmatOutput:
        """Advance by one control tick with the latest sample (None: no device reading)."""
        zero = np.zeros(6)
        if sample is None:
            self._prev = None
            return BmatOutput(zero, False, "no device reading")
        prev, self._prev = self._prev, sample
        if not sample.engaged:
            return BmatOutput(zero, False, "clutch open (not engaged)")
        if sample.pedal <= self.config.pedal_threshold:
            return BmatOutput(zero, False, "foot pedal up")
        if prev is None or not prev.engaged:
            return BmatOutput(zero, True, "")  # just engaged: this sample is the reference
        dt = sample.t_s - prev.t_s
        if dt <= 0:
            self._prev = prev  # same sample again: keep the older reference
            return BmatOutput(zero, True, "")
        if dt > self.config.max_gap_s:
            return BmatOutput(zero, False, f"device samples {dt * 1e3:.0f} ms apart")
        v, w = sample_velocity(prev, sample)
        return BmatOutput(map_device_twist(v, w, rot_sb, self._rot_so, self._k), True, "")


class SimulatedPhantom:
    """A PHANTOM Omni-like stylus moved by a simulated hand: integrates the hand's velocity.

    The stylus cannot leave its workspace (position clamped to the box, rotation to the gimbal
    range), so an operator must clutch and reposition before it runs out. It is sampled once
    per control tick: the driver's 500 Hz samples in between would only be averaged away by
    :class:`BmatArm`, which takes the mean velocity since its last tick.
    """

    def __init__(self, spec: PhantomSpec | None = None) -> None:
        self.spec = spec or PhantomSpec()
        self.reset()

    def reset(self) -> None:
        self.position: Array = np.zeros(3)
        self.rotvec: Array = np.zeros(3)

    def move(self, v_o: Array, w_o: Array, dt_s: float) -> None:
        half = self.spec.half_range_m
        self.position = np.clip(self.position + np.asarray(v_o) * dt_s, -half, half)
        lim = self.spec.gimbal_limit_rad
        self.rotvec = np.clip(self.rotvec + np.asarray(w_o) * dt_s, -lim, lim)

    def usage(self) -> float:
        """Largest fraction of the workspace half-range (or gimbal range) in use, 0..1."""
        lin = np.max(np.abs(self.position) / self.spec.half_range_m)
        ang = np.max(np.abs(self.rotvec)) / self.spec.gimbal_limit_rad
        return float(max(lin, ang))

    def sample(self, t_s: float, engaged: bool, pedal: float) -> DeviceSample:
        rot = so3_exp(self.rotvec)
        return DeviceSample(t_s, self.position.copy(), rot, engaged, pedal)
