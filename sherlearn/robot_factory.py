"""``--robot sim|ros``: one place that makes a robot backend or an episode environment.

``record``, ``eval`` and ``teleop`` call :func:`make_env` and run
``sherlearn.rollout.run_episode(env, policy, seed)`` on what it returns, whichever robot it is::

    env = make_env(args.robot, safety=args.safety, time_limit_s=args.episode_time,
                   master_uri=args.master_uri)       # master_uri only matters for "ros"
    try:
        for k in range(args.episodes):
            trace = run_episode(env, policy, seed=args.seed + k, on_frame=writer_hook)
            ...  # save the episode
    finally:
        env.close()                                   # ros: zero velocity, watchdog stopped

On the real pair a lost robot raises :class:`~sherlearn.errors.RobotConnectionError` from
``run_episode`` (zero velocity already published): discard that episode, keep the saved ones,
let the error reach the CLI (one line, exit 2).
"""

from __future__ import annotations

from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.robot import RobotBackend

ROBOTS = ("sim", "ros")


def make_backend(name: str, **kw: Any) -> RobotBackend:
    """A bare RobotBackend: ``"sim"`` -> SimPair(params=...), ``"ros"`` -> RosPair(**kw)
    (keywords are :class:`~sherlearn.ros.config.RosPairConfig` fields, e.g. ``master_uri``)."""
    if name == "sim":
        from sherlearn.env.sim import SimPair

        return SimPair(**kw)
    if name == "ros":
        from sherlearn.ros.backend import RosPair

        return RosPair(**{k: v for k, v in kw.items() if v is not None})
    raise ConfigError(f"unknown robot {name!r}; choose one of: {', '.join(ROBOTS)}")


def make_env(robot: str, safety: str = "barrier", time_limit_s: float = 60.0,
             **kw: Any) -> Any:
    """An episode environment: ``"sim"`` -> VesselFollowingEnv (unwrapped); ``"ros"`` ->
    :class:`~sherlearn.ros.env.BackendEnv` over a RosPair. Both have ``reset``, ``step``,
    ``close``, ``handle_wrench``, ``pedal``; ``step`` routes every action through the safety
    layer. ``kw``: VesselFollowingEnv arguments for sim, RosPairConfig fields for ros."""
    if robot == "sim":
        from sherlearn.env.vessel_env import VesselFollowingEnv

        kw.pop("master_uri", None)
        return VesselFollowingEnv(safety=safety, time_limit_s=time_limit_s, **kw)
    if robot == "ros":
        from sherlearn.ros.env import BackendEnv

        return BackendEnv(make_backend("ros", **kw), safety=safety, time_limit_s=time_limit_s)
    raise ConfigError(f"unknown robot {robot!r}; choose one of: {', '.join(ROBOTS)}")


def add_robot_arguments(parser: Any) -> None:
    """The ``--robot`` and ``--master-uri`` flags, for record / eval / teleop."""
    parser.add_argument("--robot", choices=ROBOTS, default="sim",
                        help="sim: the MuJoCo pair (default); ros: the real pair over ROS 1 "
                        "(or `sherlearn standin`)")
    parser.add_argument("--master-uri", default=None,
                        help="ROS master for --robot ros (default $ROS_MASTER_URI or "
                        "http://127.0.0.1:11311)")
