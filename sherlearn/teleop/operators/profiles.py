"""The posture profiles of the simulated surgeon (paper, Section IV) and the modes' cruise
speeds; see :mod:`sherlearn.teleop.operators`."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

from sherlearn.errors import ConfigError

MODES = ("bmat", "bmac")
POSTURES = ("sitting", "standing")


@dataclass(frozen=True)
class PostureProfile:
    """How a surgeon in one posture moves (SI units). See the module docstring."""

    name: str
    tremor_rms_m: float
    """RMS of the hand's 3-D tremor displacement, 6-12 Hz (DESIGN.md §3: 50-200 um)."""
    reaction_delay_s: float
    """Visuomotor delay: the surgeon acts on what it saw this long ago (rounded to control
    ticks, plus the one tick between an observation and the next action)."""
    pivot_leak: float
    """Fraction of the tip's lateral velocity that also moves the shaft at the port."""
    force_gain_mps_per_n: float = 0.02
    """Port velocity per newton of (seen) sclera force: the surgeon's slow correction."""
    approach_gain_per_s: float = 3.0
    """Tip speed = min(cruise, gain * distance to the target)."""
    v1_approach_gain_per_s: float = 2.0
    """[E] the same in v1, into a pin (it slows down: no overshoot onto the retina)."""
    v1_hover_margin_m: float = 0.1e-3
    """[E] along a vessel it aims this much further from the retina than the path (inside the
    task's 0.3 mm reach tolerance): the margin a surgeon keeps against its own tremor."""
    v1_flow: float = 1.0
    """[E] approach gain factor towards a waypoint that is not a pin (it flows along)."""
    speed_wobble: float = 0.15
    """Relative std of the slow (0.5 s) variation of the cruise speed."""
    pedal_press: float = 0.85
    pedal_wobble: float = 0.03
    """Std of the slow variation of the pedal press (0..1)."""
    pedal_lapse_per_s: tuple[float, float] = (0.0, 0.0)
    """Rate of pedal lapses (the foot slips to ``pedal_lapse_level``), right and left pedal."""
    pedal_lapse_s: float = 0.4
    pedal_lapse_level: float = 0.3
    reorient_m: tuple[float, float] = (0.8e-3, 2.6e-3)
    """Left hand: how far it moves the shaft at the port to re-orient the eye, range [m]
    (the eye turns and loads both ports; ~1 mm is ~50-100 mN)."""
    reorient_mps: float = 1.0e-3
    """Speed of that move at the port [m/s]."""
    reorient_every_s: tuple[float, float] = (3.0, 6.0)
    reorient_hold_s: tuple[float, float] = (1.0, 2.5)
    """How long it holds the eye turned before letting the port relax again [s]."""
    clutch_usage: float = 0.6
    """BMAT: clutch once the stylus uses this fraction of its workspace (or gimbal) range."""
    clutch_release_s: float = 0.12
    reposition_mps: float = 0.15
    """BMAT: stylus speed while repositioning with the clutch open."""
    engage_jerk: float = 0.15
    """BMAT: fraction of the reposition velocity still in the hand when the clutch engages
    (the paper's force peaks "at the beginning of each clutching"); decays in 50 ms."""
    hand_stiffness_npm: float = 300.0
    """BMAC: tremor displacement -> tremor force on the handle."""
    # --- v1 only (world="v1", sherlearn.teleop.operators.human); v0 never reads these
    v1_cruise_scale: float = 1.0
    """v1 cruise speed = this x the mode's ``CRUISE_MPS`` (v1's layouts reach the periphery)."""
    v1_bandwidth_hz: float = 4.0
    """[E] corner of the low-pass on the intentions (voluntary movement is under ~2 Hz)."""
    v1_leak_scale: float = 0.6
    """[E] v1 pivot leak = this x ``pivot_leak`` (x the operator's skill, day and trial)."""
    v1_perception_tau_s: float = 0.3
    """[E] time constant of the sclera load as the surgeon sees it (eye deformation)."""
    v1_deadband_n: float = 0.03
    """[E] seen load it does not correct [N]."""
    v1_lapse_per_s: float = 0.05
    """[E] rate of attention lapses (its load correction stops) [1/s]."""
    v1_lapse_s: tuple[float, float] = (0.8, 2.0)
    v1_jerk_per_s: float = 0.06
    """[E] rate of fast un-pivoted moves (the whole shaft shifts) [1/s]."""
    v1_jerk_s: tuple[float, float] = (0.2, 0.4)
    v1_jerk_mps: tuple[float, float] = (5e-3, 15e-3)
    """[E] speed of the shaft at the port in such a move [m/s]."""
    v1_right_carry: float = 0.6
    """[E] how much of the eye's turn the right hand follows (the left hand leads it)."""
    v1_jerk_left: float = 0.35
    """[E] share of those moves made by the left (non-dominant) hand."""
    v1_jerk_tip: float = 0.3
    """[E] fraction of that move that the tip makes too."""
    v1_turn_dps: float = 3.0
    """[E] the fastest the left hand turns the eye [deg/s] (slow enough that the right tip,
    a reaction delay behind, keeps its gap to the turning retina)."""
    day_sd: float = 0.15
    """[E] log-normal SD of the per-day factor on the leak, dead band, lapse and jerk rates."""
    trial_sd: float = 0.12
    """[E] log-normal SD of the per-trial factor on the same (and the left hand's load cap)."""

    def __post_init__(self) -> None:
        if not 0 <= self.tremor_rms_m < 1e-3:
            raise ConfigError("PostureProfile.tremor_rms_m must be in [0, 1 mm)")
        if self.reaction_delay_s < 0 or self.pivot_leak < 0:
            raise ConfigError("PostureProfile.reaction_delay_s and pivot_leak must be >= 0")


SITTING = PostureProfile("sitting", tremor_rms_m=80e-6, reaction_delay_s=0.15, pivot_leak=0.55,
                         engage_jerk=0.25)
STANDING = PostureProfile(
    "standing", tremor_rms_m=182e-6, reaction_delay_s=0.2, pivot_leak=0.75,
    force_gain_mps_per_n=0.015, speed_wobble=0.25, pedal_wobble=0.08,
    pedal_lapse_per_s=(0.04, 0.12), engage_jerk=0.4, reorient_m=(1.0e-3, 3.2e-3),
    v1_lapse_per_s=0.08, v1_jerk_per_s=0.12, v1_jerk_mps=(8e-3, 20e-3),
)


@dataclass(frozen=True)
class ModeV1:
    """v1: what differs between the modes for the left hand (it turns the eye)."""

    turn_cap_n: float
    """[E] seen left-hand load beyond which it turns the eye no further [N]."""


V1_MODES = MappingProxyType({"bmat": ModeV1(turn_cap_n=0.11), "bmac": ModeV1(turn_cap_n=0.14)})
PROFILES = MappingProxyType({"sitting": SITTING, "standing": STANDING})
CRUISE_MPS = MappingProxyType({"bmat": 0.0017, "bmac": 0.0022})
"""Tip cruise speed per mode: teleoperation is slower (paper: 27.5 s BMAT vs 21.6 s BMAC)."""
