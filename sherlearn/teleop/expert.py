"""The scripted expert: a demonstrator that moves as a skilled human could (issue 15, item 4).

Unlike :class:`~sherlearn.teleop.scripted.ScriptedSurgeon` (kept as it is for the v0 datasets),
which nulls the raw FBG reading every tick with a high gain (a reflex on 0.3 mN of sensor
noise no human has, holding ~3 mN), the expert:

- moves the right (dominant) tip towards the trial's current target at a human cruise speed,
  through a critically damped second-order low-pass (``bandwidth_hz``): its commands are
  smooth and band-limited (:func:`power_below` measures it);
- pivots imperfectly (``pivot_leak``: part of the tip's lateral motion also moves the shaft
  at the port) and corrects the sclera load only as a human sees it: the force low-passed
  (``perception_tau_s``, the eye's visible deformation), outside a dead band
  (``deadband_n``), with a slow gain; its forces are in the human range (tens of mN);
- turns the eye with the left (non-dominant) tool so that the current target comes into the
  microscope's view (within ``view_half_angle_rad`` of the visual axis, seen from the eye's
  centre), up to a left-hand load it will not exceed (``turn_force_cap_n``), and lets the eye
  relax when the target is in view.

It acts from the observation alone, plus the setup's fixed geometry (:class:`Setup`: where the
robots' bases stand relative to the eye, what a surgeon knows of the room). World frame: eye
centre at the origin, visual axis +z towards the microscope (sherlearn/assets/scene.xml).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sherlearn.features import state_index
from sherlearn.params import CONTROL_DT_S
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.scripted import pivot_twist

Array = NDArray[np.float64]
F32 = np.float32
_T = state_index("target_dx")
_TIP = {"right": state_index("right_tip_px"), "left": state_index("left_tip_px")}
_DEPTH = {"right": state_index("right_insertion_depth"), "left": state_index("left_insertion_depth")}


@dataclass(frozen=True)
class Setup:
    """The fixed room geometry: each robot's base frame {S} in the world (eye centre at the
    origin). [V] sherlearn/assets/scene.xml (right_mount, left_mount; the left base is turned
    180 deg about z); tests/test_expert.py checks them against the simulated pair."""

    right_base_m: tuple[float, float, float] = (0.0287761, 0.0, -0.00460622)
    left_base_m: tuple[float, float, float] = (-0.0287761, 0.0, -0.00460622)
    right_yaw_rad: float = 0.0
    left_yaw_rad: float = math.pi

    def rot(self, arm: str) -> Array:
        """Rotation {S} -> world of ``arm``."""
        a = self.right_yaw_rad if arm == "right" else self.left_yaw_rad
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_world(self, arm: str, p_s: Array) -> Array:
        base = self.right_base_m if arm == "right" else self.left_base_m
        return np.asarray(self.rot(arm) @ p_s + np.asarray(base))


@dataclass(frozen=True)
class ExpertConfig:
    """The expert's parameters (SI). [E]: estimates of a skilled surgeon, not fitted."""

    cruise_mps: float = 0.0025
    """[I] tip speed along the path; real SHER logs: stage speed p50 3.6 mm/s (issue 15)."""
    approach_gain_per_s: float = 2.5
    """[E] tip speed = min(cruise, gain * distance to the target): slows into each waypoint."""
    bandwidth_hz: float = 1.2
    """[E] corner of the second-order low-pass on every command (voluntary human movement is
    mostly under 2 Hz; tremor, 6-12 Hz, is what a skilled hand on a cooperative robot damps)."""
    pivot_leak: float = 0.35
    """[E] fraction of the tip's lateral velocity that also moves the shaft at the port."""
    perception_tau_s: float = 0.3
    """[E] time constant of what the surgeon sees of the sclera load (eye deformation)."""
    deadband_n: float = 0.04
    """[E] load it does not correct (it cannot see it): 40 mN."""
    force_gain_mps_per_n: float = 0.02
    """[E] port velocity per newton beyond the dead band: 100 mN -> 2 mm/s (slow)."""
    view_half_angle_rad: float = math.radians(35.0)
    """The target is in view within this angle of the visual axis, seen from the eye centre
    (aim: 2 deg inside it): v1's view rule, sherlearn.env.layout.LayoutConfig [E] there."""
    turn_rate_radps: float = math.radians(6.0)
    """[E] the fastest the left hand turns the eye."""
    turn_force_cap_n: float = 0.10
    """[E] left-hand load (seen) beyond which it turns the eye no further."""
    max_turn_rad: float = math.radians(14.0)
    """[V] stay inside the 15 deg safe rotation (DESIGN.md §3); the target's angle is the cue."""
    retina_radius_m: float = 0.011
    """[V] EyeParams.retina_radius_m (v0)."""


class LowPass2:
    """Critically damped second-order low-pass of a vector, corner ``f_hz``, per tick ``dt``."""

    def __init__(self, f_hz: float, dt: float, dim: int) -> None:
        self.a = math.exp(-2.0 * math.pi * f_hz * dt)
        self.y1: Array = np.zeros(dim)
        self.y2: Array = np.zeros(dim)

    def step(self, x: Array) -> Array:
        self.y1 = self.a * self.y1 + (1.0 - self.a) * x
        self.y2 = self.a * self.y2 + (1.0 - self.a) * self.y1
        return self.y2


def deadband(f: Array, width: float) -> Array:
    """``f`` shrunk by ``width`` in magnitude (zero inside the band)."""
    n = float(np.linalg.norm(f))
    return f * (1.0 - width / n) if n > width else np.zeros_like(f)


@dataclass
class ScriptedExpert:
    """Callable policy: observation dict -> nominal 12-D twist (float32). Deterministic."""

    config: ExpertConfig = field(default_factory=ExpertConfig)
    setup: Setup = field(default_factory=Setup)
    control_dt_s: float = CONTROL_DT_S

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        c, dt = self.config, self.control_dt_s
        self._cmd = LowPass2(c.bandwidth_hz, dt, 12)
        self._seen = np.zeros(4)
        self._k_seen = 1.0 - math.exp(-dt / c.perception_tau_s)
        self.turning = False
        self._excess = 0.0

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        state = obs["observation.state"].astype(float)
        pose = obs["observation.tip_pose"].astype(float)
        self._seen += self._k_seen * (obs["observation.sclera_force"].astype(float) - self._seen)
        rots = {"right": quat_to_rot(pose[3:7]), "left": quat_to_rot(pose[10:14])}
        omega = self.turn_omega(state)
        right = self._right(state, rots["right"]) + self.rigid(state, "right", rots["right"], omega)
        left = self.hold_left(state) + self.rigid(state, "left", rots["left"], omega)
        return self._cmd.step(np.concatenate([right, left])).astype(F32)

    def _right(self, state: Array, rot_sb: Array) -> Array:
        c = self.config
        rel = state[_T:_T + 3]
        dist = float(np.linalg.norm(rel))
        speed = min(c.cruise_mps, c.approach_gain_per_s * dist)
        v_s = rel / dist * speed if dist > 1e-9 else np.zeros(3)
        v_b = rot_sb.T @ v_s
        port = -c.force_gain_mps_per_n * deadband(self._seen[:2], c.deadband_n)
        port = port + c.pivot_leak * v_b[:2]
        return pivot_twist(v_b, -port, float(state[_DEPTH["right"]]), 1.0)

    def target_angle(self, state: Array) -> tuple[float, Array]:
        """The current target's angle from the visual axis (seen from the eye centre) and the
        unit axis about which turning the eye brings it towards the axis (world)."""
        p_t = self.setup.to_world("right", state[_TIP["right"]:_TIP["right"] + 3]
                                  + state[_T:_T + 3])
        n = np.linalg.norm(p_t)
        if n < 1e-6:
            return 0.0, np.zeros(3)
        u = p_t / n
        pole = np.array([0.0, 0.0, -1.0])
        ax = np.cross(u, pole)
        s = float(np.linalg.norm(ax))
        ang = math.atan2(s, float(u @ pole))
        return ang, (ax / s if s > 1e-9 else np.zeros(3))

    def turn_omega(self, state: Array) -> Array:
        """The eye rotation rate (world) the hands make: towards bringing the target 2 deg
        inside the view, while the loads it sees stay under ``turn_force_cap_n``."""
        c = self.config
        ang, axis = self.target_angle(state)
        excess = ang - (c.view_half_angle_rad - math.radians(2.0))
        load = float(np.max(np.hypot(self._seen[0::2], self._seen[1::2])))
        self.turning = excess > 0 and load < c.turn_force_cap_n
        self._excess = excess
        return axis * min(c.turn_rate_radps, 2.0 * excess) if self.turning else np.zeros(3)

    def rigid(self, state: Array, arm: str, rot_sb: Array, omega_w: Array) -> Array:
        """Body twist that carries ``arm``'s tool with the eye turning at ``omega_w`` about its
        centre (tip and port together, so both ports push the eye; no roll on a SHER)."""
        if not np.any(omega_w):
            return np.zeros(6)
        r = self.setup.rot(arm)
        tip_w = self.setup.to_world(arm, state[_TIP[arm]:_TIP[arm] + 3])
        v_b = rot_sb.T @ (r.T @ np.cross(omega_w, tip_w))
        w_b = rot_sb.T @ (r.T @ omega_w)
        w_b[2] = 0.0
        return np.concatenate([v_b, w_b])

    def hold_left(self, state: Array) -> Array:
        """The left hand holds the eye where it is while the target is in view (no reflex) and
        lets it relax only once the target is well inside (3 deg of hysteresis)."""
        c = self.config
        excess = self._excess
        band = c.turn_force_cap_n if excess > -math.radians(3.0) else c.deadband_n
        relax = -c.force_gain_mps_per_n * deadband(self._seen[2:], band)
        return pivot_twist(np.zeros(3), -relax, float(state[_DEPTH["left"]]), 1.0)


def power_below(actions: NDArray[np.floating], dt_s: float, f_hz: float = 5.0,
                detrend: bool = True) -> float:
    """Fraction of the command power (all channels) below ``f_hz``: the one-sided periodogram
    of each channel of ``actions`` (T, n), summed. ``detrend``: remove each channel's mean
    first (the power of the command's variation, the stricter figure)."""
    a = np.asarray(actions, dtype=float)
    if detrend:
        a = a - a.mean(axis=0)
    spec = np.abs(np.fft.rfft(a, axis=0)) ** 2
    freqs = np.fft.rfftfreq(a.shape[0], dt_s)
    total = float(spec.sum())
    return float(spec[freqs < f_hz].sum()) / total if total > 0 else 1.0
