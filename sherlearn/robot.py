"""The robot-backend protocol shared by the MuJoCo pair and the real (ROS) pair, and the one
control loop that every caller (environment, record, eval, teleop) uses::

    nominal twist (12,) -> SafetyLayer.tick -> SafeCommand -> backend.apply -> backend.observe

A backend's ``apply`` accepts only a :class:`~sherlearn.safety.SafeCommand`; there is no other
way to move a robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.env.sim import ArmReading
from sherlearn.safety import PairReport, SafeCommand, SafetyLayer


@dataclass(frozen=True)
class PairObservation:
    """Both arms' readings at one instant of the backend's clock."""

    time_s: float
    arms: Mapping[str, ArmReading]


class RobotBackend(Protocol):
    """What ``record``, ``eval`` and ``teleop`` need of a robot pair."""

    @property
    def control_dt_s(self) -> float: ...

    def observe(self) -> PairObservation: ...

    def apply(self, command: SafeCommand) -> None: ...

    def close(self) -> None: ...


class ControlLoop:
    """observe -> safety -> apply, one tick at a time. Returns what the safety layer decided."""

    def __init__(self, backend: RobotBackend, safety: SafetyLayer) -> None:
        self.backend = backend
        self.safety = safety
        self.observation = backend.observe()

    def reset(self) -> PairObservation:
        self.safety.reset()
        self.observation = self.backend.observe()
        return self.observation

    def tick(self, nominal: NDArray[np.floating]) -> tuple[PairObservation, PairReport]:
        obs = self.observation
        command, report = self.safety.tick(np.asarray(nominal, dtype=float), obs.arms, obs.time_s)
        self.backend.apply(command)
        self.observation = self.backend.observe()
        return self.observation, report
