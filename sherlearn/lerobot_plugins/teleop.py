"""sherlearn's operators as lerobot ``Teleoperator``\\ s: the scripted surgeon (headless) and the
input devices of :mod:`sherlearn.teleop.devices` behind the BMAT mapping.

Both act on the SHER robot's observation (the scripted surgeon steers by it; the BMAT mapping
needs the tool frames), which lerobot's loops do not pass to a teleoperator: they read the
robot's latest one (:func:`~sherlearn.lerobot_plugins.flat.latest_observation`), or what
``send_feedback`` was given::

    robot.get_observation() --publishes--> latest_observation(robot_id)
    teleop.get_action(): operator(observation) -> nominal twist (12,) -> {"right_vx": .., ...}

The action is the nominal twist; the robot's ``send_action`` puts it through the safety layer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from lerobot.teleoperators import Teleoperator
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.lerobot_plugins.flat import ACTION_NAMES, SherObs, latest_observation, unflatten

Operator = Callable[[SherObs], NDArray[np.floating]]


class SherTeleop(Teleoperator):  # type: ignore[misc]  # lerobot ships no type information
    """A sherlearn operator (observation -> nominal twist) as a lerobot Teleoperator."""

    def __init__(self, config: Any) -> None:
        super().__init__(config)
        self.config = config
        self.operator: Operator | None = None
        self._feedback: SherObs | None = None

    def make_operator(self) -> Operator:
        raise NotImplementedError

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.operator is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    def connect(self, calibrate: bool = True) -> None:
        if self.operator is not None:
            raise ConfigError(f"{self} is already connected")
        self.operator = self.make_operator()

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """Take a SHER robot observation (lerobot's flat one) to act on instead of the latest."""
        self._feedback = unflatten(feedback) if feedback else None

    def get_action(self) -> dict[str, float]:
        if self.operator is None:
            raise ConfigError(f"{self} is not connected: call connect() first")
        obs = self._feedback or latest_observation(self.config.robot_id)
        self._feedback = None
        twist = np.asarray(self.operator(obs), dtype=float).reshape(-1)
        if twist.shape != (12,):
            raise ConfigError(f"{self}: the operator gave {twist.shape}, not a 12-D twist")
        return {name: float(v) for name, v in zip(ACTION_NAMES, twist, strict=True)}

    def disconnect(self) -> None:
        op, self.operator = self.operator, None
        close = getattr(op, "close", None)
        if callable(close):
            close()


class ScriptedTeleop(SherTeleop):
    """The scripted surgeon (sherlearn.teleop.scripted) as a teleoperator: no hardware."""

    def make_operator(self) -> Operator:
        from sherlearn.teleop.scripted import ScriptedSurgeon

        c = self.config
        return ScriptedSurgeon(speed_mps=c.speed_mps, force_gain=c.force_gain,
                               eye_push_n=c.eye_push_n)


class DeviceTeleopAdapter(SherTeleop):
    """A real input device (network, spacemouse, gamepad, phantom) through the BMAT mapping
    (sherlearn.teleop.devices.DeviceTeleop): an arm whose device fails holds (zero twist)."""

    def make_operator(self) -> Operator:
        from sherlearn.teleop.devices import DeviceTeleop, make_device

        c = self.config
        kwargs: dict[str, Any] = {}
        if c.device == "network":
            kwargs = {"host": c.host, "port": c.port, "key_file": c.key_file or None}
        dev = make_device(c.device, arm=c.arm, **kwargs)
        teleop = DeviceTeleop({a: dev for a in dev.arms}, strict=c.strict)
        teleop.open()
        return teleop
