"""The SHER pair's lerobot configs, registered as lerobot registers its own robots."""

from dataclasses import dataclass

from lerobot.robots import RobotConfig

from sherlearn.lerobot_plugins.robot import Settings


@RobotConfig.register_subclass("sher_sim")
@dataclass(kw_only=True)
class SherSimConfig(RobotConfig):  # type: ignore[misc]
    """The simulated pair (MuJoCo, 100 Hz control: record with ``--fps=100``).

    Attributes:
        safety: the safety layer's mode, ``barrier`` (default), ``paper`` or ``off``.
        seed: seeds the trials (vessel order, sensor bias, noise).
        reset_on_trial_end: start a new trial when one has ended.
        observe_safety: the safety layer's decision on the previous action in the observation
            (``safety.*`` entries).
    """

    safety: str = "barrier"
    seed: int = 0
    reset_on_trial_end: bool = True
    observe_safety: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        Settings(self.safety, self.observe_safety)


@RobotConfig.register_subclass("sher_ros")
@dataclass(kw_only=True)
class SherRosConfig(RobotConfig):  # type: ignore[misc]
    """The real pair over ROS 1 (start ``roscore`` and the robots, or ``sherlearn standin``).

    Attributes:
        safety: as for ``sher_sim``.
        master_uri: the ROS master ("": ``$ROS_MASTER_URI`` or http://127.0.0.1:11311).
        key_file: the command key shared with the robot side ("": sherlearn.robot.ros.auth's default).
        observe_safety: as for ``sher_sim``.
    """

    safety: str = "barrier"
    master_uri: str = ""
    key_file: str = ""
    observe_safety: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        Settings(self.safety, self.observe_safety)
