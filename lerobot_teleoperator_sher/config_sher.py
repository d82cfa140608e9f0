"""The lerobot configs of sherlearn's operators, registered as lerobot registers its own."""

from dataclasses import dataclass

from lerobot.teleoperators import TeleoperatorConfig

from sherlearn.errors import ConfigError
from sherlearn.params import ARMS
from sherlearn.teleop.devices import DEVICE_NAMES

LEROBOT_DEVICES = tuple(d for d in DEVICE_NAMES if d != "keyboard")
"""The keyboard device reads the MuJoCo viewer's keys, which lerobot's loops do not have."""


@TeleoperatorConfig.register_subclass("sher_scripted")
@dataclass(kw_only=True)
class SherScriptedConfig(TeleoperatorConfig):  # type: ignore[misc]
    """The scripted surgeon: completes the vessel-following trial from the observation.

    Attributes:
        robot_id: the SHER robot whose observation it acts on (its ``--robot.id``; default:
            the one that observed last).
        speed_mps: tip speed along the path [m/s].
        force_gain: port-point velocity per newton of sclera force [m/(s N)].
        eye_push_n: sclera force the left tool holds along its x_B [N] (0: just hold).
    """

    robot_id: str | None = None
    speed_mps: float = 0.002
    force_gain: float = 0.05
    eye_push_n: float = 0.0

    def __post_init__(self) -> None:
        if not self.speed_mps > 0:
            raise ConfigError(f"--teleop.speed_mps must be > 0, got {self.speed_mps}")
        if not self.force_gain >= 0:
            raise ConfigError(f"--teleop.force_gain must be >= 0, got {self.force_gain}")


@TeleoperatorConfig.register_subclass("sher_device")
@dataclass(kw_only=True)
class SherDeviceConfig(TeleoperatorConfig):  # type: ignore[misc]
    """An input device through the BMAT mapping (sherlearn.teleop.devices).

    Attributes:
        device: network (default; a device on another computer, authenticated UDP),
            spacemouse, gamepad or phantom.
        arm: the arm a one-arm device (spacemouse, phantom) drives.
        host, port, key_file: the network device's socket and shared key ("": the default).
        strict: fail on connect when the device cannot open (else that arm holds).
        robot_id: as for ``sher_scripted``.
    """

    device: str = "network"
    arm: str = "right"
    host: str = "127.0.0.1"
    port: int = 5055
    key_file: str = ""
    strict: bool = True
    robot_id: str | None = None

    def __post_init__(self) -> None:
        if self.device not in LEROBOT_DEVICES:
            raise ConfigError(f"--teleop.device {self.device!r}: choose one of "
                              f"{', '.join(LEROBOT_DEVICES)} (the keyboard needs the viewer: "
                              "`sherlearn teleop`)")
        if self.arm not in ARMS:
            raise ConfigError(f"--teleop.arm {self.arm!r}: choose one of {', '.join(ARMS)}")
