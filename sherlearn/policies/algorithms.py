"""What differs between the stable-baselines3 algorithms sherlearn trains: one
:class:`Algorithm` each (:data:`SAC`, :data:`PPO`), read by the loader
(:mod:`sherlearn.policies.rl`) and the trainer (:mod:`sherlearn.train.rl`).

Importing this module imports neither torch nor stable-baselines3 (the CLI's choices come
from :data:`ALGORITHMS`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sherlearn.errors import ConfigError

if TYPE_CHECKING:
    import torch
    from torch import nn

OBS_CLIP = 10.0
"""Normalised observations are clipped to +-OBS_CLIP (the SB3 policy's observation box)."""


def _sac_kwargs(total_steps: int, learning_starts: int) -> dict[str, Any]:
    return {"learning_starts": learning_starts, "buffer_size": max(10000, total_steps),
            "train_freq": 1, "gradient_steps": 1}


def _ppo_kwargs(total_steps: int, learning_starts: int) -> dict[str, Any]:
    return {"n_steps": 1024 if total_steps >= 8192 else 128}


def _sac_actor_parameters(policy: Any) -> list[nn.Parameter]:
    return list(policy.actor.parameters())


def _ppo_actor_parameters(policy: Any) -> list[nn.Parameter]:
    return [p for n, p in policy.named_parameters() if "value" not in n]


def _sac_mean_action(policy: Any, x: torch.Tensor) -> torch.Tensor:
    out: torch.Tensor = policy.actor(x, deterministic=True)
    return out


def _ppo_mean_action(policy: Any, x: torch.Tensor) -> torch.Tensor:
    out: torch.Tensor = policy.get_distribution(x).distribution.mean.clamp(-1, 1)
    return out


@dataclass(frozen=True)
class Algorithm:
    """One SB3 algorithm: what the trainer and the loader need to know of it.

    Attributes:
        name: the ``--policy`` spelling and the checkpoint's ``kind``.
        sb3_class: the class in ``stable_baselines3`` (``SAC``, ``PPO``).
        policy_module, policy_class: its ``MlpPolicy`` (rebuilt to load a checkpoint).
        batch_size: the default batch.
        off_policy: learns from a replay buffer; ``learning_starts`` applies (0 when
            warm-started from demonstrations).
        sb3_kwargs: ``(total_steps, learning_starts) ->`` the algorithm's own SB3 arguments.
        actor_parameters: the parameters the warm start regresses (the actor, not the critic).
        mean_action: the deterministic action as a differentiable tensor (warm start).
    """

    name: str
    sb3_class: str
    policy_module: str
    policy_class: str
    batch_size: int
    off_policy: bool
    sb3_kwargs: Callable[[int, int], dict[str, Any]]
    actor_parameters: Callable[[Any], list[nn.Parameter]]
    mean_action: Callable[[Any, torch.Tensor], torch.Tensor]

    def sb3(self) -> Any:
        import stable_baselines3

        return getattr(stable_baselines3, self.sb3_class)

    def policy(self, obs_dim: int, act_dim: int, net_arch: list[int]) -> nn.Module:
        """A fresh ``MlpPolicy`` for a flat observation and the unit action box."""
        import importlib

        import gymnasium as gym
        import numpy as np

        cls = getattr(importlib.import_module(self.policy_module), self.policy_class)
        obs_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (obs_dim,), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        module: nn.Module = cls(obs_space, act_space, lambda _: 0.0, net_arch=net_arch)
        return module


SAC = Algorithm("sac", "SAC", "stable_baselines3.sac.policies", "SACPolicy", 256, True,
                _sac_kwargs, _sac_actor_parameters, _sac_mean_action)
PPO = Algorithm("ppo", "PPO", "stable_baselines3.common.policies", "ActorCriticPolicy", 64,
                False, _ppo_kwargs, _ppo_actor_parameters, _ppo_mean_action)
ALGORITHMS: tuple[Algorithm, ...] = (SAC, PPO)


def algorithm(name: str) -> Algorithm:
    """The :class:`Algorithm` called ``name``; a ConfigError names the known ones."""
    for algo in ALGORITHMS:
        if algo.name == name:
            return algo
    raise ConfigError(f"algo must be {' or '.join(a.name for a in ALGORITHMS)}, got {name!r}")
