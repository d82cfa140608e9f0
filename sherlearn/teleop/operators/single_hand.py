"""The real logs' protocol: one hand on the right handle, cooperative, no force control.

The nine SHER robot logs (``../shared/data/sher_robot_logs``, JHU 2017, "Simple Task") come
from a single-arm cooperative experiment: the surgeon holds the right tool's handle, the
admittance law moves the robot, nothing limits the sclera force. Read off the logs (force and
the stages against time): ~2-3 s still, the tool outside the eye; a slow insertion (the Z stage
travels 20-27 mm in ~5-8 s, the force rising with depth); work at depth ending in the trial's
force peak (217-352 mN, a ~1 s rise, then a drop of ~200 mN in a few tenths of a second); a
withdrawal over ~2-3 s (the force falls with the depth); still again; 15-21 s in all, about
half of it in the eye.

This operator follows that protocol on the simulated pair, through the same admittance arm as
BMAC (:class:`~sherlearn.teleop.bmac.BmacArm`: the hand's wrench is what it writes). The left
arm is held (no wrench, pedal up). Why the force builds: without a remote centre of motion the
hand moves the *handle*; the shaft does not pivot about the port. Two such motions:

- the hand pushes the tool in along a line ``misalign_rad`` off the shaft, so the whole tool
  also translates sideways by that angle times the distance inserted (the force grows with
  depth, and falls again on the way out, along the same line);
- the work at depth is a lateral move of the tip by ``sweep_m`` of which a fraction
  ``pivot_leak`` also moves the shaft at the port (1 = a pure translation of the handle), then a
  fast release that takes back ``release_frac`` of the lateral offset.

Human-like: minimum-jerk movements, the hand's bandwidth (``hand_cutoff_hz``), tremor on the
handle, a wobbling speed, per-trial draws of every duration and amplitude. Open loop: the
surgeon does not feel the sclera force through a stiff cooperative robot; it watches the depth.

Parameters: [E] estimate, [I] inferred from the logs' kinematics and timing, [F] fitted to one
real-log statistic (``sherlearn calibrate`` prints which; the others are then predictions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.features import state_index
from sherlearn.params import CONTROL_DT_S
from sherlearn.teleop.bmac import BmacArm, BmacConfig
from sherlearn.teleop.operators.brain import OUProcess
from sherlearn.teleop.scripted import pivot_twist
from sherlearn.teleop.tremor import Tremor, TremorConfig

Array = NDArray[np.float64]
Range = tuple[float, float]
_DEPTH = state_index("right_insertion_depth")


@dataclass(frozen=True)
class SingleHandProfile:
    """One surgeon doing the logs' protocol (SI units; ranges are per-trial uniform draws)."""

    idle_before_s: Range = (1.5, 3.0)
    """[I] still, tool outside the eye, before the insertion (logs: 2-3 s)."""
    start_depth_m: Range = (2.0e-3, 3.5e-3)
    """[E] the sim cannot take the tool out of the port: it starts just inside it."""
    retract_mps: float = 6e-3
    """[E] setup at the start of the still phase: home depth -> start depth along the shaft."""
    deep_depth_m: Range = (16.5e-3, 18.5e-3)
    """[I] depth at the end of the insertion: the logs' Z stage travels 20-27 mm, the first
    third outside the eye; the sim's retina is ~22 mm along the shaft from the port."""
    insert_s: Range = (4.5, 6.5)
    """[I] insertion time (logs: force rising over ~4-6 s)."""
    misalign_rad: float = 0.13
    """[F] angle between the hand's insertion line and the shaft, mean: fitted to the logs'
    in-eye mean (90 mN) on the surgical plant (``sherlearn calibrate --fit``)."""
    drift_dir_rad: float = 0.0
    """[E] direction of that sideways drift in {B} (the logs' stages move the same way trial
    after trial: one surgeon, one habit); NaN: drawn once per surgeon from its seed. The
    surgical plant is ~3x stiffer along x_B than along y_B (the same drift gives a 450 vs
    150 mN peak): 0 is the stiff extreme, where the force is least sensitive to the angle;
    the fitted amplitudes hold for it."""
    drift_dir_sd_rad: float = 0.3
    """[E] its per-trial spread (normal)."""
    misalign_sd: float = 0.12
    """[F] its per-trial relative spread (log-normal; with sweep_sd, fitted to the SD of the
    per-trial max, 43 mN)."""
    hold_s: Range = (0.3, 1.0)
    """[I] at depth before the work move."""
    sweep_m: float = 1.12e-3
    """[F] lateral tip move of the work at depth, mean: fitted to the logs' mean per-trial max
    (310 mN) on the surgical plant (``sherlearn calibrate --fit``)."""
    sweep_sd: float = 0.12
    """[F] its per-trial relative spread (log-normal; see misalign_sd)."""
    sweep_turn_rad: float = 0.5
    """[E] the work move's direction: the insertion drift's, turned by up to this much."""
    pivot_leak: float = 0.9
    """[E] fraction of the tip's lateral move that the shaft at the port makes too (no RCM)."""
    sweep_s: Range = (0.7, 1.4)
    """[I] the rise to the peak (logs: ~1 s)."""
    release_s: Range = (0.15, 0.35)
    """[I] the fast drop after the peak (logs: ~200 mN in 0.1-0.3 s)."""
    release_frac: Range = (0.45, 0.7)
    """[I] share of the lateral offset the release takes back (logs: peak -> ~100 mN)."""
    withdraw_s: Range = (2.0, 3.2)
    """[I] withdrawal time (logs: force back to zero in ~2-3 s)."""
    trial_s: Range = (15.0, 21.0)
    """[I] the logs' length."""
    pedal: float = 0.7
    """[I] the logs' Pedal1 reads 50-94 (% pressed) while moving."""
    hand_cutoff_hz: float = 3.0
    """[E] bandwidth of deliberate hand motion (a first-order low-pass on the intended twist)."""
    tremor_rms_m: float = 80e-6
    """[V] 50-200 um RMS (DESIGN.md section 3); armrest-level, as the paper's sitting posture."""
    hand_stiffness_npm: float = 300.0
    """[E] tremor displacement -> tremor force on the handle (as BMAC's operator)."""
    speed_wobble: float = 0.1
    """[E] relative std of the slow (0.5 s) variation of the insertion speed."""
    wander_m: float = 0.3e-3
    """[E] std of the hand's slow lateral wander of the handle while in the eye (un-pivoted)."""
    wander_tau_s: float = 0.6
    """[E] its time constant (smoothed over ~0.15 s: a hand's sub-movements)."""
    settle_s: float = 0.6
    """[E] after the withdrawal: time constant of bringing the shaft back to the port's centre
    and the depth back to the start, a stand-in for the tool leaving the eye (the sim's port
    holds the shaft)."""
    max_force_n: float = 6.0
    """[E] most force a hand puts on the handle."""


@dataclass
class Segment:
    """One movement: from ``t0`` for ``dur`` seconds, a minimum-jerk path of ``delta``
    (insertion [m] and lateral tip / port offsets (2,) [m] in {B})."""

    t0: float
    dur: float
    insert: float = 0.0
    tip: Array = field(default_factory=lambda: np.zeros(2))
    port: Array = field(default_factory=lambda: np.zeros(2))


def min_jerk_rate(tau: float) -> float:
    """d/dtau of the minimum-jerk path 10 tau^3 - 15 tau^4 + 6 tau^5 (0 outside [0, 1])."""
    if not 0.0 <= tau <= 1.0:
        return 0.0
    return 30.0 * tau**2 - 60.0 * tau**3 + 30.0 * tau**4


def _pivot(v_tip_b: Array, v_port_b: Array, depth: float) -> Array:
    """Body twist moving the tip at ``v_tip_b`` (3,) and the shaft at the port at ``v_port_b``
    (2,), both in {B}."""
    return pivot_twist(v_tip_b, -np.asarray(v_port_b), depth, 1.0)


class SingleHandOperator:
    """The logs' protocol on the right handle: ``op(obs) -> (12,)`` twist, ``reset(seed=...)``,
    ``before_step(env)``; ``duration_s`` is this trial's length (the caller runs that long)."""

    mode = "bmac"

    def __init__(self, profile: SingleHandProfile | None = None, seed: int = 0,
                 control_dt_s: float = CONTROL_DT_S, config: BmacConfig | None = None) -> None:
        self.profile = profile or SingleHandProfile()
        self.dt = control_dt_s
        self.config = config or BmacConfig()
        self.seed, self._episode = int(seed), 0
        self._habit()
        self.reset(seed=None, _advance=False)

    def _habit(self) -> None:
        """What stays across this surgeon's trials (from its seed): the drift's direction."""
        d = self.profile.drift_dir_rad
        skill = np.random.default_rng([self.seed, 7919])
        self.drift_dir_rad = float(skill.uniform(0.0, 2.0 * math.pi)) if math.isnan(d) else d

    def reset(self, seed: int | None = None, _advance: bool = True) -> None:
        """A new trial: every duration and amplitude drawn from ``(seed, trial count)``."""
        if seed is not None:
            self.seed, self._episode = int(seed), 0
            self._habit()
        elif _advance:
            self._episode += 1
        self.rng = rng = np.random.default_rng([self.seed, self._episode, 4111])
        p = self.profile
        self.arm = BmacArm(self.config, self.dt)
        self.tremor = Tremor(TremorConfig(rms_m=p.tremor_rms_m), self.dt, rng)
        self._speed = OUProcess(p.speed_wobble, 0.5, self.dt, rng)
        self._wander = OUProcess(p.wander_m, p.wander_tau_s, self.dt, rng, dim=2)
        self._wander_s: Array = np.zeros(2)
        self._end_s = math.inf
        self._hand = np.zeros(6)
        self._tick = 0
        self._segments: list[Segment] = []
        self._start_depth = float(rng.uniform(*p.start_depth_m))
        self._deep = float(rng.uniform(*p.deep_depth_m))
        self.duration_s = float(rng.uniform(*p.trial_s))
        self._idle_s = float(rng.uniform(*p.idle_before_s))
        self.wrench: Array = np.zeros(12)
        self.pedal = np.array([p.pedal, 0.0])

    # ------------------------------------------------------------------ the protocol
    def _plan(self, depth: float) -> None:
        """The trial's movements, from the depth reached at the end of the still phase."""
        p, rng, t = self.profile, self.rng, self._idle_s
        ins = max(self._deep - depth, 0.0)
        ang = self.drift_dir_rad + p.drift_dir_sd_rad * float(rng.standard_normal())
        e = np.array([math.cos(ang), math.sin(ang)])
        drift = p.misalign_rad * float(rng.lognormal(0.0, p.misalign_sd)) * ins * e
        t_in = float(rng.uniform(*p.insert_s))
        segs = [Segment(t, t_in, ins, drift, drift.copy())]
        t += t_in + float(rng.uniform(*p.hold_s))
        turn = rng.uniform(-p.sweep_turn_rad, p.sweep_turn_rad)
        e2 = np.array([math.cos(ang + turn), math.sin(ang + turn)])
        sweep = p.sweep_m * float(rng.lognormal(0.0, p.sweep_sd)) * e2
        t_sw = float(rng.uniform(*p.sweep_s))
        segs.append(Segment(t, t_sw, 0.0, sweep, p.pivot_leak * sweep))
        t += t_sw
        back = float(rng.uniform(*p.release_frac))
        port_now = drift + p.pivot_leak * sweep
        segs.append(Segment(t, float(rng.uniform(*p.release_s)), 0.0, -back * (drift + sweep),
                            -back * port_now))
        t += segs[-1].dur
        rest_tip, rest_port = (1 - back) * (drift + sweep), (1 - back) * port_now
        segs.append(Segment(t, float(rng.uniform(*p.withdraw_s)), -ins, -rest_tip, -rest_port))
        self._segments = segs
        self._end_s = t + segs[-1].dur

    def _intent(self, t: float, depth: float, force: Array) -> Array:
        """Intended body twist (6,) of the right tool at time ``t``."""
        p = self.profile
        if t < self._idle_s or t > self._end_s:  # still: outside the eye (see settle_s)
            excess = depth - self._start_depth
            v = -min(p.retract_mps, max(excess, 0.0) / p.settle_s)
            port = np.zeros(2) if t < self._idle_s else -force * self._settle_gain()
            return np.asarray(_pivot(np.array([*port, v]), port, depth), dtype=float)
        if not self._segments:
            self._plan(depth)
        v_tip, v_port = np.zeros(3), np.zeros(2)
        for s in self._segments:
            r = min_jerk_rate((t - s.t0) / s.dur) / s.dur
            v_tip[2] += s.insert * r
            v_tip[:2] += s.tip * r
            v_port += s.port * r
        v_tip[2] *= max(0.3, 1.0 + float(self._speed.step()[0]))
        wander = self._wander_rate()
        return np.asarray(_pivot(v_tip + np.array([*wander, 0.0]), v_port + wander, depth),
                          dtype=float)

    def _wander_rate(self) -> Array:
        """Velocity (2,) of the hand's lateral wander: an OU offset smoothed over 0.15 s."""
        target = self._wander.step()
        rate = (target - self._wander_s) / 0.15
        self._wander_s = self._wander_s + rate * self.dt
        return np.asarray(rate, dtype=float)

    def _settle_gain(self) -> float:
        """Port velocity per newton while settling [m/(s N)]: the lateral offset of a port of
        ~50 N/m (port and orbit in series) decays with ``settle_s``."""
        return 1.0 / (50.0 * self.profile.settle_s)

    # ------------------------------------------------------------------ the policy API
    def before_step(self, env: Any) -> None:
        """Write the hand's wrench and the pedals into the env (what the dataset sees)."""
        env.handle_wrench[:] = self.wrench.astype(np.float32)
        env.pedal[:] = self.pedal.astype(np.float32)

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        p = self.profile
        t = self._tick * self.dt
        self._tick += 1
        depth = float(obs["observation.state"][_DEPTH])
        seen = np.nan_to_num(obs["observation.sclera_force"][:2].astype(float))
        intent = self._intent(t, depth if math.isfinite(depth) else self._start_depth, seen)
        a = 1.0 - math.exp(-2.0 * math.pi * p.hand_cutoff_hz * self.dt)
        self._hand += a * (intent - self._hand)
        adm = self.config.admittance(float(self.pedal[0]))
        w = self._hand / adm
        n = float(np.linalg.norm(w[:3]))
        if n > p.max_force_n:
            w[:3] *= p.max_force_n / n
        w[:3] += p.hand_stiffness_npm * self.tremor.step()
        self.wrench = np.concatenate([w, np.zeros(6)])
        right = self.arm.step(w, float(self.pedal[0]))
        return np.concatenate([right, np.zeros(6)]).astype(np.float32)
