"""The agent's side of the shield: the environment as SB3 sees it, and what the shield did.

    agent a in [-1, 1]^12 --UnitActions (x scale)--> nominal twist --env.step--> SafetyLayer
        --> robots;  observation dict --PolicyInputs (select, normalise, clip)--> Box

:class:`ShieldStats` counts the safety layer's interventions from ``info["safety"]`` (per arm:
any intervention, barrier active, AFC active, faults).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from sherlearn.params import ARMS
from sherlearn.policies.algorithms import OBS_CLIP
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.rl import flatten_obs


class PolicyInputs(gym.ObservationWrapper):
    """The observation dict as one normalised, clipped float32 vector (SB3 can't take dotted
    dict keys). Same features and normalisation as BC: ``inputs`` of the observation."""

    def __init__(self, env: gym.Env, norm: Normalizer, inputs: tuple[str, ...]) -> None:
        super().__init__(env)
        self.norm, self.inputs = norm, inputs
        space: Any = env.observation_space
        dim = sum(int(space[k].shape[0]) for k in inputs)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (dim,), np.float32)

    def observation(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        return flatten_obs(self.norm, self.inputs, obs)


class UnitActions(gym.ActionWrapper):
    """Agent actions in [-1, 1]^12, times ``scale``, are the nominal twist given to the env."""

    def __init__(self, env: gym.Env, scale: NDArray[np.float32]) -> None:
        super().__init__(env)
        self.scale = scale.astype(np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, scale.shape, np.float32)

    def action(self, action: NDArray[np.floating]) -> NDArray[np.float32]:
        return (np.clip(action, -1.0, 1.0) * self.scale).astype(np.float32)


def _per_arm() -> dict[str, int]:
    return dict.fromkeys(ARMS, 0)


@dataclass
class ShieldStats:
    """What the shield did during training (counted from ``info["safety"]``)."""

    steps: int = 0
    episodes: int = 0
    successes: int = 0
    intervened: dict[str, int] = field(default_factory=_per_arm)
    barrier_active: dict[str, int] = field(default_factory=_per_arm)
    afc_active: dict[str, int] = field(default_factory=_per_arm)
    faults: dict[str, int] = field(default_factory=_per_arm)
    # barrier, AFC or a fault (``intervened`` also counts any twist the QP had to change)
    constrained: dict[str, int] = field(default_factory=_per_arm)
    max_sclera_force_mN: float = 0.0
    episode_returns: list[float] = field(default_factory=list)
    pins_per_episode: list[int] = field(default_factory=list)

    def count(self, info: dict[str, Any], reward: float, done: bool) -> None:
        self.steps += 1
        rep = info.get("safety")
        if rep is not None:
            for arm in ARMS:
                a = rep[arm]
                self.intervened[arm] += int(a.intervened)
                self.barrier_active[arm] += int(a.barrier_active)
                self.afc_active[arm] += int(any(a.afc_active))
                self.faults[arm] += int(a.fault != 0)
                self.constrained[arm] += int(a.barrier_active or any(a.afc_active) or a.fault != 0)
        force = info.get("true_sclera_force")
        if force is not None:
            self.max_sclera_force_mN = max(self.max_sclera_force_mN, 1e3 * max(
                float(np.linalg.norm(force["right"])), float(np.linalg.norm(force["left"]))))
        self._ret = getattr(self, "_ret", 0.0) + reward
        if done:
            self.episodes += 1
            self.successes += int(bool(info.get("success")))
            self.episode_returns.append(round(self._ret, 3))
            self.pins_per_episode.append(len(info.get("pins_touched", ())))
            self._ret = 0.0

    def summary(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k not in ("episode_returns",)}
        d["intervention_rate"] = {a: n / max(1, self.steps) for a, n in self.intervened.items()}
        d["barrier_rate"] = {a: n / max(1, self.steps) for a, n in self.barrier_active.items()}
        d["mean_return_last_10"] = (float(np.mean(self.episode_returns[-10:]))
                                    if self.episode_returns else None)
        d["episode_returns"] = self.episode_returns[-50:]
        return d
