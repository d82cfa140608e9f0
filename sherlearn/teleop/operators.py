"""Simulated surgeons for the in-silico version of the paper's four conditions.

``make_operator(mode, posture, seed)`` returns a policy-like object: ``op(obs) -> (12,)`` nominal
twist, ``op.reset()``, and ``op.before_step(env)``, which writes the hand's wrench and the foot
pedals into ``env.handle_wrench`` / ``env.pedal`` (pass it to ``run_episode(before_step=...)``
so the dataset sees them). Everything it yields is the nominal twist that the environment
passes through the safety layer.

One tick of an operator::

    observations --reaction delay--> what the surgeon sees (target, tool pose, eye)
      -> intention per hand: tip towards the trial's current target (right), hold or re-orient
         the eye (left), pivot about the port, imperfectly                       {B}
      + tremor (6-12 Hz, posture RMS)      + foot pedals (posture: wobble, lapses)
      BMAT: hand -> stylus of a PHANTOM-like device (workspace, clutching) -> BmatArm -> twist
      BMAC: hand -> wrench on the handle (env.handle_wrench) -> BmacArm admittance -> twist

The surgeon does not feel the sclera force (the handle sensor is not sensitive enough, and the
PHANTOM gives no force feedback here); a slow, delayed correction of what it sees (the eye's
deformation, ``force_gain_mps_per_n``) stands for that. Its pivot is imperfect: a fraction
``pivot_leak`` of the tip's lateral motion also moves the shaft at the port. That leak, the
reaction delay, clutch engagements and pedal lapses are what give the AFC work to do.

Posture profiles (paper, Section IV): ``sitting`` has an armrest (less tremor, a steadier pivot,
steady pedals); ``standing`` has more tremor (182 um, the value the paper cites), a longer
reaction, a poorer pivot and poorer pedal handling (the user balances on the heels to press two
pedals and sometimes lets one slip, mostly the left one). These are model inputs chosen to
match the paper's observations, so "standing is worse" is built in, not discovered.

Seeding: ``seed`` fixes the operator (its individual speed and pivot skill); episode ``k`` after
construction draws its tremor, pedal and re-orientation noise from ``(seed, k)``, so a study of
N trials is reproducible from the seed; ``reset(seed=...)`` restarts that count.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import state_index
from sherlearn.params import ARMS
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.bmac import BmacArm, BmacConfig
from sherlearn.teleop.bmat import BmatArm, BmatConfig, PhantomSpec, SimulatedPhantom
from sherlearn.teleop.scripted import pivot_twist
from sherlearn.teleop.tremor import Tremor, TremorConfig

Array = NDArray[np.float64]
Obs = dict[str, NDArray[np.float32]]
F32 = np.float32
_T = state_index("target_dx")
_DEPTH = {"right": state_index("right_insertion_depth"), "left": state_index("left_insertion_depth")}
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
)
PROFILES = {"sitting": SITTING, "standing": STANDING}
CRUISE_MPS = {"bmat": 0.0017, "bmac": 0.0022}
"""Tip cruise speed per mode: teleoperation is slower (paper: 27.5 s BMAT vs 21.6 s BMAC)."""


def _pivot(v_tip_b: Array, v_port_b: Array, depth: float) -> Array:
    """Body twist moving the tip at ``v_tip_b`` and the shaft point at the port at
    ``v_port_b`` (2,): :func:`pivot_twist` with unit gain on ``-v_port_b``."""
    return pivot_twist(v_tip_b, -np.asarray(v_port_b), depth, 1.0)


class _OU:
    """Ornstein-Uhlenbeck process with std ``sigma`` and time constant ``tau_s``."""

    def __init__(self, sigma: float, tau_s: float, dt: float, rng: np.random.Generator,
                 dim: int = 1) -> None:
        self.a = math.exp(-dt / tau_s)
        self.b = sigma * math.sqrt(1.0 - self.a * self.a)
        self.rng = rng
        self.x = rng.standard_normal(dim) * sigma

    def step(self) -> Array:
        self.x = self.a * self.x + self.b * self.rng.standard_normal(self.x.shape)
        return self.x


@dataclass
class _Intent:
    v_b: Array  # (3,) intended tip velocity in the perceived {B}
    w_b: Array  # (3,) intended angular velocity in the perceived {B}
    rot_sb: Array  # perceived tool orientation


class SimulatedOperator:
    """Shared brain of both modes: perception delay, intentions, tremor, pedals."""

    mode: str = ""

    def __init__(self, profile: PostureProfile, seed: int, cruise_mps: float,
                 control_dt_s: float = 0.01) -> None:
        self.profile = profile
        self.seed = int(seed)
        self.dt = control_dt_s
        skill = np.random.default_rng([self.seed, 7919])
        self.cruise_mps = cruise_mps * float(skill.uniform(0.9, 1.1))
        self.pivot_leak = profile.pivot_leak * float(skill.uniform(0.85, 1.15))
        self._delay_steps = max(1, round(profile.reaction_delay_s / control_dt_s))
        self._episode = 0
        self.reset(seed=None, _advance=False)

    # ------------------------------------------------------------------ episode state
    def reset(self, seed: int | None = None, _advance: bool = True) -> None:
        """Start a new trial; ``seed`` restarts the operator's episode count at it."""
        if seed is not None:
            self.seed, self._episode = int(seed), 0
        elif _advance:
            self._episode += 1
        rng = np.random.default_rng([self.seed, self._episode])
        self.rng = rng
        p = self.profile
        tc = TremorConfig(rms_m=p.tremor_rms_m)
        self.tremor = {a: Tremor(tc, self.dt, rng) for a in ARMS}
        self._speed = _OU(p.speed_wobble, 0.5, self.dt, rng)
        self._pedal_ou = _OU(p.pedal_wobble, 0.7, self.dt, rng, dim=2)
        self._lapse_left = np.zeros(2)  # seconds of lapse left per pedal
        self._push_dir: Array = np.zeros(2)
        self._push_move_s = 0.0
        self._push_hold_s = 0.0
        self._next_push_s = float(rng.uniform(*p.reorient_every_s))
        self._buffer: deque[Obs] = deque(maxlen=self._delay_steps + 1)
        self._pedal_hist: deque[NDArray[np.float64]] = deque(maxlen=self._delay_steps + 1)
        self._tick = 0
        self._prepared = False
        self._hooked = False
        self.pedal: Array = np.full(2, p.pedal_press)
        self.wrench = np.zeros(12)
        self._reset_mode()

    def _reset_mode(self) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ the policy API
    def before_step(self, env: Any) -> None:
        """Advance the hands one tick and write their wrench and pedals into the env."""
        self._prepare()
        self._hooked = True
        env.handle_wrench[:] = self.wrench.astype(F32)
        env.pedal[:] = self.pedal.astype(F32)

    def __call__(self, obs: Obs) -> NDArray[np.float32]:
        if not self._prepared:
            self._prepare()
            self._hooked = False
        self._buffer.append(obs)
        twist = self._act(obs)
        self._prepared = False
        self._tick += 1
        return twist.astype(F32)

    def _prepare(self) -> None:
        perceived = self._buffer[0] if self._buffer else None
        self._step_pedals()
        intents = self._intentions(perceived) if perceived is not None else None
        self._move_hands(intents)
        self._prepared = True

    def _act(self, obs: Obs) -> Array:
        raise NotImplementedError

    def _move_hands(self, intents: dict[str, _Intent] | None) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ the brain
    @property
    def time_s(self) -> float:
        return self._tick * self.dt

    def _step_pedals(self) -> None:
        p = self.profile
        wob = self._pedal_ou.step()
        for i in range(2):
            if self._lapse_left[i] > 0:
                self._lapse_left[i] -= self.dt
            elif self.rng.random() < p.pedal_lapse_per_s[i] * self.dt:
                self._lapse_left[i] = p.pedal_lapse_s
        pedal = np.clip(p.pedal_press + wob, 0.0, 1.0)
        self.pedal = np.where(self._lapse_left > 0, p.pedal_lapse_level, pedal)
        self._pedal_hist.append(self.pedal.copy())

    def _left_port(self, force: Array) -> Array:
        """Port-point velocity (2,) of the left hand in {B} [m/s]: relax the sclera force, or
        re-orient the eye (move the port a set distance, hold it there, relax again)."""
        p = self.profile
        if self._push_move_s > 0:
            self._push_move_s -= self.dt
            return p.reorient_mps * self._push_dir
        if self._push_hold_s > 0:
            self._push_hold_s -= self.dt
            if self._push_hold_s <= 0:
                self._next_push_s = self.time_s + float(self.rng.uniform(*p.reorient_every_s))
            return np.zeros(2)
        if self.time_s >= self._next_push_s:
            ang = self.rng.uniform(0, 2 * np.pi)
            self._push_dir = np.array([math.cos(ang), math.sin(ang)])
            self._push_move_s = float(self.rng.uniform(*p.reorient_m)) / p.reorient_mps
            self._push_hold_s = float(self.rng.uniform(*p.reorient_hold_s))
            self._next_push_s = math.inf
        return -p.force_gain_mps_per_n * force

    def _intentions(self, obs: Obs) -> dict[str, _Intent]:
        p = self.profile
        state = obs["observation.state"].astype(float)
        force = obs["observation.sclera_force"].astype(float)
        pose = obs["observation.tip_pose"].astype(float)
        rots = {"right": quat_to_rot(pose[3:7]), "left": quat_to_rot(pose[10:14])}
        rel = state[_T:_T + 3]
        dist = float(np.linalg.norm(rel))
        cruise = self.cruise_mps * max(0.3, 1.0 + float(self._speed.step()[0]))
        speed = min(cruise, p.approach_gain_per_s * dist)
        v_s = rel / dist * speed if dist > 1e-9 else np.zeros(3)
        v_r = rots["right"].T @ v_s
        g = p.force_gain_mps_per_n
        # the surgeon's port law: relax the seen force, plus the leak of an imperfect pivot
        port_r = -g * force[:2] + self.pivot_leak * v_r[:2]
        right = _pivot(v_r, port_r, float(state[_DEPTH["right"]]))
        left = _pivot(np.zeros(3), self._left_port(force[2:]), float(state[_DEPTH["left"]]))
        return {"right": _Intent(right[:3], right[3:], rots["right"]),
                "left": _Intent(left[:3], left[3:], rots["left"])}


class BmatOperator(SimulatedOperator):
    """A surgeon on two PHANTOM-like devices: stylus motion, clutching, pedals (deadman)."""

    mode = "bmat"

    def __init__(self, profile: PostureProfile, seed: int, config: BmatConfig | None = None,
                 spec: PhantomSpec | None = None, control_dt_s: float = 0.01) -> None:
        self.config = config or BmatConfig()
        self.spec = spec or PhantomSpec()
        super().__init__(profile, seed, CRUISE_MPS["bmat"], control_dt_s)

    def _reset_mode(self) -> None:
        self.devices = {a: SimulatedPhantom(self.spec) for a in ARMS}
        self.arms = {a: BmatArm(self.config) for a in ARMS}
        self.clutch_state = {a: "engaged" for a in ARMS}
        self._clutch_t = {a: 0.0 for a in ARMS}
        self._residual: dict[str, Array] = {a: np.zeros(3) for a in ARMS}
        self._ang_tremor = {a: Tremor(TremorConfig(self.profile.tremor_rms_m / 0.08), self.dt,
                                      self.rng) for a in ARMS}
        self._prev_tremor = {a: self.tremor[a].step() for a in ARMS}
        self._prev_ang = {a: self._ang_tremor[a].step() for a in ARMS}
        self.clutches = 0

    def _move_hands(self, intents: dict[str, _Intent] | None) -> None:
        rot_so = np.asarray(self.config.device_to_base, dtype=float)
        k = np.asarray(self.config.scaling, dtype=float)
        for arm in ARMS:
            dev = self.devices[arm]
            d, a = self.tremor[arm].step(), self._ang_tremor[arm].step()
            v_t = (d - self._prev_tremor[arm]) / self.dt
            w_t = (a - self._prev_ang[arm]) / self.dt
            self._prev_tremor[arm], self._prev_ang[arm] = d, a
            state = self.clutch_state[arm]
            if state == "engaged":
                v_o = w_o = np.zeros(3)
                if intents is not None:
                    it = intents[arm]
                    r_os = rot_so.T @ it.rot_sb
                    v_o = r_os @ (it.v_b / np.maximum(k[:3], 1e-9))
                    w_o = r_os @ (it.w_b / np.maximum(k[3:], 1e-9))
                self._residual[arm] *= math.exp(-self.dt / 0.05)
                dev.move(v_o + v_t + self._residual[arm], w_o + w_t, self.dt)
                if dev.usage() > self.profile.clutch_usage:
                    self.clutch_state[arm], self._clutch_t[arm] = "release", 0.0
                    self.clutches += 1
            elif state == "release":  # button up, hand holds the stylus
                self._clutch_t[arm] += self.dt
                dev.move(v_t, w_t, self.dt)
                if self._clutch_t[arm] >= self.profile.clutch_release_s:
                    self.clutch_state[arm] = "reposition"
            else:  # reposition: carry the stylus back to the centre, then engage
                pos, rv = dev.position, dev.rotvec
                n = float(np.linalg.norm(pos))
                step = min(self.profile.reposition_mps, n / self.dt)
                v = -pos / n * step if n > 1e-9 else np.zeros(3)
                w = -rv / self.dt * min(1.0, 1.5 * self.dt / max(float(np.linalg.norm(rv)), 1e-9))
                dev.move(v + v_t, w, self.dt)
                if n < 0.002 and float(np.linalg.norm(dev.rotvec)) < 0.02:
                    self.clutch_state[arm] = "engaged"
                    direction = -pos / n if n > 1e-9 else np.zeros(3)
                    self._residual[arm] = (self.profile.engage_jerk * self.profile.reposition_mps
                                           * direction)

    def _act(self, obs: Obs) -> Array:
        pose = obs["observation.tip_pose"].astype(float)
        rots = {"right": quat_to_rot(pose[3:7]), "left": quat_to_rot(pose[10:14])}
        out = []
        for i, arm in enumerate(ARMS):
            engaged = self.clutch_state[arm] == "engaged"
            sample = self.devices[arm].sample(self.time_s, engaged, float(self.pedal[i]))
            out.append(self.arms[arm].update(sample, rots[arm]).twist)
        return np.concatenate(out)


class BmacOperator(SimulatedOperator):
    """A surgeon hand over hand on the two handles: wrench from intention, pedals."""

    mode = "bmac"

    def __init__(self, profile: PostureProfile, seed: int, config: BmacConfig | None = None,
                 control_dt_s: float = 0.01, max_force_n: float = 2.0) -> None:
        self.config = config or BmacConfig()
        self.max_force_n = max_force_n
        super().__init__(profile, seed, CRUISE_MPS["bmac"], control_dt_s)

    def _reset_mode(self) -> None:
        self.arms = {a: BmacArm(self.config, self.dt) for a in ARMS}

    def _move_hands(self, intents: dict[str, _Intent] | None) -> None:
        # The hand pushes for the speed it wants with the admittance it felt a reaction
        # delay ago (a stiffer robot gets pushed harder, then surges when the pedal returns).
        felt = self._pedal_hist[0] if self._pedal_hist else self.pedal
        wrench = np.zeros(12)
        for i, arm in enumerate(ARMS):
            tremor_f = self.profile.hand_stiffness_npm * self.tremor[arm].step()
            if intents is None:
                wrench[6 * i:6 * i + 3] = tremor_f
                continue
            adm = self.config.admittance(float(felt[i]))
            if not np.all(adm > 0):
                adm = self.config.admittance(self.profile.pedal_press)
            it = intents[arm]
            w = np.concatenate([it.v_b, it.w_b]) / adm
            f = w[:3]
            n = float(np.linalg.norm(f))
            if n > self.max_force_n:
                w[:3] *= self.max_force_n / n
            w[:3] += tremor_f
            wrench[6 * i:6 * i + 6] = w
        self.wrench = wrench

    def _act(self, obs: Obs) -> Array:
        if self._hooked:
            wrench = obs["observation.handle_wrench"].astype(float)
            pedal = obs["observation.pedal"].astype(float)
        else:
            wrench, pedal = self.wrench, self.pedal
        return np.concatenate([self.arms[a].step(wrench[6 * i:6 * i + 6], float(pedal[i]))
                               for i, a in enumerate(ARMS)])


def make_operator(mode: Literal["bmat", "bmac"] | str, posture: Literal["sitting", "standing"] | str,
                  seed: int, control_dt_s: float = 0.01, **profile_overrides: Any
                  ) -> BmatOperator | BmacOperator:
    """A simulated surgeon for one of the paper's four conditions.

    Args:
        mode: ``"bmat"`` (two PHANTOM-like devices) or ``"bmac"`` (hands on the handles).
        posture: ``"sitting"`` (armrest) or ``"standing"``.
        seed: the operator's seed (its skill and its per-trial noise).
        control_dt_s: the environment's control period [s].
        profile_overrides: fields of :class:`PostureProfile` to change (e.g. ``tremor_rms_m``).

    Returns:
        A policy: ``op(obs) -> (12,)``, ``op.reset()``, ``op.before_step(env)``.
    """
    if mode not in MODES:
        raise ConfigError(f"unknown teleoperation mode {mode!r}; choose one of: {', '.join(MODES)}")
    if posture not in PROFILES:
        raise ConfigError(f"unknown posture {posture!r}; choose one of: {', '.join(POSTURES)}")
    profile = PROFILES[posture]
    if profile_overrides:
        try:
            profile = replace(profile, **profile_overrides)
        except TypeError as err:
            raise ConfigError(f"unknown PostureProfile field in {sorted(profile_overrides)}: "
                              f"{err}") from None
    if mode == "bmat":
        return BmatOperator(profile, seed, control_dt_s=control_dt_s)
    return BmacOperator(profile, seed, control_dt_s=control_dt_s)
