"""Behaviour cloning's learner: the columns of a dataset sampled as (observation, action
chunk) windows for :func:`sherlearn.train.loop.fit`; the model is
:class:`sherlearn.policies.bc.BCModel`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from sherlearn.policies.bc import KIND, BCConfig, BCModel
from sherlearn.policies.specs import ACTION_KEY
from sherlearn.train.data import Columns, window


@dataclass
class BCLearner:
    """BC on the columns of a dataset (sampling windows for the trainer)."""

    columns: Columns
    cfg: BCConfig = field(default_factory=BCConfig)

    def __post_init__(self) -> None:
        dims = {k: int(np.prod(self.columns.specs[k].shape)) for k in
                (*self.cfg.inputs, ACTION_KEY)}
        self.dims = dims
        self.module = BCModel(self.cfg, dims, dims[ACTION_KEY], self.columns.stats)
        self._tensors = {k: torch.from_numpy(self.columns.arrays[k]) for k in dims}
        self._offsets = np.arange(self.cfg.chunk)

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        return self.batch(self.columns.draw(rng, batch_size))

    def batch(self, idx: NDArray[np.int64]) -> dict[str, torch.Tensor]:
        """The windows of rows ``idx``: the observation, the action chunk and its pad mask."""
        c = self.columns
        out = {k: self._tensors[k][idx] for k in self.cfg.inputs}
        act, pad = window(c.arrays[ACTION_KEY], idx, self._offsets, c.ep_start, c.ep_end)
        out[ACTION_KEY] = torch.from_numpy(act)
        out["action_is_pad"] = torch.from_numpy(pad)
        return out

    def checkpoint_config(self) -> dict[str, Any]:
        specs = self.columns.specs
        return {
            "kind": KIND,
            "features": {"inputs": self.columns.input_features(self.cfg.inputs),
                         "action": specs[ACTION_KEY].to_json()},
            **self.columns.selection_config(),
            "model": {**asdict(self.cfg), "dims": self.dims},
            "dataset": {"root": self.columns.root, "frames": self.columns.num_frames,
                        "episodes": self.columns.num_episodes, "fps": self.columns.fps},
        }
