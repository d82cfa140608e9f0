"""lerobot plugin: the SHER pair (``--robot.type=sher_sim`` or ``sher_ros``).

lerobot imports this package on start (``register_third_party_plugins``), which registers the
configs below. The code is in :mod:`sherlearn.lerobot_plugins.robot`.
"""

from lerobot_robot_sher.config_sher import SherRosConfig, SherSimConfig
from lerobot_robot_sher.sher import SherRos, SherSim

__all__ = ["SherRos", "SherRosConfig", "SherSim", "SherSimConfig"]
