"""Behaviour cloning: a compact MLP from the state and sclera forces to the nominal twist.

    obs (observation.state, observation.sclera_force) --norm--> MLP --> chunk x 12 (normalised)
        --inverse norm (dataset action stats)--> nominal twist(s), m/s and rad/s

The targets are the dataset's ``action`` column: the *nominal* twist the demonstrator asked
for, before the safety layer, so the policy learns intent and the shield stays in the loop.
With ``chunk > 1`` it predicts the next ``chunk`` actions (loss masked past an episode's end,
as lerobot's ``action_is_pad``); at run time it replans every ``n_action_steps`` ticks
(default 1: always the first action of a fresh chunk, the chunk acting as an auxiliary target).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from sherlearn.errors import ConfigError
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.specs import ACTION_KEY, DEFAULT_INPUTS, FeatureSpec

KIND = "bc"


@dataclass(frozen=True)
class BCConfig:
    """Architecture of the BC policy."""

    inputs: tuple[str, ...] = DEFAULT_INPUTS
    hidden: tuple[int, ...] = (256, 256, 256)
    chunk: int = 1  # actions predicted per observation
    n_action_steps: int = 1  # actions executed before replanning (<= chunk)
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.chunk < 1:
            raise ConfigError(f"chunk must be >= 1, got {self.chunk}")
        if not 1 <= self.n_action_steps <= self.chunk:
            raise ConfigError(f"n_action_steps must be in 1..chunk={self.chunk}, got "
                              f"{self.n_action_steps}")
        if not self.hidden or min(self.hidden) < 1:
            raise ConfigError(f"hidden must be positive layer widths, got {self.hidden}")

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> BCConfig:
        return cls(inputs=tuple(d["inputs"]), hidden=tuple(d["hidden"]), chunk=int(d["chunk"]),
                   n_action_steps=int(d["n_action_steps"]), dropout=float(d.get("dropout", 0.0)))


class BCModel(nn.Module):
    """The MLP with its normalisation; ``forward(batch)`` is the training loss."""

    def __init__(self, cfg: BCConfig, dims: dict[str, int], action_dim: int = 12,
                 stats: dict[str, dict[str, Any]] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.action_dim = action_dim
        keys = {k: dims[k] for k in (*cfg.inputs, ACTION_KEY)}
        self.norm = Normalizer(stats={k: stats[k] for k in keys} if stats else None, shapes=keys)
        layers: list[nn.Module] = []
        width = sum(dims[k] for k in cfg.inputs)
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.GELU()]
            if cfg.dropout > 0:
                layers.append(nn.Dropout(cfg.dropout))
            width = h
        layers.append(nn.Linear(width, cfg.chunk * action_dim))
        self.net = nn.Sequential(*layers)

    def predict_normalised(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        x = torch.cat([self.norm(k, obs[k]) for k in self.cfg.inputs], dim=-1)
        out: torch.Tensor = self.net(x)
        return out.reshape(*x.shape[:-1], self.cfg.chunk, self.action_dim)

    def predict(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, chunk, 12) nominal twists in SI units."""
        return self.norm.inverse(ACTION_KEY, self.predict_normalised(obs))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.predict_normalised(batch)
        target = self.norm(ACTION_KEY, batch[ACTION_KEY])
        err = (pred - target).pow(2).mean(-1)  # (B, chunk)
        valid = (~batch["action_is_pad"]).float()
        loss = (err * valid).sum() / valid.sum().clamp_min(1.0)
        return loss, {}


class BCActor:
    """Acting with a trained :class:`BCModel`: one observation in, one nominal twist out."""

    def __init__(self, model: BCModel) -> None:
        self.model = model.eval()
        self._queue: deque[NDArray[np.float32]] = deque()

    def reset(self) -> None:
        self._queue.clear()

    @torch.no_grad()
    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        if not self._queue:
            batch = {k: torch.as_tensor(np.asarray(obs[k], dtype=np.float32))[None]
                     for k in self.model.cfg.inputs}
            chunk = self.model.predict(batch)[0].numpy()
            self._queue.extend(chunk[: self.model.cfg.n_action_steps])
        return self._queue.popleft()


def build(config: dict[str, Any]) -> tuple[nn.Module, Any]:
    """(module to load weights into, actor) from a checkpoint's config (see loader)."""
    m = config["model"]
    cfg = BCConfig.from_json(m)
    dims = {k: int(v) for k, v in m["dims"].items()}
    model = BCModel(cfg, dims, dims[ACTION_KEY])
    return model, lambda: BCActor(model)


def input_specs(config: dict[str, Any]) -> dict[str, FeatureSpec]:
    return {k: FeatureSpec.from_json(k, v) for k, v in config["features"]["inputs"].items()}
