"""Observation wrappers for libraries with their own rules on observation keys."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from sherlearn.features import dot_free


class DotFreeKeys(gym.ObservationWrapper[dict[str, NDArray[np.float32]], Any,
                                         dict[str, NDArray[np.float32]]]):
    """The same observation dict, each key's dots replaced by underscores
    (:func:`sherlearn.features.dot_free`: ``observation.sclera_force`` ->
    ``observation_sclera_force``), values untouched. For stable-baselines3's
    ``MultiInputPolicy``, whose per-key extractors are torch modules named by key::

        PPO("MultiInputPolicy", DotFreeKeys(gym.make("sherlearn/VesselFollowing-v0")))

    The action, the reward, ``info`` and the safety layer inside ``step`` are unchanged.
    """

    def __init__(self, env: gym.Env[dict[str, NDArray[np.float32]], Any]) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict):
            raise TypeError(f"DotFreeKeys needs a Dict observation space, got {space}")
        self.renamed: dict[str, str] = {k: dot_free(k) for k in space.spaces}
        if len(set(self.renamed.values())) != len(self.renamed):
            raise ValueError(f"observation keys collide once dots are underscores: "
                             f"{sorted(space.spaces)}")
        self.observation_space = gym.spaces.Dict(
            {new: space.spaces[old] for old, new in self.renamed.items()})

    def observation(self, observation: dict[str, NDArray[np.float32]]
                    ) -> dict[str, NDArray[np.float32]]:
        return {new: observation[old] for old, new in self.renamed.items()}
