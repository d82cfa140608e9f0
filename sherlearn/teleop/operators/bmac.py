"""The simulated surgeon hand over hand on the two handles (BMAC): wrench, pedals."""

from __future__ import annotations

import numpy as np

from sherlearn.params import ARMS, CONTROL_DT_S
from sherlearn.teleop.bmac import BmacArm, BmacConfig
from sherlearn.teleop.operators.brain import Array, Intent, Obs, SimulatedOperator
from sherlearn.teleop.operators.profiles import CRUISE_MPS, PostureProfile


class BmacOperator(SimulatedOperator):
    """A surgeon hand over hand on the two handles: wrench from intention, pedals."""

    mode = "bmac"

    def __init__(self, profile: PostureProfile, seed: int, config: BmacConfig | None = None,
                 control_dt_s: float = CONTROL_DT_S, max_force_n: float = 2.0,
                 world: str = "v0", day: int = 0) -> None:
        self.config = config or BmacConfig()
        self.max_force_n = max_force_n
        super().__init__(profile, seed, CRUISE_MPS["bmac"], control_dt_s, world, day)

    def _reset_mode(self) -> None:
        self.arms = {a: BmacArm(self.config, self.dt) for a in ARMS}

    def _move_hands(self, intents: dict[str, Intent] | None) -> None:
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
