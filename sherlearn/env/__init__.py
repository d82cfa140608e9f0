"""The simulated SHER pair and the vessel-following environment.

Importing this package (or ``sherlearn``: see its docstring) registers
``sherlearn/VesselFollowing-v0`` with gymnasium by its entry-point string; nothing else loads
until ``gym.make``.

The observation's keys are lerobot's, with dots (``observation.state``, ...;
:mod:`sherlearn.features`). Wrap the environment in :class:`DotFreeKeys` for a library whose
models are keyed by observation name (stable-baselines3's ``MultiInputPolicy``: torch module
names cannot hold a dot)::

    env = DotFreeKeys(gym.make("sherlearn/VesselFollowing-v0"))   # observation_state, ...
"""

from typing import Any

from gymnasium.envs.registration import register, registry

ENV_ID = "sherlearn/VesselFollowing-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="sherlearn.env.factory:gym_entry")


def __getattr__(name: str) -> Any:
    if name == "DotFreeKeys":
        from sherlearn.env.wrappers import DotFreeKeys

        return DotFreeKeys
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_ID", "DotFreeKeys"]
