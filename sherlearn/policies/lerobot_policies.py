"""lerobot's own ACT and diffusion policies, configured for sherlearn's features.

    observation.state         -> lerobot OBS_STATE        (FeatureType.STATE)
    observation.sclera_force  -> OBS_ENV_STATE            (FeatureType.ENV)
    observation.images.*      -> VISUAL (``train --images``: the dataset's decoded video frames,
                                 float (C, H, W) in [0, 1]; at run time the camera's frame,
                                 (H, W, 3) uint8 as recorded; MEAN_STD with lerobot's per-channel
                                 statistics; lerobot's ResNet-18 without pretrained weights)
    action                    -> ACTION: the nominal twist

lerobot's models and losses are used unchanged (``ACTPolicy.forward``: L1 + KL of its VAE;
``DiffusionPolicy.forward``: the denoising loss) and so are their ``select_action`` queues at
run time. The normalisation is ours (:class:`~sherlearn.policies.checkpoint.Normalizer`, the
dataset's lerobot stats, in the lerobot modes: MEAN_STD for ACT, MIN_MAX for diffusion's state
and action) so that it is stored in the same safetensors file as every other policy kind.
Defaults are sized for CPU (dim_model 128, 2 encoder layers, chunk 20 run 10 at a time; diffusion down_dims 64-128-256).

Checkpoints are in lerobot's own layout, so ``ACTPolicy.from_pretrained(DIR)`` /
``DiffusionPolicy.from_pretrained(DIR)`` load them: ``config.json`` is lerobot's (with its
``type``), ``model.safetensors`` the policy's weights under lerobot's names, and
``policy_preprocessor.json`` / ``policy_postprocessor.json`` (+ their state files) lerobot's
processors holding our normalisation, with statistics chosen so that lerobot's formulas give
exactly ours (:meth:`LerobotModule.lerobot_stats`). Beside them, sherlearn's ``sherlearn.json``
and ``normalization.safetensors`` (see :mod:`sherlearn.policies.checkpoint`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from sherlearn.errors import ConfigError
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.specs import ACTION_KEY

STATE, FORCE = "observation.state", "observation.sclera_force"
ENV_STATE = "observation.environment_state"  # lerobot's key for the sclera force here
IMAGE_PREFIX = "observation.images."  # lerobot's camera keys (VISUAL)


def is_image(key: str) -> bool:
    return key.startswith(IMAGE_PREFIX)

# lerobot config overrides, per kind (CPU-sized; no pretrained backbone: nothing downloads)
ACT_DEFAULTS: dict[str, Any] = {
    "chunk_size": 20, "n_action_steps": 10, "dim_model": 128, "n_heads": 4,
    "dim_feedforward": 512, "n_encoder_layers": 2, "n_decoder_layers": 1,
    "n_vae_encoder_layers": 2, "latent_dim": 32, "dropout": 0.1, "kl_weight": 10.0,
    "pretrained_backbone_weights": None,
}
DIFFUSION_DEFAULTS: dict[str, Any] = {
    "n_obs_steps": 2, "horizon": 16, "n_action_steps": 8, "down_dims": [64, 128, 256],
    "diffusion_step_embed_dim": 64, "noise_scheduler_type": "DDIM", "num_train_timesteps": 100,
    "num_inference_steps": 10, "pretrained_backbone_weights": None, "use_group_norm": True,
    "crop_shape": None,
}


def lerobot_config(kind: str, shapes: dict[str, tuple[int, ...]], overrides: dict[str, Any]
                    ) -> Any:
    from lerobot.configs.types import FeatureType, PolicyFeature

    inputs = {}
    for key, shape in shapes.items():
        if key == ACTION_KEY:
            continue
        ftype = (FeatureType.STATE if key == STATE else FeatureType.ENV if key == ENV_STATE
                 else FeatureType.VISUAL)  # a camera: (C, H, W)
        inputs[key] = PolicyFeature(type=ftype, shape=tuple(shape))
    outputs = {ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=tuple(shapes[ACTION_KEY]))}
    over = dict(overrides)
    common = {"input_features": inputs, "output_features": outputs, "device": "cpu",
              "push_to_hub": False,
              "normalization_mapping": _norm_mapping(kind, over.pop("normalization_mapping", None))}
    if kind == "act":
        from lerobot.policies.act.configuration_act import ACTConfig

        return ACTConfig(**common, **over)
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    over["down_dims"] = tuple(over["down_dims"])
    if over.get("crop_shape") is not None:  # --images: JSON's list, lerobot's tuple
        over["crop_shape"] = tuple(over["crop_shape"])
    return DiffusionConfig(**common, **over)


def _norm_mapping(kind: str, over: dict[str, str] | None = None) -> dict[str, Any]:
    """lerobot's modes per feature type, ENV included (lerobot's own defaults leave the
    environment state unnormalised; ours normalises the sclera force as the state); ``over``:
    modes by name replacing the defaults (``train --action-norm quantiles``: ``{"ACTION":
    "QUANTILES"}``)."""
    from lerobot.configs.types import NormalizationMode

    low_dim = NormalizationMode.MEAN_STD if kind == "act" else NormalizationMode.MIN_MAX
    modes = {"VISUAL": NormalizationMode.MEAN_STD, "STATE": low_dim, "ENV": low_dim,
             "ACTION": low_dim}
    modes.update({k: NormalizationMode(v) for k, v in (over or {}).items()})
    return modes


def _ftype(key: str) -> str:
    return "ACTION" if key == ACTION_KEY else "ENV" if key == ENV_STATE else "STATE"


def _policy_class(kind: str) -> Any:
    if kind == "act":
        from lerobot.policies.act.modeling_act import ACTPolicy

        return ACTPolicy
    from sherlearn.errors import MissingDependencyError

    try:
        import diffusers  # noqa: F401
    except ImportError as err:
        raise MissingDependencyError(
            "lerobot's diffusion policy needs diffusers: pip install 'diffusers>=0.38,<0.40' "
            "(lerobot[diffusion])") from err
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    return DiffusionPolicy


def _norm_stats(modes: dict[str, Any], stats: dict[str, dict[str, Any]]
                ) -> dict[str, dict[str, Any]]:
    """lerobot's modes as mean/std: MEAN_STD as it is (ACT's default); MIN_MAX (diffusion's
    state and action) the mid-range and half-range, [min, max] -> [-1, 1]; QUANTILES the same
    on [q01, q99] (its 1st and 99th percentiles: ``--action-norm quantiles``)."""
    from lerobot.configs.types import NormalizationMode

    out = {}
    for key, st in stats.items():
        mode = NormalizationMode.MEAN_STD if is_image(key) else modes[_ftype(key)]
        lo_hi = {NormalizationMode.MIN_MAX: ("min", "max"),
                 NormalizationMode.QUANTILES: ("q01", "q99")}.get(mode)
        if lo_hi is None:
            out[key] = {"mean": st["mean"], "std": st["std"]}
            continue
        if lo_hi[0] not in st or lo_hi[1] not in st:
            raise ConfigError(f"{key}: {mode.value} normalisation needs its {lo_hi[0]} and "
                              f"{lo_hi[1]} statistics, which the dataset's meta/stats.json "
                              "lacks (lerobot's augment_dataset_quantile_stats.py adds them)")
        lo, hi = np.asarray(st[lo_hi[0]]), np.asarray(st[lo_hi[1]])
        out[key] = {"mean": (hi + lo) / 2, "std": (hi - lo) / 2}
    return out


class LerobotModule(nn.Module):
    """A lerobot policy plus our normalisation; ``forward(batch)`` is lerobot's own loss."""

    def __init__(self, kind: str, lr_config: Any, shapes: dict[str, tuple[int, ...]],
                 stats: dict[str, dict[str, Any]] | None = None) -> None:
        super().__init__()
        self.kind = kind
        self.policy = _policy_class(kind)(lr_config)
        # a camera is normalised per channel: its (C,) statistics
        flat = {k: int(s[0]) if is_image(k) else int(np.prod(s)) for k, s in shapes.items()}
        modes = self.policy.config.normalization_mapping
        self.norm = Normalizer(stats=_norm_stats(modes, stats) if stats else None, shapes=flat)
        self.keys = [k for k in flat if k != ACTION_KEY and not is_image(k)]
        self.image_keys = [k for k in flat if is_image(k)]

    def normalise(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        out = dict(batch)
        for k in (*self.keys, ACTION_KEY):
            if k in out:
                out[k] = self.norm(k, out[k])
        for k in self.image_keys:  # (..., C, H, W) in [0, 1]
            if k in out:
                out[k] = (out[k] - self.norm.mean(k)[:, None, None]) / self.norm.std(k)[:, None, None]
        return out

    def lerobot_stats(self) -> dict[str, dict[str, torch.Tensor]]:
        """Statistics for lerobot's normaliser that reproduce :class:`Normalizer` exactly.

        Ours: ``(x - m) / (s + e)`` and ``x (s + e) + m`` (``e`` = 1e-5). lerobot's MEAN_STD
        divides by ``std + 1e-8`` and multiplies back by ``std``: std = s + e - 1e-8 for the
        inputs, s + e for the action. Its MIN_MAX, ``2 (x - min) / (max - min) - 1``, is ours with
        min, max = m -/+ (s + e) (m and s being the mid-range and half-range here); its
        QUANTILES the same formula on q01, q99."""
        from lerobot.configs.types import NormalizationMode

        lr_eps = 1e-8  # lerobot's NormalizerProcessorStep default
        modes = self.policy.config.normalization_mapping
        out: dict[str, dict[str, torch.Tensor]] = {}
        for key in self.image_keys:  # MEAN_STD, lerobot's (C, 1, 1) layout
            mean, std = self.norm.mean(key), self.norm.std(key)
            out[key] = {"mean": mean[:, None, None], "std": std[:, None, None] - lr_eps}
        for key in (*self.keys, ACTION_KEY):
            mean, half = self.norm.mean(key), self.norm.std(key)  # std() includes our eps
            mode = modes[_ftype(key)]
            if mode == NormalizationMode.MIN_MAX:
                out[key] = {"min": mean - half, "max": mean + half}
            elif mode == NormalizationMode.QUANTILES:
                out[key] = {"q01": mean - half, "q99": mean + half}
            else:
                out[key] = {"mean": mean, "std": half if key == ACTION_KEY else half - lr_eps}
        return {k: {s: v.detach().clone() for s, v in st.items()} for k, st in out.items()}

    def write_lerobot_files(self, folder: Path) -> None:
        """lerobot's ``config.json`` (with its ``type``) and its pre/post-processors (our
        normalisation) into ``folder``; the weights are written by the checkpoint module."""
        from lerobot.policies.factory import make_pre_post_processors

        cfg = self.policy.config
        cfg._save_pretrained(folder)
        pre, post = make_pre_post_processors(cfg, dataset_stats=self.lerobot_stats())
        pre.save_pretrained(folder)
        post.save_pretrained(folder)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        loss, info = self.policy.forward(self.normalise(batch))
        return loss, {k: float(v) for k, v in (info or {}).items() if isinstance(v, int | float | np.number)}


class LerobotActor:
    """Acting through lerobot's ``select_action`` (its own action queue / observation history)."""

    def __init__(self, module: LerobotModule) -> None:
        self.module = module.eval()

    def reset(self) -> None:
        self.module.policy.reset()

    @torch.no_grad()
    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        batch = {STATE: torch.as_tensor(obs[STATE])[None],
                 ENV_STATE: torch.as_tensor(obs[FORCE])[None]}
        for k in self.module.image_keys:  # the camera's (H, W, 3) frame, 0..255
            batch[k] = torch.as_tensor(obs[k]).permute(2, 0, 1)[None].float() / 255.0
        action = self.module.policy.select_action(self.module.normalise(batch))
        return self.module.norm.inverse(ACTION_KEY, action)[0].numpy()


def build(config: dict[str, Any]) -> tuple[nn.Module, Callable[[], LerobotActor]]:
    m = config["model"]
    kind = config["kind"]
    shapes = {k: tuple(v) for k, v in m["shapes"].items()}
    module = LerobotModule(kind, lerobot_config(kind, shapes, dict(m["lerobot_overrides"])),
                           shapes)
    return module, lambda: LerobotActor(module)
