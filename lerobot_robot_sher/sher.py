"""The robot classes lerobot makes from the configs (``SherSimConfig`` -> ``SherSim``)."""

from lerobot_robot_sher.config_sher import SherRosConfig, SherSimConfig
from sherlearn.lerobot_plugins.robot import SherRosRobot, SherSimRobot


class SherSim(SherSimRobot):
    config_class = SherSimConfig
    name = "sher_sim"


class SherRos(SherRosRobot):
    config_class = SherRosConfig
    name = "sher_ros"
