"""lerobot plugin: sherlearn's operators (``--teleop.type=sher_scripted`` or ``sher_device``).

lerobot imports this package on start (``register_third_party_plugins``), which registers the
configs below. The code is in :mod:`sherlearn.lerobot_plugins.teleop`.
"""

from lerobot_teleoperator_sher.config_sher import SherDeviceConfig, SherScriptedConfig
from lerobot_teleoperator_sher.sher import SherDevice, SherScripted

__all__ = ["SherDevice", "SherDeviceConfig", "SherScripted", "SherScriptedConfig"]
