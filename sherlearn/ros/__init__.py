"""The real SHER pair over ROS 1, and its stand-in.

- :mod:`sherlearn.ros.config`: topics, message types, units, bounds (no ROS needed);
- :mod:`sherlearn.ros.backend`: :class:`RosPair`, the ``--robot ros`` RobotBackend, with its
  :mod:`~sherlearn.ros.watchdog`;
- :mod:`sherlearn.ros.standin`: the MuJoCo pair as a ROS node (``sherlearn standin``);
- :mod:`sherlearn.ros.env`: :class:`BackendEnv`, episodes on any backend for record / eval;
- :mod:`sherlearn.ros.node`: rospy import, master checks, a ``roscore`` launcher.

rospy is imported only when a node starts: ``import sherlearn.ros`` works without ROS.
Set-up: ``bash scripts/ros_setup.sh`` (Debian's ros-core + python3-rospy, and a .pth).
"""

from sherlearn.ros.config import ArmTopics, RosPairConfig, default_topics

__all__ = ["ArmTopics", "RosPairConfig", "default_topics"]
