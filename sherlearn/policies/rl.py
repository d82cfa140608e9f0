"""Acting with a stable-baselines3 SAC or PPO policy trained behind the safety shield.

    observation dict --select + normalise + clip + flatten--> SB3 policy (deterministic)
        --> a in [-1, 1]^12 --x action_scale--> nominal twist

The checkpoint holds the SB3 policy's ``state_dict`` (every network), the observation
normalisation and the action scale (:class:`RLModule`); it is rebuilt here from its config
without SB3's pickles. What differs between the algorithms is one :class:`Algorithm` each
(:mod:`sherlearn.policies.algorithms`); the trainer (:mod:`sherlearn.train.rl`) reads the same ones.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from sherlearn.policies.algorithms import OBS_CLIP, algorithm
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.specs import ACTION_KEY


def flatten_obs(norm: Normalizer, inputs: tuple[str, ...],
                obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
    """The observation's ``inputs``, normalised, concatenated and clipped to +-OBS_CLIP."""
    with torch.no_grad():
        parts = [norm(k, torch.as_tensor(np.asarray(obs[k], dtype=np.float32))) for k in inputs]
    return np.clip(torch.cat(parts).numpy(), -OBS_CLIP, OBS_CLIP).astype(np.float32)


class RLModule(nn.Module):
    """What the checkpoint holds: the SB3 policy (all its networks) and the normalisation."""

    def __init__(self, policy: nn.Module, norm: Normalizer, scale: NDArray[np.float32]) -> None:
        super().__init__()
        self.policy = policy
        self.norm = norm
        self.register_buffer("action_scale", torch.as_tensor(scale, dtype=torch.float32))


class RLActor:
    """Deterministic action of the trained SB3 policy, as the nominal twist."""

    def __init__(self, module: RLModule, inputs: tuple[str, ...]) -> None:
        self.module = module.eval()
        self.inputs = inputs

    def reset(self) -> None:
        pass

    @torch.no_grad()
    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        x = flatten_obs(self.module.norm, self.inputs, obs)
        policy: Any = self.module.policy
        scale: Any = self.module.action_scale
        a, _ = policy.predict(x, deterministic=True)
        out: NDArray[np.float32] = (np.clip(a, -1, 1) * scale.numpy()).astype(np.float32)
        return out


def build(config: dict[str, Any]) -> tuple[nn.Module, Callable[[], RLActor]]:
    """(module to load weights into, actor) from a checkpoint's config (see loader)."""
    m = config["model"]
    inputs = tuple(m["inputs"])
    dims = {k: int(v) for k, v in m["dims"].items()}
    policy = algorithm(config["kind"]).policy(sum(dims[k] for k in inputs), dims[ACTION_KEY],
                                              list(m["net_arch"]))
    module = RLModule(policy, Normalizer(shapes={k: dims[k] for k in inputs}),
                      np.ones(dims[ACTION_KEY], np.float32))
    return module, lambda: RLActor(module, inputs)
