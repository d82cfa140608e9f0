"""lerobot's ACT and diffusion as learners: the columns of a dataset sampled in lerobot's
windows (``action_delta_indices``, ``observation_delta_indices``) for
:func:`sherlearn.train.loop.fit`; the model is
:class:`sherlearn.policies.lerobot_policies.LerobotModule` (lerobot's own loss)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sherlearn.errors import ConfigError
from sherlearn.policies.lerobot_policies import (
    ACT_DEFAULTS,
    DIFFUSION_DEFAULTS,
    ENV_STATE,
    FORCE,
    STATE,
    LerobotModule,
    lerobot_config,
)
from sherlearn.policies.specs import ACTION_KEY
from sherlearn.train.data import Columns, window


@dataclass
class LerobotLearner:
    """ACT or diffusion on the columns of a dataset."""

    kind: str
    columns: Columns
    overrides: dict[str, Any]
    module: LerobotModule

    @classmethod
    def create(cls, kind: str, columns: Columns, chunk: int | None = None,
               n_action_steps: int | None = None, images: bool = False,
               temporal_ensemble: float | None = None) -> LerobotLearner:
        if images:
            if not columns.image_keys:
                raise ConfigError(f"--images: dataset {columns.root} has no camera features")
            raise ConfigError("--images: camera features are not wired into the in-memory "
                              "sampler yet; train state-only (drop --images)")
        over = dict(ACT_DEFAULTS if kind == "act" else DIFFUSION_DEFAULTS)
        size_key = "chunk_size" if kind == "act" else "horizon"
        if chunk:
            over[size_key] = chunk
        if n_action_steps:
            over["n_action_steps"] = n_action_steps
        over["n_action_steps"] = min(over["n_action_steps"], over[size_key])
        if temporal_ensemble is not None:
            if kind != "act":
                raise ConfigError("--temporal-ensemble is ACT's; diffusion replans every "
                                  "--n-action-steps")
            over.update(temporal_ensemble_coeff=temporal_ensemble, n_action_steps=1)
        shapes = {STATE: columns.specs[STATE].shape, ENV_STATE: columns.specs[FORCE].shape,
                  ACTION_KEY: columns.specs[ACTION_KEY].shape}
        stats = {STATE: columns.stats[STATE], ENV_STATE: columns.stats[FORCE],
                 ACTION_KEY: columns.stats[ACTION_KEY]}
        try:
            lr_cfg = lerobot_config(kind, shapes, over)
        except (ValueError, NotImplementedError) as err:
            raise ConfigError(f"lerobot {kind} config: {err}") from err
        return cls(kind, columns, over, LerobotModule(kind, lr_cfg, shapes, stats))

    @property
    def _cfg(self) -> Any:
        return self.module.policy.config

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        c, cfg = self.columns, self._cfg
        idx = rng.integers(0, c.num_frames, size=batch_size)
        act, pad = window(c.arrays[ACTION_KEY], idx, np.asarray(cfg.action_delta_indices),
                          c.ep_start, c.ep_end)
        out = {ACTION_KEY: torch.from_numpy(act), "action_is_pad": torch.from_numpy(pad)}
        obs_offsets = cfg.observation_delta_indices
        for src, dst in ((STATE, STATE), (FORCE, ENV_STATE)):
            if obs_offsets is None:
                out[dst] = torch.from_numpy(c.arrays[src][idx])
            else:
                val, _ = window(c.arrays[src], idx, np.asarray(obs_offsets), c.ep_start, c.ep_end)
                out[dst] = torch.from_numpy(val)
        return out

    def checkpoint_config(self) -> dict[str, Any]:
        specs = self.columns.specs
        return {
            "kind": self.kind,
            "features": {"inputs": self.columns.input_features((STATE, FORCE)),
                         "action": specs[ACTION_KEY].to_json()},
            **self.columns.selection_config(),
            "model": {"lerobot_overrides": self.overrides,
                      "lerobot_type": self._cfg.type,
                      "shapes": {STATE: list(specs[STATE].shape), ENV_STATE: list(specs[FORCE].shape),
                                 ACTION_KEY: list(specs[ACTION_KEY].shape)}},
            "dataset": {"root": self.columns.root, "frames": self.columns.num_frames,
                        "episodes": self.columns.num_episodes, "fps": self.columns.fps},
        }
