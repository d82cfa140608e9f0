"""The teleoperator classes lerobot makes from the configs (``SherScriptedConfig`` ->
``SherScripted``)."""

from lerobot_teleoperator_sher.config_sher import SherDeviceConfig, SherScriptedConfig
from sherlearn.lerobot_plugins.teleop import DeviceTeleopAdapter, ScriptedTeleop


class SherScripted(ScriptedTeleop):
    config_class = SherScriptedConfig
    name = "sher_scripted"


class SherDevice(DeviceTeleopAdapter):
    config_class = SherDeviceConfig
    name = "sher_device"
