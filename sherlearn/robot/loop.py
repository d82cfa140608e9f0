"""The one control loop: observe -> safety -> apply, one tick at a time::

    nominal twist (12,) -> SafetyLayer.tick -> SafeCommand -> backend.apply -> backend.observe

A backend's ``apply`` accepts only a :class:`~sherlearn.safety.SafeCommand`; there is no other
way to move a robot.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sherlearn.robot.backend import RobotBackend
from sherlearn.robot.readings import PairObservation
from sherlearn.safety import PairReport, SafetyLayer


class ControlLoop:
    """observe -> safety -> apply, one tick at a time. Returns what the safety layer decided."""

    def __init__(self, backend: RobotBackend, safety: SafetyLayer) -> None:
        self.backend = backend
        self.safety = safety
        self.observation: PairObservation | None = None  # read at reset (a robot may not be up yet)

    def reset(self) -> PairObservation:
        self.safety.reset()
        self.observation = self.backend.observe()
        return self.observation

    def tick(self, nominal: NDArray[np.floating]) -> tuple[PairObservation, PairReport]:
        obs = self.observation
        if obs is None:
            raise RuntimeError("ControlLoop.tick before reset(): call reset() first")
        command, report = self.safety.tick(np.asarray(nominal, dtype=float), obs.arms, obs.time_s)
        self.backend.apply(command)
        self.observation = self.backend.observe()
        return self.observation, report
