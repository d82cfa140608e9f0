"""The robot layer: what a robot pair reports, how it is commanded, and the episode runner.

    policy/operator -> safety (sherlearn.safety) -> ControlLoop -> backend (sim | ros)
                                                         runner: episodes, frames, hooks

- :mod:`~sherlearn.robot.readings`: :class:`ArmReading`, :class:`PairObservation`, quaternions;
- :mod:`~sherlearn.robot.backend`: the :class:`RobotBackend` protocol, everything an
  environment needs of a pair;
- :mod:`~sherlearn.robot.loop`: :class:`ControlLoop`, observe -> safety -> apply;
- :mod:`~sherlearn.robot.runner`: the one episode runner (record, eval, teleop, study, demo
  and the benchmarks' stress drivers all use it);
- :mod:`~sherlearn.robot.sim`: the MuJoCo pair; :mod:`~sherlearn.robot.ros`: the real pair.

Nothing in this layer imports the environment, the operators or the policies, and the backend
protocol imports no backend (tests/test_layout.py holds both).
"""

from sherlearn.robot.backend import RobotBackend
from sherlearn.robot.loop import ControlLoop
from sherlearn.robot.readings import ArmReading, PairObservation, quat_to_rot, quat_wxyz

__all__ = ["ArmReading", "ControlLoop", "PairObservation", "RobotBackend", "quat_to_rot",
           "quat_wxyz"]
