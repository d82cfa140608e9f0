"""The simulated surgeon on two PHANTOM-like devices (BMAT): stylus motion, clutching, pedals."""

from __future__ import annotations

import math

import numpy as np

from sherlearn.params import ARMS, CONTROL_DT_S
from sherlearn.robot import quat_to_rot
from sherlearn.teleop.bmat import BmatArm, BmatConfig, PhantomSpec, SimulatedPhantom
from sherlearn.teleop.operators.brain import Array, Intent, Obs, SimulatedOperator
from sherlearn.teleop.operators.profiles import CRUISE_MPS, PostureProfile
from sherlearn.teleop.tremor import Tremor, TremorConfig


class BmatOperator(SimulatedOperator):
    """A surgeon on two PHANTOM-like devices: stylus motion, clutching, pedals (deadman)."""

    mode = "bmat"

    def __init__(self, profile: PostureProfile, seed: int, config: BmatConfig | None = None,
                 spec: PhantomSpec | None = None, control_dt_s: float = CONTROL_DT_S, world: str = "v0", day: int = 0) -> None:
        self.config = config or BmatConfig()
        self.spec = spec or PhantomSpec()
        super().__init__(profile, seed, CRUISE_MPS["bmat"], control_dt_s, world, day)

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

    def _move_hands(self, intents: dict[str, Intent] | None) -> None:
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
