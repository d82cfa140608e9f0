"""The vessel-following environment: one class over any robot backend.

:class:`~sherlearn.env.vessel_env.VesselFollowingEnv` runs a trial on a
:class:`~sherlearn.robot.RobotBackend` (the MuJoCo pair of :mod:`sherlearn.robot.sim` or the
real pair of :mod:`sherlearn.robot.ros`) with the safety layer in the loop; the task it scores
comes from a task source (:mod:`~sherlearn.env.task`). One factory builds it from a config:
:func:`sherlearn.env.factory.make_env` (``EnvConfig``); the gym id wraps the same factory.
:mod:`~sherlearn.env.standin` is the ROS node that plays the robots with the MuJoCo pair.

Importing this package (or ``sherlearn``: see its docstring) registers
``sherlearn/VesselFollowing-v0`` and ``-v1`` with gymnasium by their entry-point string; nothing
else loads until ``gym.make``.

The observation's keys are lerobot's, with dots (``observation.state``, ...;
:mod:`sherlearn.features`). Wrap the environment in :class:`DotFreeKeys` for a library whose
models are keyed by observation name (stable-baselines3's ``MultiInputPolicy``: torch module
names cannot hold a dot)::

    env = DotFreeKeys(gym.make("sherlearn/VesselFollowing-v0"))   # observation_state, ...
"""

from typing import Any

from gymnasium.envs.registration import register, registry

ENV_ID = "sherlearn/VesselFollowing-v0"
ENV_ID_V1 = "sherlearn/VesselFollowing-v1"
"""Generated layouts seen through the microscope's view, on the surgical plant
(:mod:`sherlearn.env.task_v1`); the same factory with ``version="v1"``."""

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="sherlearn.env.factory:gym_entry")
if ENV_ID_V1 not in registry:
    register(id=ENV_ID_V1, entry_point="sherlearn.env.factory:gym_entry",
             kwargs={"version": "v1"})


def __getattr__(name: str) -> Any:
    if name == "DotFreeKeys":
        from sherlearn.env.wrappers import DotFreeKeys

        return DotFreeKeys
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_ID", "ENV_ID_V1", "DotFreeKeys"]
