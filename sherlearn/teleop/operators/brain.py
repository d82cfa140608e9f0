"""The shared brain of the simulated surgeons: perception delay, intentions per hand, tremor,
foot pedals; the modes (:mod:`~sherlearn.teleop.operators.bmat`,
:mod:`~sherlearn.teleop.operators.bmac`) turn its intentions into a nominal twist."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import state_index
from sherlearn.params import ARMS, CONTROL_DT_S
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.operators.human import HumanBrain
from sherlearn.teleop.operators.profiles import V1_MODES, PostureProfile
from sherlearn.teleop.scripted import pivot_twist
from sherlearn.teleop.tremor import Tremor, TremorConfig

Array = NDArray[np.float64]
Obs = dict[str, NDArray[np.float32]]
F32 = np.float32
_T = state_index("target_dx")
WORLDS = ("v0", "v1", "auto")
"""v0: the brain of the v0 datasets (its golden frames); v1: :mod:`.human`; auto: v1 where the
env that ``before_step`` gets is v1 (:func:`env_world`), v0 otherwise."""
_DEPTH = {"right": state_index("right_insertion_depth"), "left": state_index("left_insertion_depth")}


def _pivot(v_tip_b: Array, v_port_b: Array, depth: float) -> Array:
    """Body twist moving the tip at ``v_tip_b`` and the shaft point at the port at
    ``v_port_b`` (2,): :func:`pivot_twist` with unit gain on ``-v_port_b``."""
    return pivot_twist(v_tip_b, -np.asarray(v_port_b), depth, 1.0)


def env_world(env: Any) -> str:
    """``"v1"`` for a v1 environment (its ``version``, or its task's), else ``"v0"``."""
    env = getattr(env, "unwrapped", env)
    for obj in (env, getattr(env, "task", None), getattr(env, "config", None)):
        v = getattr(obj, "version", None)
        if isinstance(v, str):
            return "v1" if v == "v1" else "v0"
    report = getattr(getattr(env, "task", None), "report", None)
    return "v1" if callable(report) and report().get("version") == "v1" else "v0"


class OUProcess:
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
class Intent:
    v_b: Array  # (3,) intended tip velocity in the perceived {B}
    w_b: Array  # (3,) intended angular velocity in the perceived {B}
    rot_sb: Array  # perceived tool orientation


class SimulatedOperator:
    """Shared brain of both modes: perception delay, intentions, tremor, pedals."""

    mode: str = ""

    def __init__(self, profile: PostureProfile, seed: int, cruise_mps: float,
                 control_dt_s: float = CONTROL_DT_S, world: str = "v0", day: int = 0) -> None:
        if world not in WORLDS:
            raise ConfigError(f"unknown operator world {world!r}; choose one of: "
                              f"{', '.join(WORLDS)}")
        self.profile = profile
        self.world = world
        self.day = int(day)
        self.v1 = V1_MODES[self.mode]
        self.seed = self.surgeon_seed = int(seed)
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
        self._speed = OUProcess(p.speed_wobble, 0.5, self.dt, rng)
        self._pedal_ou = OUProcess(p.pedal_wobble, 0.7, self.dt, rng, dim=2)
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
        self._human: HumanBrain | None = HumanBrain(self) if self.world == "v1" else None
        self._reset_mode()

    def _reset_mode(self) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ the policy API
    def before_step(self, env: Any) -> None:
        """Advance the hands one tick and write their wrench and pedals into the env."""
        if self.world == "auto" and self._tick == 0 and env_world(env) == "v1":
            self._human = HumanBrain(self)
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
        if perceived is None:
            intents = None
        elif self._human is not None:
            cruise = self.cruise_mps * self.profile.v1_cruise_scale * \
                max(0.3, 1.0 + float(self._speed.step()[0]))
            intents = {a: Intent(*h) for a, h in self._human.intentions(perceived, cruise).items()}
        else:
            intents = self._intentions(perceived)
        self._move_hands(intents)
        self._prepared = True

    def _act(self, obs: Obs) -> Array:
        raise NotImplementedError

    def _move_hands(self, intents: dict[str, Intent] | None) -> None:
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

    def _intentions(self, obs: Obs) -> dict[str, Intent]:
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
        return {"right": Intent(right[:3], right[3:], rots["right"]),
                "left": Intent(left[:3], left[3:], rots["left"])}
