"""Real input devices behind one protocol (:class:`~sherlearn.teleop.devices.base.InputDevice`).

=============  ==================================================  =========================
name           device                                              needs
=============  ==================================================  =========================
keyboard       MuJoCo viewer key events                            nothing
spacemouse     3Dconnexion SpaceMouse                              ``pip install pyspacemouse``
gamepad        SDL gamepad                                         ``pip install pygame``
phantom        PHANTOM Omni / Touch                                ``pip install pyopenhaptics``
                                                                   + OpenHaptics driver
network        a device on another computer, UDP JSON stream,      a shared key (file or
               HMAC-signed, replay window (devices/network.py)     SHERLEARN_TELEOP_KEY)
=============  ==================================================  =========================

Heavy or optional packages are imported only when a device opens.
"""

from __future__ import annotations

from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.teleop.devices.base import (
    DeviceError,
    DeviceReading,
    DeviceTeleop,
    InputDevice,
    VirtualStylus,
)

DEVICE_NAMES = ("keyboard", "spacemouse", "gamepad", "phantom", "network")

__all__ = ["DEVICE_NAMES", "DeviceError", "DeviceReading", "DeviceTeleop", "InputDevice",
           "VirtualStylus", "make_device"]


def make_device(name: str, arm: str = "right", **kwargs: Any) -> InputDevice:
    """A device by name (not yet opened). ``arm``: the arm a one-arm device drives."""
    if name == "keyboard":
        from sherlearn.teleop.devices.keyboard import KeyboardDevice
        return KeyboardDevice(**kwargs)
    if name == "spacemouse":
        from sherlearn.teleop.devices.spacemouse import SpaceMouseDevice
        return SpaceMouseDevice(arm=arm, **kwargs)
    if name == "gamepad":
        from sherlearn.teleop.devices.spacemouse import GamepadDevice
        return GamepadDevice(**kwargs)
    if name == "phantom":
        from sherlearn.teleop.devices.phantom import PhantomDevice
        return PhantomDevice(arm=arm, **kwargs)
    if name == "network":
        from sherlearn.teleop.devices.network import NetworkDevice
        return NetworkDevice(**kwargs)
    raise ConfigError(f"unknown input device {name!r}; choose one of: {', '.join(DEVICE_NAMES)}")
