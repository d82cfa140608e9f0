"""The real SHER pair over ROS 1, and its stand-in.

- :mod:`sherlearn.robot.ros.config`: topics, message types, units, bounds (no ROS needed);
- :mod:`sherlearn.robot.ros.backend`: :class:`RosPair`, the ``--robot ros`` RobotBackend, with its
  :mod:`~sherlearn.robot.ros.watchdog`;
- :mod:`sherlearn.robot.ros.auth`: signed commands (HMAC, shared key): the robot side obeys only the
  registered client;
- :mod:`sherlearn.robot.ros.gate`: the robot side's gate (signature, then the robot's own speed and
  sclera-force limits), shared by the stand-in and a relay beside a real controller
  (``python -m sherlearn.robot.ros.gate``);
- :mod:`sherlearn.env.standin` (the environment layer: it runs the sim and its task): the MuJoCo
  pair as a ROS node (``sherlearn standin``);
- :mod:`sherlearn.robot.ros.camera`: the microscope camera (``sensor_msgs/Image`` on
  ``/microscope/image_raw``) behind ``RosPair.render``, and the camera's registration file;
- :mod:`sherlearn.robot.ros.stats`: the command stream's rate and latency figures;
- :mod:`sherlearn.robot.ros.node`: rospy import, master checks, the address a node binds (loopback
  unless named), a ``roscore`` launcher.

rospy is imported only when a node starts: ``import sherlearn.robot.ros`` works without ROS.
Set-up: ``bash scripts/ros_setup.sh`` (Debian's ros-core + python3-rospy, and a .pth).
"""

from sherlearn.robot.ros.config import ArmTopics, RosPairConfig, default_topics

__all__ = ["ArmTopics", "RosPairConfig", "default_topics"]
