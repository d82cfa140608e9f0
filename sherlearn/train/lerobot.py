"""lerobot's ACT and diffusion as learners: the columns of a dataset sampled in lerobot's
windows (``action_delta_indices``, ``observation_delta_indices``) for
:func:`sherlearn.train.loop.fit`; the model is
:class:`sherlearn.policies.lerobot_policies.LerobotModule` (lerobot's own loss).

With ``--images`` the dataset's camera features (``observation.images.microscope``) are decoded
into memory once (:mod:`sherlearn.train.frames`, uint8) and sampled with the same windows, as
float (C, H, W) in [0, 1] (lerobot's VISUAL layout); diffusion crops them (random at training,
centred at run time: lerobot's ``crop_shape``, 7/8 of the side as in its PushT example)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import torch
from numpy.typing import NDArray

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
from sherlearn.policies.specs import ACTION_KEY, FeatureSpec
from sherlearn.train.data import Columns, window
from sherlearn.train.frames import Frames

ACTION_NORMS = {"quantiles": "QUANTILES", "min_max": "MIN_MAX", "mean_std": "MEAN_STD"}
"""``train --action-norm``: lerobot's normalisation modes for the action."""
CROP_FRACTION = 0.875  # diffusion's crop of a camera frame (lerobot's PushT: 84 of 96 px)


@dataclass
class LerobotLearner:
    """ACT or diffusion on the columns of a dataset."""

    kind: str
    columns: Columns
    overrides: dict[str, Any]
    module: LerobotModule
    frames: Frames | None = None  # --images: the camera features, row k = columns row k

    @classmethod
    def create(cls, kind: str, columns: Columns, chunk: int | None = None,
               n_action_steps: int | None = None, images: bool = False,
               temporal_ensemble: float | None = None, action_norm: str | None = None
               ) -> LerobotLearner:
        """``action_norm``: ``"quantiles"``: the action normalised on its 1st-99th percentiles
        (lerobot's QUANTILES) instead of the kind's default (ACT mean/std, diffusion min/max)."""
        frames = _camera_frames(columns) if images else None
        over = dict(ACT_DEFAULTS if kind == "act" else DIFFUSION_DEFAULTS)
        if action_norm is not None:
            if action_norm not in ACTION_NORMS:
                raise ConfigError(f"--action-norm {action_norm!r}: one of {', '.join(ACTION_NORMS)}")
            over["normalization_mapping"] = {"ACTION": ACTION_NORMS[action_norm]}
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
        if frames is not None:
            shapes.update({k: frames.shape(k) for k in frames.arrays})
            stats.update(frames.stats)
            if kind == "diffusion" and over.get("crop_shape") is None:
                _, h, w = frames.shape(next(iter(frames.arrays)))
                over["crop_shape"] = [round(CROP_FRACTION * h), round(CROP_FRACTION * w)]
        try:
            lr_cfg = lerobot_config(kind, shapes, over)
        except (ValueError, NotImplementedError) as err:
            raise ConfigError(f"lerobot {kind} config: {err}") from err
        return cls(kind, columns, over, LerobotModule(kind, lr_cfg, shapes, stats), frames)

    @property
    def _cfg(self) -> Any:
        return self.module.policy.config

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        return self.batch(self.columns.draw(rng, batch_size))

    def batch(self, idx: NDArray[np.int64]) -> dict[str, torch.Tensor]:
        """lerobot's windows of rows ``idx`` (action chunk, pad mask, observation history)."""
        c, cfg = self.columns, self._cfg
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
        out.update(self.camera_batch(idx))
        return out

    def camera_batch(self, idx: NDArray[np.int64]) -> dict[str, torch.Tensor]:
        """The camera frames of rows ``idx`` (with the observation window, if the policy has
        one), float in [0, 1]: (B, C, H, W) or (B, T, C, H, W); empty without ``--images``."""
        if self.frames is None:
            return {}
        c, offsets = self.columns, self._cfg.observation_delta_indices
        out = {}
        for key, arr in self.frames.arrays.items():
            val = arr[idx] if offsets is None else \
                window(cast(Any, arr), idx, np.asarray(offsets), c.ep_start, c.ep_end)[0]
            out[key] = torch.from_numpy(val).float().div_(255.0)
        return out

    def _camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        """The camera inputs' (C, H, W), lerobot's VISUAL shapes; empty without ``--images``."""
        return {} if self.frames is None else {k: self.frames.shape(k) for k in self.frames.arrays}

    def _camera_specs(self) -> dict[str, FeatureSpec]:
        """The camera inputs as the policy reads them at run time: (H, W, 3) uint8 frames."""
        return {k: FeatureSpec(k, (h, w, ch), ("height", "width", "channels"))
                for k, (ch, h, w) in self._camera_shapes().items()}

    def checkpoint_config(self) -> dict[str, Any]:
        specs = self.columns.specs
        return {
            "kind": self.kind,
            "features": {"inputs": {**self.columns.input_features((STATE, FORCE)),
                                    **{k: v.to_json() for k, v in self._camera_specs().items()}},
                         "action": specs[ACTION_KEY].to_json()},
            **self.columns.selection_config(),
            "model": {"lerobot_overrides": self.overrides,
                      "lerobot_type": self._cfg.type,
                      "shapes": {STATE: list(specs[STATE].shape), ENV_STATE: list(specs[FORCE].shape),
                                 ACTION_KEY: list(specs[ACTION_KEY].shape),
                                 **{k: list(v) for k, v in self._camera_shapes().items()}}},
            "dataset": {"root": self.columns.root, "frames": self.columns.num_frames,
                        "episodes": self.columns.num_episodes, "fps": self.columns.fps},
        }


def _camera_frames(columns: Columns) -> Frames:
    """``--images``: the dataset's camera features decoded for ``columns``' rows."""
    from sherlearn.train.frames import load_frames

    if not columns.image_keys:
        raise ConfigError(f"--images: dataset {columns.root} has no camera features; record "
                          "one with `sherlearn record --video`")
    frames = load_frames(columns)
    print(f"--images: decoded {', '.join(frames.arrays)} for {columns.num_frames} frames "
          f"({frames.nbytes / 2**20:.0f} MiB in memory)", file=sys.stderr)
    return frames
