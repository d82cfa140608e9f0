"""Physical parameters of the simulated SHER pair, the eye and the sensors, in one place.

SI units throughout (m, s, N, rad). Each value carries its source, with the tags of
DESIGN.md section 3: [V] read in a source, [I] inferred from a source, [E] an estimate
(tuned in simulation and documented here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

ARMS: tuple[str, str] = ("right", "left")
"""Arm names. right = SHER 2.1, dominant hand, primary tool; left = SHER 2.0, rotates the eye."""


@dataclass(frozen=True)
class SherParams:
    """Kinematics and limits of one Steady-Hand Eye Robot (paper Section II-A).

    Joints: X, Y, Z prismatic along the base axes of {S}; yaw about z_S; pitch about the
    yaw-rotated y axis; no roll. {B} sits at the tool tip with z_B along the shaft, pointing
    from the handle towards the tip (a convention of ours: the paper puts {B} on the handle;
    a fixed offset along the shaft changes nothing in the control law but the lever arm).
    """

    name: str
    pivot_m: tuple[float, float, float] = (0.0, 0.0, 0.10)
    """[E] point where the yaw and pitch axes meet, in {S} at home."""
    tool_length_m: float = 0.10
    """[E] distance from the yaw/pitch pivot to the tool tip."""
    tool_tilt_rad: float = math.radians(15.0)
    """[I] tool tilt from vertical at home, so that the shaft passes through a port ~30 deg from
    the visual axis and points at the posterior pole (port placement: PubMed 37007594)."""
    prismatic_range_m: float = 0.050
    """[E] +-50 mm travel per stage (DESIGN.md section 3)."""
    revolute_range_rad: float = math.radians(30.0)
    """[E] +-30 deg yaw and pitch (DESIGN.md section 3)."""
    prismatic_speed_mps: float = 0.012
    """[I] ~12 mm/s, SHER 3.0 Galil configuration."""
    revolute_speed_radps: float = math.radians(30.0)
    """[E] 30 deg/s."""
    servo_decel_mps2: float = 0.5
    """[E] deceleration the velocity servo can apply on a prismatic stage; the optimizer never
    approaches a joint limit faster than it could stop at this deceleration."""
    servo_decel_radps2: float = 20.0
    """[E] same for the revolute joints."""

    limit_margin_m: float = 0.0005
    """The optimizer keeps prismatic joints this far inside their hard limits, for the servo's
    following error and load deflection (soft limits inside hard stops, as on real robots)."""
    limit_margin_rad: float = 0.005
    """Same for yaw and pitch."""

    @property
    def q_min(self) -> NDArray[np.float64]:
        """Hard joint limits (lower)."""
        p, r = self.prismatic_range_m, self.revolute_range_rad
        return np.array([-p, -p, -p, -r, -r])

    @property
    def q_max(self) -> NDArray[np.float64]:
        """Hard joint limits (upper)."""
        return -self.q_min

    @property
    def q_soft_min(self) -> NDArray[np.float64]:
        """Limits the optimizer keeps to (hard limits less the margins)."""
        m = np.array([self.limit_margin_m] * 3 + [self.limit_margin_rad] * 2)
        return np.asarray(self.q_min + m, dtype=np.float64)

    @property
    def q_soft_max(self) -> NDArray[np.float64]:
        return -self.q_soft_min

    @property
    def qd_max(self) -> NDArray[np.float64]:
        p, r = self.prismatic_speed_mps, self.revolute_speed_radps
        return np.array([p, p, p, r, r])

    @property
    def qdd_max(self) -> NDArray[np.float64]:
        p, r = self.servo_decel_mps2, self.servo_decel_radps2
        return np.array([p, p, p, r, r])


# SHER 2.0 and 2.1 share the published kinematic structure; no public source gives link
# offsets that tell them apart, so both use the same geometry [E]. They differ in name only.
SHER_2_1 = SherParams(name="SHER 2.1")
SHER_2_0 = SherParams(name="SHER 2.0")
ROBOTS: dict[str, SherParams] = {"right": SHER_2_1, "left": SHER_2_0}


@dataclass(frozen=True)
class EyeParams:
    """The eye phantom and the trial geometry (paper Section III-B)."""

    radius_m: float = 0.012
    """[V] eyeball radius (ChrisTYuen/vitreoretinal-robot)."""
    retina_radius_m: float = 0.011
    """[E] inner surface of the retina: eyeball radius less ~1 mm of sclera and choroid."""
    port_polar_rad: float = math.radians(30.0)
    """[V] ports ~30 deg from the visual axis (same control code)."""
    orbital_stiffness_nm_per_rad: float = 0.014
    """[E] ~5 deg of rotation at 100 mN on a 12 mm lever."""
    orbital_damping_nms_per_rad: float = 4e-4
    """[E] over-damped orbit tissue."""
    mass_kg: float = 0.0075
    """[I] ~7.2 cm^3 of water-like tissue."""
    port_stiffness_npm: float = 100.0
    """[E] lateral stiffness at the port; real SHER trials peak at 217-352 mN."""
    port_damping_nspm: float = 0.5
    """[E] lateral damping at the port."""
    safe_rotation_rad: float = math.radians(15.0)
    """[V] safe eye rotation (ChrisTYuen/vitreoretinal-robot)."""
    home_insertion_m: float = 0.012
    """[E] insertion depth of each tool at the start of a trial."""
    retina_stiffness_npm: float = 200.0
    """[E] contact stiffness of the retina and of the pins, for the tip force."""
    pin_radius_m: float = 0.0004
    """[E] pins are spheres centred on the retina."""
    tip_radius_m: float = 0.00025
    """[V] 25 Ga tool, 0.5 mm shaft (IJCARS s11548-019-01947-9)."""


@dataclass(frozen=True)
class SensorParams:
    """The FBG force-sensing tools (DESIGN.md section 3)."""

    update_rate_hz: float = 200.0
    """[V] 1 kHz interrogator averaging 200 samples (mtsFBGTool publishes at ~200 Hz)."""
    raw_noise_n: float = 0.7e-3
    """[I] ~0.7 mN per raw sample at 1 kHz."""
    samples_per_update: int = 5
    """[I] raw 1 kHz samples averaged per 200 Hz update (noise / sqrt(5) ~ 0.31 mN)."""
    bias_sd_n: float = 0.5e-3
    """[E] per-episode calibration bias, standard deviation."""
    resolution_n: float = 0.25e-3
    """[V] ~0.25 mN resolution (He 2014)."""
    depth_noise_m: float = 0.1e-3
    """[E] insertion-depth estimate noise."""


CONTROL_RATE_HZ = 100
"""[V] the SHER command loop (ROS), for every backend: the one place the rate is written."""
CONTROL_DT_S = 1.0 / CONTROL_RATE_HZ
PHYSICS_DT_S = 0.001
"""MuJoCo's step: 1 kHz, ten per control tick."""


@dataclass(frozen=True)
class SimParams:
    """Rates of the simulation."""

    physics_dt_s: float = PHYSICS_DT_S
    """Physics at 1 kHz."""
    control_dt_s: float = CONTROL_DT_S
    """[V] SHER command loop at 100 Hz (ROS)."""
    episode_time_s: float = 60.0
    """Time limit of one trial."""

    def __post_init__(self) -> None:
        if self.physics_dt_s <= 0 or self.control_dt_s <= 0:
            raise ValueError("physics_dt_s and control_dt_s must be positive")
        ratio = self.control_dt_s / self.physics_dt_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_dt_s ({self.control_dt_s}) must be a whole multiple of "
                f"physics_dt_s ({self.physics_dt_s})"
            )

    @property
    def substeps(self) -> int:
        return round(self.control_dt_s / self.physics_dt_s)


SCLERA_LIMIT_N = 0.120
"""[V] safe sclera force (Ebrahimi 2018, cited by the paper)."""
AFC_THRESHOLD_N = 0.100
"""[V] T_s, the AFC activation threshold (paper Section IV-A)."""


@dataclass(frozen=True)
class AllParams:
    eye: EyeParams = field(default_factory=EyeParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    sim: SimParams = field(default_factory=SimParams)
