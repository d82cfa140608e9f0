"""Physical parameters of the simulated SHER pair, the eye and the sensors, in one place.

SI units throughout (m, s, N, rad). Each value carries its source, with the tags of
DESIGN.md section 3: [V] read in a source, [I] inferred from a source, [E] an estimate
(tuned in simulation and documented here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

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


G_FORCE_N = 9.80665e-3
"""One gram-force [N] (Simonsz's unit)."""
ORBIT_LEVER_M = 0.012
"""[I] lever of Simonsz's force on the globe: the eye's radius (the force is applied tangentially
at the muscle insertion on the globe's surface, so torque = force x radius)."""
ORBIT_STIFFNESS_G_PER_DEG = 0.89
"""[V] passive horizontal orbit stiffness, mid-range of 0.52-1.26 g/deg (Simonsz 1986, patients
under general anaesthesia: the surgical case, no active muscle tone)."""
ORBIT_BANDWIDTH_HZ = 1.0
"""[V] the orbit's mechanical bandwidth, ~1 Hz, heavily overdamped (Robinson 1964)."""
SURGICAL_ORBIT_STIFFNESS_NM_PER_RAD = (
    ORBIT_STIFFNESS_G_PER_DEG * G_FORCE_N * math.degrees(1.0) * ORBIT_LEVER_M)
"""[I] 0.89 g/deg x 9.81e-3 N/g x 57.3 deg/rad x 12 mm = 6.0e-3 N m/rad (range 3.5e-3 to
8.5e-3; v0's 0.014 is 1.7-4x stiffer). Tangential stiffness at a port: K / r^2 = 42 N/m."""
SURGICAL_ORBIT_DAMPING_NMS_PER_RAD = (
    SURGICAL_ORBIT_STIFFNESS_NM_PER_RAD / (2.0 * math.pi * ORBIT_BANDWIDTH_HZ))
"""[I] first-order orbit: corner frequency K / (2 pi B) = 1 Hz -> B = 9.5e-4 N m s/rad, time
constant B / K = 0.16 s (v0: 0.029 s, 5.5 Hz). With the eye's 5.3e-7 kg m^2 the damping ratio
is ~8 (heavily overdamped, as Robinson found); the inertia adds no visible second pole."""


@dataclass(frozen=True)
class PortParams:
    """The sclerotomy port (sclera + 25 Ga trocar cannula) as one tool's shaft sees it.

    ``model="linear"`` is v0: a linear spring-damper of ``EyeParams.port_stiffness_npm`` and
    ``port_damping_nspm`` on the two lateral slides, frictionless along the shaft; the other
    fields are then unused. ``model="surgical"`` (``AllParams.surgical()``) is, per tool, with x
    the (2,) lateral offset of the shaft from the port in {B} and d the insertion depth::

        k(d)  = stiffness_base_npm + stiffness_per_depth_npm_per_m * d
        F_el  = -k(d) x (1 + (|x| / stiffening_length_m)^2)       (stiffening, radial)
        F_ve  : Maxwell branch, dF_ve = -relax_ratio k(d) dx - F_ve dt / relax_tau_s
        F     = F_el + F_ve - damping_nspm x_dot                   (what the FBG reads)
        axial : bristle friction on the insertion slide (LuGre without damping), with slip s:
                g(v) = F_c + (F_s - F_c) exp(-(v / stribeck_velocity_mps)^2)
                dz = ds (1 - sign(ds) z F_c / (presliding_m g(v))),  F_ax = -F_c z / presliding_m
                (F_c = shaft_friction_n, F_s = static_friction_n): a plateau F_c, a stick
                (presliding) at reversals and a breakaway peak up to F_s on slow starts

    Key figures (the SimPair, measured by tests/test_port_model.py): secant stiffness at 12 mm
    depth 104 N/m x (1 + (x/1.5 mm)^2): 104 mN at 1 mm -> 1.44x, 2.78x at 2 mm; at the same
    offset the static force grows 5x from 4 to 24 mm depth (k 40 -> 200 N/m); a fast step sees
    1.5x the slow stiffness, relaxing with 0.3 s; the shaft slides at 30 mN of axial friction and
    sticks at reversals (presliding 0.1 mm).

    The whole plant (benchmarks/port_model.py, right tool, eye free so the orbit's 42 N/m at the
    port is in series; v0 in brackets): 45 / 86 / 131 / 185 / 250 mN at 0.5-2.5 mm of tool
    travel across the shaft at 2 mm/s (34 / 67 / 99 / 132 / 164); 1 mm across then inserted
    4 -> 20 mm: 38, 59, 72, 82, 90 mN at 4, 8, 12, 16, 20 mm (66 at every depth); port alone
    (eye held): 57 -> 208 mN (98 -> 93); a 1 mm move ends at 79 mN at 1 mm/s, 90 at 3 mm/s,
    both relaxing to 70 (v0: 66 either way); an insertion reversal at 1 mm/s flips a ~3 mN
    lateral force (v0: 0). Real log for comparison (smoothed001.csv, Fs by Depth, median /
    p90): 0.7 / 14 mN at 4-8 mm, 11 / 30 at 8-12, 25 / 85 at 16-20, 88 / 190 at 20-24 mm, and
    |dF/dt| near depth reversals twice its median elsewhere (24 vs 11 mN/s). Its Depth reaches
    24.8 mm where this eye's retina lies ~21.5 mm down the shaft: the log measures depth from
    another origin.
    The FBG (sclerotomy force) reads the lateral force only: the axial friction reaches it
    through the eye's rotation, never directly.
    """

    model: str = "linear"
    """"linear" (v0) or "surgical"."""
    stiffness_base_npm: float = 8.0
    """[E] lateral stiffness of the sclera/cannula with the tip at the port (d = 0)."""
    stiffness_per_depth_npm_per_m: float = 8000.0
    """[E] lateral stiffness added per metre of shaft inside the eye: the cannula is levered by
    the shaft in it and the tissue around a deeper trocar is loaded over a longer length. Sized,
    not fitted: k(12 mm) = 104 N/m (v0's calibrated 100 N/m at v0's home depth) and k(24 mm) /
    k(4 mm) = 5, about half (in log) of the 9x the real log shows in sclera force from 4-8 mm to
    20-28 mm (15 vs 122-142 mN, smoothed001.csv); the rest is left to the operator's geometry
    (pivot error grows with the lever). To be refitted against the logs (issue 15, calibrate).
    Check, not fitted: the real log's force follows the depth within strokes, dFs/dDepth median
    5-8 mN/mm at 1.5-6 mm/s of insertion (17-20 at 0.5-1.5 mm/s), rising in and falling out;
    the sim gives 3.3 mN/mm at 1 mm of offset with the eye free, 9.4 with it held."""
    stiffening_length_m: float = 1.5e-3
    """[E] offset at which the stiffness doubles: sclera and cannula hub stiffen (J-shaped
    stress-strain of sclera, e.g. Eilaghi 2010); 1.5 mm puts the doubling inside the 0.5-3 mm
    pivot errors the force range 100-350 mN implies."""
    damping_nspm: float = 0.5
    """[E] lateral viscous damping (native MuJoCo dof damping, as v0)."""
    relax_ratio: float = 0.5
    """[E] viscoelastic (Maxwell) branch stiffness / k(d): a fast move sees 1.5 k(d)."""
    relax_tau_s: float = 0.3
    """[E] relaxation time of the Maxwell branch (soft-tissue stress relaxation, 0.1-10 s)."""
    shaft_friction_n: float = 0.03
    """[I] Coulomb (sliding) friction of the shaft in a valved 25 Ga cannula: laparoscopic
    trocars show 0.25-3 N with 0.2-2.5 N stick-slip at reversals (van den Dobbelsteen 2007) on
    5-12 mm seals; scaled by the seal circumference (0.5 mm vs 5-12 mm) -> ~10-150 mN; 30 mN
    [E]."""
    static_friction_n: float = 0.045
    """[E] breakaway (static) friction, F_s of the Stribeck curve: trocars stick-slip at
    reversals by about as much again as they slide (van den Dobbelsteen 2007: 0.2-2.5 N of
    stick-slip on 0.25-3 N of friction); 1.5 F_c."""
    stribeck_velocity_mps: float = 5e-4
    """[E] slip speed below which the friction rises towards F_s (0.5 mm/s: a slow reversal)."""
    presliding_m: float = 1e-4
    """[E] Dahl presliding length: after a reversal the shaft carries the sclera and valve with
    it (stick) and the friction swings across over ~2x this travel before it slides again;
    0.1 mm of tissue/valve compliance, ~0.1-0.2 s of stick at 1 mm/s."""

    def __post_init__(self) -> None:
        if self.model not in ("linear", "surgical"):
            raise ValueError(f"PortParams.model must be 'linear' or 'surgical', not {self.model!r}")

    def stiffness_npm(self, depth_m: float) -> float:
        """k(d): the small-offset, slow lateral stiffness at insertion depth ``depth_m``."""
        return self.stiffness_base_npm + self.stiffness_per_depth_npm_per_m * max(depth_m, 0.0)

    def static_force_n(self, offset_m: float, depth_m: float) -> float:
        """|F_el| of the surgical port at a radial offset (the formula the tests check)."""
        s = offset_m / self.stiffening_length_m
        return self.stiffness_npm(depth_m) * offset_m * (1.0 + s * s)


@dataclass(frozen=True)
class AllParams:
    eye: EyeParams = field(default_factory=EyeParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    sim: SimParams = field(default_factory=SimParams)
    port: PortParams = field(default_factory=PortParams)

    @classmethod
    def surgical(cls) -> AllParams:
        """The v1 plant: the surgical port (PortParams) and the literature's orbit (Simonsz
        1986 stiffness, Robinson 1964 bandwidth). ``AllParams()`` stays the v0 plant."""
        eye = replace(EyeParams(), orbital_stiffness_nm_per_rad=SURGICAL_ORBIT_STIFFNESS_NM_PER_RAD,
                      orbital_damping_nms_per_rad=SURGICAL_ORBIT_DAMPING_NMS_PER_RAD)
        return cls(eye=eye, port=PortParams(model="surgical"))
