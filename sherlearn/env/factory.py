"""The one factory of environments: an :class:`EnvConfig` in, a
:class:`~sherlearn.env.vessel_env.VesselFollowingEnv` over the chosen backend out.

``record``, ``eval``, ``teleop``, ``study``, the demo, the lerobot plug-ins, the benchmarks and
``gym.make("sherlearn/VesselFollowing-v0")`` all build their environment here::

    env = make_env(EnvConfig(robot=args.robot, safety=args.safety, master_uri=args.master_uri))
    try:
        for k in range(args.episodes):
            trace = run_episode(env, policy, seed=args.seed + k, hooks=...)
            ...  # save the episode
    finally:
        env.close()                                   # ros: zero velocity, watchdog stopped

On the real pair a lost robot raises :class:`~sherlearn.errors.RobotConnectionError` from
``run_episode`` (zero velocity already published): discard that episode, keep the saved ones,
let the error reach the CLI (one line, exit 2).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from sherlearn.env.vessel_env import VesselFollowingEnv
from sherlearn.env.vision import VisionConfig, VisionStep
from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_DT_S, PHYSICS_DT_S, AllParams, SimParams
from sherlearn.robot import RobotBackend
from sherlearn.safety import SafetyConfig, SafetyMode

ROBOTS = ("sim", "ros")
VERSIONS = ("v0", "v1")
"""Task versions: v0 the paper's fixed layout (the datasets recorded so far); v1 generated
layouts seen through the microscope's view, on the surgical plant (:mod:`sherlearn.env.task_v1`)."""
V0_TIME_LIMIT_S = 60.0


@dataclass(frozen=True)
class EnvConfig:
    """Everything that builds an environment.

    Attributes:
        version: the task, ``"v0"`` (default) or ``"v1"`` (generated layouts needing eye turns
            and depth changes, on ``AllParams.surgical()`` unless ``params`` is given).
        robot: ``"sim"`` (the MuJoCo pair) or ``"ros"`` (the real pair, or ``sherlearn standin``).
        safety: the safety layer's mode; ``safety_config`` its other settings.
        time_limit_s: episode length before truncation (None: 60 s on v0, 120 s on v1,
            :data:`sherlearn.env.task_v1.V1_TIME_LIMIT_S`).
        physics_dt_s, control_dt_s: the simulator's rates (the ROS pair has its own control
            period, in its :class:`~sherlearn.robot.ros.config.RosPairConfig`).
        render_mode, width, height: ``"rgb_array"`` renders the microscope camera (sim only).
        params: the simulated plant (eye, ports, sensors); the safety layer never reads it.
        master_uri: ROS master for ``robot="ros"`` (default ``$ROS_MASTER_URI``).
        ros: other RosPairConfig fields for ``robot="ros"``.
        vision: the vision step (``observation.vision`` from the microscope's colour detector
            and task tracker, :mod:`sherlearn.env.vision`): None (default) on for v1, off for
            v0; ``vision_config`` its rate and frame size (25 Hz, 128x128 by default).
    """

    robot: str = "sim"
    safety: str | SafetyMode = "barrier"
    safety_config: SafetyConfig | None = None
    time_limit_s: float | None = None
    physics_dt_s: float = PHYSICS_DT_S
    control_dt_s: float = CONTROL_DT_S
    render_mode: str | None = None
    width: int = 480
    height: int = 480
    params: AllParams | None = None
    master_uri: str | None = None
    ros: dict[str, Any] | None = None
    version: str = "v0"
    vision: bool | None = None
    vision_config: VisionConfig | None = None

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ConfigError(f"unknown robot {self.robot!r}; choose one of: {', '.join(ROBOTS)}")
        if self.version not in VERSIONS:
            raise ConfigError(f"unknown task version {self.version!r}; choose one of: "
                              f"{', '.join(VERSIONS)}")
        SafetyMode.parse(self.safety)

    @property
    def episode_s(self) -> float:
        """The time limit: ``time_limit_s``, or the version's default."""
        if self.time_limit_s is not None:
            return float(self.time_limit_s)
        if self.version == "v1":
            from sherlearn.env.task_v1 import V1_TIME_LIMIT_S

            return V1_TIME_LIMIT_S
        return V0_TIME_LIMIT_S

    @property
    def vision_on(self) -> bool:
        """Whether the vision step runs: ``vision``, or the version's default (v1 on)."""
        return self.version == "v1" if self.vision is None else bool(self.vision)

    def plant(self) -> AllParams:
        """The simulated plant: ``params``, else v0's ``AllParams()`` or v1's surgical one."""
        if self.params is not None:
            return self.params
        return AllParams.surgical() if self.version == "v1" else AllParams()


def make_backend(config: EnvConfig) -> RobotBackend:
    """The bare robot backend of ``config``: a SimPair or a RosPair."""
    if config.robot == "sim":
        from sherlearn.robot.sim.pair import SimPair

        rates = SimParams(config.physics_dt_s, config.control_dt_s, config.episode_s)
        pair = SimPair(replace(config.plant(), sim=rates))
        if config.version == "v1":
            from sherlearn.env.layout import LayoutConfig
            from sherlearn.env.vision import configure_v1_microscope

            configure_v1_microscope(pair.model, pair.params.eye,
                                    LayoutConfig().view_half_angle_rad)
        return pair
    from sherlearn.robot.ros.backend import RosPair

    kw = {k: v for k, v in (config.ros or {}).items() if v is not None}
    if config.master_uri is not None:
        kw["master_uri"] = config.master_uri
    return RosPair(**kw)


def make_env(config: EnvConfig | None = None, **fields_: Any) -> VesselFollowingEnv:
    """The environment of ``config`` (default :class:`EnvConfig`), with ``fields_`` replacing
    its fields: ``make_env(safety="paper")``."""
    config = config or EnvConfig()
    if fields_:
        known = {f.name for f in fields(EnvConfig)}
        unknown = sorted(set(fields_) - known)
        if unknown:
            raise ConfigError(f"unknown environment setting(s) {', '.join(unknown)}; "
                              f"EnvConfig has: {', '.join(sorted(known))}")
        config = replace(config, **fields_)
    backend = make_backend(config)
    if config.robot == "sim" and config.version == "v1":
        from sherlearn.env.task_v1 import SimTaskV1

        task: Any = SimTaskV1(backend)  # type: ignore[arg-type]
    elif config.robot == "sim":
        from sherlearn.env.task import SimTask

        task = SimTask(backend)  # type: ignore[arg-type]
    else:
        from sherlearn.env.task import PublishedTask

        task = PublishedTask(backend)
    vision = make_vision(config, backend) if config.vision_on else None
    return VesselFollowingEnv(backend, task, config.safety, config.episode_s,
                              config.render_mode, config.width, config.height,
                              config.safety_config, vision)


def make_vision(config: EnvConfig, backend: RobotBackend) -> VisionStep:
    """The vision step on ``backend``: the simulated pair's own microscope, or the backend's
    ``camera_model`` (a real pair's calibration), else the bundled scene's v1 microscope."""
    import mujoco

    from sherlearn.env.layout import LayoutConfig
    from sherlearn.env.vision import mujoco_camera, scene_camera

    vc = config.vision_config or VisionConfig()
    eye = config.plant().eye
    model = getattr(backend, "model", None)
    if config.robot == "sim" and model is not None:
        data = mujoco.MjData(model)  # the camera and the bases are fixed: a fresh forward pass
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        camera, eye_s = mujoco_camera(model, data, vc.width, vc.height)
    else:
        camera, eye_s = scene_camera(vc.width, vc.height, eye, LayoutConfig().view_half_angle_rad)
        camera = getattr(backend, "camera_model", None) or camera
    view = LayoutConfig().view_half_angle_rad if config.version == "v1" else None
    return VisionStep(backend, camera, eye_s, vc, eye, view)


def gym_entry(**kwargs: Any) -> VesselFollowingEnv:
    """``gym.make("sherlearn/VesselFollowing-v0", **kwargs)``: EnvConfig fields as keywords
    (``sherlearn/VesselFollowing-v1`` registers ``version="v1"`` among them)."""
    return make_env(**kwargs)


def add_robot_arguments(parser: Any) -> None:
    """The ``--robot`` and ``--master-uri`` flags, for record / eval / teleop."""
    parser.add_argument("--robot", choices=ROBOTS, default="sim",
                        help="sim: the MuJoCo pair (default); ros: the real pair over ROS 1 "
                        "(or `sherlearn standin`)")
    parser.add_argument("--master-uri", default=None,
                        help="ROS master for --robot ros (default $ROS_MASTER_URI or "
                        "http://127.0.0.1:11311)")
