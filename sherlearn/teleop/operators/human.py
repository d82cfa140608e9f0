"""The v1 brain of the simulated surgeons: intentions like a human's (issue 15, item 4).

Chosen with ``world="v1"`` (:func:`~sherlearn.teleop.operators.make_operator`); the v0 brain
(:meth:`SimulatedOperator._intentions`) stays as it was, so the v0 golden frames do not move.
On top of the v0 surgeon's delay, tremor, pedals and clutching, per tick and per hand::

    what it saw a reaction delay ago
      -> right: tip towards the target (cruise, wobble), a leaky pivot, and the sclera load
         corrected only as seen (low-passed, outside a dead band, slowly)
         + lapses (the correction stops: eyes on the vessel, not the eye)
         + fast un-pivoted moves (the whole shaft shifts: the port is dragged)
      -> left: turn the eye until the target is in view (the expert's law,
         :mod:`sherlearn.teleop.expert`), up to the load it accepts, hold it, relax
      -> second-order low-pass (``v1_bandwidth_hz``): voluntary motion is band-limited

Variability: the surgeon's skill (from its seed, as in v0), a per-day draw (skill, fatigue:
``day_sd``) and a per-trial draw (``trial_sd``) scale its pivot leak, dead band, lapse and
jerk rates. The day of a trial is the operator's ``day`` or, unset, ``(seed % 10000) // 10
% 5 + 1`` (the study's seeds: ten trials a day).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.features import state_index
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.expert import ExpertConfig, LowPass2, ScriptedExpert, deadband
from sherlearn.teleop.scripted import pivot_twist

Array = NDArray[np.float64]
Obs = dict[str, NDArray[np.float32]]
Hands = dict[str, tuple[Array, Array, Array]]
"""Per arm: intended tip velocity and angular velocity in the perceived {B}, and the
perceived tool orientation (the brain's ``Intent``)."""
_T = state_index("target_dx")
_TIP = {"right": state_index("right_tip_px"), "left": state_index("left_tip_px")}
_DEPTH = {"right": state_index("right_insertion_depth"), "left": state_index("left_insertion_depth")}


def trial_day(seed: int, day: int) -> int:
    """The paper's day (1-5) of a trial: ``day`` if set, else from the study's seed."""
    return day if day > 0 else (abs(int(seed)) % 10000) // 10 % 5 + 1


class HumanBrain:
    """Per-trial state of the v1 intentions of one operator (``op``)."""

    def __init__(self, op: Any) -> None:
        """``op``: the :class:`~sherlearn.teleop.operators.brain.SimulatedOperator`."""
        p, v = op.profile, op.v1
        self.op = op
        day = trial_day(op.seed, op.day)
        day_rng = np.random.default_rng([op.surgeon_seed, day, 1515])
        rng = np.random.default_rng([op.seed, op._episode, 1515])
        self.rng = rng
        day_f = float(np.exp(day_rng.normal(0.0, p.day_sd)))
        trial_f = float(np.exp(rng.normal(0.0, p.trial_sd)))
        self.skill = day_f * trial_f  # > 1: a worse day / trial
        self.leak = op.pivot_leak * p.v1_leak_scale * self.skill
        self.deadband_n = p.v1_deadband_n * self.skill
        self.lapse_rate = p.v1_lapse_per_s * self.skill
        self.jerk_rate = p.v1_jerk_per_s * self.skill
        self.turn_cap_n = v.turn_cap_n * float(np.exp(rng.normal(0.0, p.trial_sd)))
        dt = op.dt
        self.filt = LowPass2(p.v1_bandwidth_hz, dt, 12)
        self.seen = np.zeros(4)
        self.k_seen = 1.0 - math.exp(-dt / p.v1_perception_tau_s)
        self.lapse_s = 0.0
        self.jerk_s = 0.0
        self.jerk_v: Array = np.zeros(2)
        self.jerk_arm = "right"
        turn = replace(ExpertConfig(), turn_force_cap_n=self.turn_cap_n,
                       turn_rate_radps=math.radians(p.v1_turn_dps))
        self.eye = ScriptedExpert(turn, control_dt_s=dt)

    def _events(self) -> None:
        p, dt = self.op.profile, self.op.dt
        self.lapse_s = max(0.0, self.lapse_s - dt)
        self.jerk_s = max(0.0, self.jerk_s - dt)
        if self.lapse_s <= 0 and self.rng.random() < self.lapse_rate * dt:
            self.lapse_s = float(self.rng.uniform(*p.v1_lapse_s))
        if self.jerk_s <= 0 and self.rng.random() < self.jerk_rate * dt:
            self.jerk_s = float(self.rng.uniform(*p.v1_jerk_s))
            ang = self.rng.uniform(0.0, 2.0 * math.pi)
            speed = float(self.rng.uniform(*p.v1_jerk_mps))
            self.jerk_v = speed * np.array([math.cos(ang), math.sin(ang)])
            self.jerk_arm = "left" if self.rng.random() < p.v1_jerk_left else "right"

    def _right(self, state: Array, rot_sb: Array, cruise: float) -> Array:
        p = self.op.profile
        rel = state[_T:_T + 3]
        if state[_T + 3] < 0.5:  # along a vessel it keeps a little more gap to the retina
            out = self.eye.setup.to_world("right", state[_TIP["right"]:_TIP["right"] + 3] + rel)
            n = float(np.linalg.norm(out))
            if n > 1e-6:
                rel = rel - p.v1_hover_margin_m * (self.eye.setup.rot("right").T @ out) / n
        dist = float(np.linalg.norm(rel))
        # it slows into a pin; along a vessel it flows from one waypoint to the next
        gain = p.v1_approach_gain_per_s * (1.0 if state[_T + 3] > 0.5 else p.v1_flow)
        speed = min(cruise, gain * dist)
        v_s = rel / dist * speed if dist > 1e-9 else np.zeros(3)
        v_b = rot_sb.T @ v_s
        gain = 0.0 if self.lapse_s > 0 else p.force_gain_mps_per_n
        port = -gain * deadband(self.seen[:2], self.deadband_n) + self.leak * v_b[:2]
        if self.jerk_s > 0 and self.jerk_arm == "right":  # the whole shaft shifts
            port = port + self.jerk_v
            v_b = v_b + np.array([*self.jerk_v, 0.0]) * p.v1_jerk_tip
        return pivot_twist(v_b, -port, float(state[_DEPTH["right"]]), 1.0)

    def _left(self, state: Array, rot_sb: Array, omega: Array) -> Array:
        twist = self.eye.hold_left(state) + self.eye.rigid(state, "left", rot_sb, omega)
        if self.jerk_s > 0 and self.jerk_arm == "left":  # the port is dragged, the tip stays
            depth = max(float(state[_DEPTH["left"]]), 0.003)
            twist[3] += self.jerk_v[1] / depth
            twist[4] -= self.jerk_v[0] / depth
        return twist

    def intentions(self, obs: Obs, cruise: float) -> Hands:
        state = obs["observation.state"].astype(float)
        force = obs["observation.sclera_force"].astype(float)
        pose = obs["observation.tip_pose"].astype(float)
        rots = {"right": quat_to_rot(pose[3:7]), "left": quat_to_rot(pose[10:14])}
        self.seen += self.k_seen * (force - self.seen)
        p = self.op.profile
        self._events()
        self.eye._seen = self.seen  # the loads it has seen
        omega = self.eye.turn_omega(state)
        right = self._right(state, rots["right"], cruise) + \
            self.eye.rigid(state, "right", rots["right"], p.v1_right_carry * omega)
        twist = np.concatenate([right, self._left(state, rots["left"], omega)])
        twist = self.filt.step(twist)
        return {"right": (twist[:3], twist[3:6], rots["right"]),
                "left": (twist[6:9], twist[9:], rots["left"])}
