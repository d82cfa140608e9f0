"""The only currency a robot backend accepts: a :class:`SafeCommand`, minted by the safety layer.

A backend's ``apply`` calls :func:`verify` and refuses anything else, so a command cannot reach
a robot without passing :class:`sherlearn.safety.SafetyLayer` (safety invariant 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import SafetyBypassError

_MINT = object()  # private to this module; only mint() holds it


@dataclass(frozen=True)
class SafeCommand:
    """Joint velocities per arm (5,) [m/s, rad/s] that the safety layer approved."""

    joint_velocity: dict[str, NDArray[np.float64]]
    stamp_s: float
    _token: object

    def __post_init__(self) -> None:
        if self._token is not _MINT:
            raise SafetyBypassError(
                "SafeCommand can only be made by sherlearn.safety.SafetyLayer; send nominal "
                "twists through SafetyLayer.tick() (or the environment's step) instead"
            )


def mint(joint_velocity: dict[str, NDArray[np.float64]], stamp_s: float) -> SafeCommand:
    """Make a command. Called by the safety layer only (a test checks the call sites)."""
    return SafeCommand({k: v.copy() for k, v in joint_velocity.items()}, stamp_s, _MINT)


def verify(command: object) -> SafeCommand:
    """What a backend calls first in ``apply``: the command must come from the safety layer."""
    if not isinstance(command, SafeCommand) or command._token is not _MINT:
        raise SafetyBypassError(
            f"robot backends accept only SafeCommand from the safety layer, got {type(command).__name__}"
        )
    return command
