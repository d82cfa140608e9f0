"""The robot-backend protocol: everything an environment needs of a robot pair, declared.

The MuJoCo pair (:mod:`sherlearn.robot.sim`) and the real pair over ROS
(:mod:`sherlearn.robot.ros`) implement it; nothing here imports either.
"""

from __future__ import annotations

from typing import Protocol

from sherlearn.robot.readings import PairObservation
from sherlearn.safety import SafeCommand


class RobotBackend(Protocol):
    """What an environment needs of a robot pair.

    A camera is optional: a backend with one also has
    ``render(camera: str, height: int, width: int) -> (H, W, 3) uint8``.
    """

    @property
    def control_dt_s(self) -> float:
        """The command period [s]."""
        ...

    def reset_episode(self, seed: int | None = None) -> None:
        """Start a trial: both robots home (sim), or the stand-in's trial reset (ROS)."""
        ...

    def observe(self) -> PairObservation:
        """Both arms' latest readings."""
        ...

    def apply(self, command: SafeCommand) -> None:
        """Move the robots for one tick; only a SafeCommand the safety layer made is taken."""
        ...

    def stop(self) -> None:
        """Zero velocity now (on any error inside a step)."""
        ...

    def close(self) -> None:
        """Zero velocity and release the robot (ROS: the watchdog and subscriptions)."""
        ...
