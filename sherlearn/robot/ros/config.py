"""Topic names, message types and units of the real SHER pair on ROS 1 (no ROS import here).

Defaults follow the Johns Hopkins robots (DESIGN.md section 3): the tool pose on
``/eye_robot/FrameEE`` (``geometry_msgs/Transform``, millimetres) and body velocities on
``/eyerobot2/desiredTipVelocities`` + ``/eyerobot2/desiredTipVelocitiesAngular``
(``geometry_msgs/Vector3`` each). JHU's own scripts put a second robot under a robot-name
namespace (``/SHER20/eye_robot/FrameEE`` for SHER 2.0), so the right arm (SHER 2.1) uses the bare
names and the left arm (SHER 2.0) the ``/SHER20`` namespace. Each robot is configured on its own;
nothing here relates one robot's frame to the other's (no registration).

Channels per arm, and what we chose where the JHU code does not say:

=================  ==============================  =========================================
channel            default type                    content and units
=================  ==============================  =========================================
``pose``           geometry_msgs/Transform         tool tip {B} in the robot base {S}; mm
``joints``         sensor_msgs/JointState          names x y z yaw pitch; m, rad, m/s, rad/s
``sclera_force``   std_msgs/Float64MultiArray      [F_x, F_y] mN in {B}, then optional
                                                   insertion depth [mm]
``tip_force``      std_msgs/Float64MultiArray      [F_x, F_y, F_z] mN in {B} (optional)
``linear_cmd``     geometry_msgs/Vector3           commanded tip linear velocity; mm/s
``angular_cmd``    geometry_msgs/Vector3           commanded angular velocity; rad/s
=================  ==============================  =========================================

The client publishes no command on ``linear_cmd`` / ``angular_cmd`` itself: it signs each one
and sends it as ``geometry_msgs/TwistStamped`` on ``<linear_cmd>/signed``, and the robot side
(the stand-in, or :mod:`sherlearn.robot.ros.gate` beside a real controller, which forwards to these
topics in these types) obeys only those (:mod:`sherlearn.robot.ros.auth`).

``sclera_force`` and ``tip_force`` carry no header, so the backend stamps each reading with its
own receive time: staleness is judged on the backend's clock, never on another machine's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_DT_S

POSE_TYPES = ("geometry_msgs/Transform", "geometry_msgs/TransformStamped",
              "geometry_msgs/Pose", "geometry_msgs/PoseStamped")
FORCE_TYPES = ("std_msgs/Float64MultiArray", "geometry_msgs/Vector3",
               "geometry_msgs/Vector3Stamped", "geometry_msgs/WrenchStamped")
COMMAND_TYPES = ("vector3_pair", "geometry_msgs/Twist", "geometry_msgs/TwistStamped")
COMMAND_FRAMES = ("body", "base")
JOINT_NAMES = ("x", "y", "z", "yaw", "pitch")


@dataclass(frozen=True)
class ArmTopics:
    """One robot's topics, message types and units.

    Attributes:
        pose, joints, sclera_force, tip_force: observation topics ("" leaves one out; ``joints``
            and ``sclera_force`` are required by the safety layer).
        linear_cmd, angular_cmd: command topics; with a Twist ``command_type`` only
            ``linear_cmd`` is used.
        length_scale_m: metres per unit of pose translations and linear commands (JHU: mm).
        force_scale_n: newtons per unit of the force messages (JHU FBG tools: mN).
        depth_scale_m: metres per unit of the insertion depth in the sclera-force message.
        angular_scale_radps: rad/s per unit of the angular command.
        command_frame: ``"body"``: the twist in {B} (V^b = J_SB q_dot, DESIGN.md); ``"base"``:
            the same motion with its linear and angular parts expressed in the axes of {S}.
        joint_names: names in the JointState message, in sherlearn's joint order.
    """

    pose: str = "/eye_robot/FrameEE"
    joints: str = "/eye_robot/JointState"
    sclera_force: str = "/eye_robot/ScleraForces"
    tip_force: str = "/eye_robot/FBGForcesTip"
    linear_cmd: str = "/eyerobot2/desiredTipVelocities"
    angular_cmd: str = "/eyerobot2/desiredTipVelocitiesAngular"
    pose_type: str = "geometry_msgs/Transform"
    force_type: str = "std_msgs/Float64MultiArray"
    command_type: str = "vector3_pair"
    command_frame: str = "body"
    length_scale_m: float = 1e-3
    force_scale_n: float = 1e-3
    depth_scale_m: float = 1e-3
    angular_scale_radps: float = 1.0
    joint_names: tuple[str, ...] = JOINT_NAMES

    def __post_init__(self) -> None:
        for name, allowed in (("pose_type", POSE_TYPES), ("force_type", FORCE_TYPES),
                              ("command_type", COMMAND_TYPES),
                              ("command_frame", COMMAND_FRAMES)):
            value = getattr(self, name)
            if value not in allowed:
                raise ConfigError(f"ArmTopics.{name} = {value!r}; choose one of: "
                                  f"{', '.join(allowed)}")
        for name in ("length_scale_m", "force_scale_n", "depth_scale_m", "angular_scale_radps"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ArmTopics.{name} must be > 0")
        if not self.joints or not self.sclera_force or not self.linear_cmd:
            raise ConfigError("ArmTopics needs joints, sclera_force and linear_cmd topics (the "
                              "safety layer reads joints and sclera force)")
        if self.command_type == "vector3_pair" and not self.angular_cmd:
            raise ConfigError("ArmTopics.angular_cmd is needed with command_type vector3_pair")
        if len(self.joint_names) != 5:
            raise ConfigError("ArmTopics.joint_names needs the 5 SHER joint names")

    def namespaced(self, prefix: str) -> ArmTopics:
        """The same topics under a robot-name namespace (``/SHER20`` + ``/eye_robot/...``)."""
        prefix = prefix.rstrip("/")
        def ns(topic: str) -> str:
            return prefix + topic if topic else ""

        return replace(self, pose=ns(self.pose), joints=ns(self.joints),
                       sclera_force=ns(self.sclera_force), tip_force=ns(self.tip_force),
                       linear_cmd=ns(self.linear_cmd), angular_cmd=ns(self.angular_cmd))


def default_topics() -> dict[str, ArmTopics]:
    """right = SHER 2.1 on the bare JHU names; left = SHER 2.0 under ``/SHER20``."""
    return {"right": ArmTopics(), "left": ArmTopics().namespaced("/SHER20")}


@dataclass(frozen=True)
class RosPairConfig:
    """Settings of :class:`sherlearn.robot.ros.backend.RosPair`. Validated when built.

    Attributes:
        master_uri: the ROS master; default ``$ROS_MASTER_URI`` or http://127.0.0.1:11311.
        control_dt_s: command period (params.CONTROL_DT_S: the SHER command loop, DESIGN.md section 3).
        stale_after_s: watchdog bound: an arm whose joints, sclera force, pose or tip force
            (the last two when their topics are set) are older than this stops the pair (zero velocity published, the episode fails). The safety layer
            itself stops an arm whose force is 50 ms old; this bound is the last line.
            Default 0.10 s, or ``$SHERLEARN_ROS_STALE_AFTER_S`` (a loaded shared machine
            running the stand-in can stall its node for more than 100 ms).
        master_timeout_s: a master that has not answered for this long stops the pair
            (default 0.5 s, or ``$SHERLEARN_ROS_MASTER_TIMEOUT_S``).
        connect_timeout_s: how long to wait for the master and then for the first readings.
        command_timeout_s: with no command applied for this long the watchdog publishes zero
            velocity (a stuck policy does not leave the last twist running).
        topics: per arm, see :class:`ArmTopics`.
        task_topic: JSON task state published by the stand-in (targets, success, truth);
            ``""`` on a real pair that has no such source (then the target entries are NaN).
        reset_topic: where episode resets are sent to the stand-in (``""``: none).
        node_name: the ROS node name (made anonymous).
        key_file: the command key shared with the robot side (:mod:`sherlearn.robot.ros.auth`);
            ``""``: ``$SHERLEARN_ROS_KEY``, ``$SHERLEARN_ROS_KEY_FILE`` or the default file.
        camera_topic: the microscope camera, ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8 or
            mono8), what ``RosPair.render`` returns (:mod:`sherlearn.robot.ros.camera`); ``""``:
            no camera. The stand-in publishes it.
        camera_stale_after_s: ``render`` raises RobotConnectionError when the newest frame is
            older than this (the camera stopped; a policy must not act on a frozen view).
        camera_calibration: a JSON file of the microscope camera's model and its registration
            to the right arm's base frame (``sherlearn.perception``'s camera ``to_json``);
            ``""``: ``$SHERLEARN_ROS_CAMERA_CALIBRATION``, else the bundled scene's own values.
    """

    master_uri: str = ""
    control_dt_s: float = CONTROL_DT_S
    stale_after_s: float = field(default_factory=lambda: _env_s("STALE_AFTER_S", 0.10))
    master_timeout_s: float = field(default_factory=lambda: _env_s("MASTER_TIMEOUT_S", 0.5))
    connect_timeout_s: float = 5.0
    command_timeout_s: float = 0.10
    topics: dict[str, ArmTopics] = field(default_factory=default_topics)
    task_topic: str = "/sherlearn/task"
    reset_topic: str = "/sherlearn/reset"
    node_name: str = "sherlearn"
    key_file: str = ""
    camera_topic: str = "/microscope/image_raw"
    camera_stale_after_s: float = 0.5
    camera_calibration: str = field(
        default_factory=lambda: os.environ.get("SHERLEARN_ROS_CAMERA_CALIBRATION", ""))

    def __post_init__(self) -> None:
        if not self.master_uri:
            uri = os.environ.get("ROS_MASTER_URI", "http://127.0.0.1:11311")
            object.__setattr__(self, "master_uri", uri)
        for name in ("control_dt_s", "stale_after_s", "master_timeout_s", "connect_timeout_s",
                     "command_timeout_s", "camera_stale_after_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"RosPairConfig.{name} must be > 0")
        if self.stale_after_s < 2 * self.control_dt_s:
            raise ConfigError("RosPairConfig.stale_after_s must be at least two control periods")
        if set(self.topics) != {"right", "left"}:
            raise ConfigError("RosPairConfig.topics needs exactly the arms 'right' and 'left'")
        if self.camera_calibration and not os.path.isfile(self.camera_calibration):
            raise ConfigError(f"camera calibration {self.camera_calibration!r} is not a file; "
                              "give the JSON the camera model's to_json wrote, or leave it out")
        if not self.master_uri.startswith("http://"):
            raise ConfigError(f"RosPairConfig.master_uri {self.master_uri!r} must look like "
                              "http://HOST:PORT")

    @property
    def stop_bound_s(self) -> float:
        """Worst case from the last good reading to zero velocity published (stated bound):
        the stale bound plus two watchdog periods."""
        return self.stale_after_s + 2 * WATCHDOG_PERIOD_S


def _env_s(name: str, default: float) -> float:
    text = os.environ.get(f"SHERLEARN_ROS_{name}", "")
    try:
        return float(text) if text else default
    except ValueError:
        raise ConfigError(f"$SHERLEARN_ROS_{name} = {text!r} is not a number of seconds") from None


WATCHDOG_PERIOD_S = 0.01
"""The watchdog thread checks ages every 10 ms on its own absolute deadlines."""
