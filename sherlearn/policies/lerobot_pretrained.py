"""A policy that lerobot's own trainer wrote (``lerobot-train ... /pretrained_model``), acting
in sherlearn's loop.

    observation dict --its input keys, batch of 1--> lerobot preprocessor (its normalisation)
        --> policy.select_action --> lerobot postprocessor (unnormalise) --> nominal twist (12,)

Everything comes from the folder as lerobot reads it: ``PreTrainedConfig.from_pretrained``
(``config.json`` with its ``type``), ``<Type>Policy.from_pretrained`` (``model.safetensors``)
and ``make_pre_post_processors(pretrained_path=...)`` (``policy_preprocessor.json``,
``policy_postprocessor.json`` and their state files). The twist it returns is the *nominal*
command: ``sherlearn eval`` sends it through the safety layer as any other policy's.

The feature check is by key and shape (lerobot's config holds no element names): every input
the policy reads must be an observation key of the environment with the same shape, the
action must be the (12,) twist. A policy trained on camera features is refused (the
evaluation's observation holds no images).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import CheckpointError
from sherlearn.policies.policy import Policy, check_features
from sherlearn.policies.specs import ACTION_KEY, FeatureSpec

CONFIG = "config.json"
PREPROCESSOR = "policy_preprocessor.json"


def is_lerobot_pretrained(folder: Path) -> bool:
    """A folder that lerobot's ``save_pretrained`` wrote and sherlearn did not: its
    ``config.json`` names a lerobot policy ``type`` and no ``sherlearn.json`` is beside it."""
    from sherlearn.policies.checkpoint import SHERLEARN_CONFIG

    path = folder / CONFIG
    if not path.is_file() or (folder / SHERLEARN_CONFIG).is_file():
        return False
    try:
        cfg = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(cfg, dict) and isinstance(cfg.get("type"), str) and "format" not in cfg


class PretrainedActor:
    """lerobot's processors around its ``select_action`` (its own action queue)."""

    def __init__(self, policy: Any, preprocessor: Any, postprocessor: Any,
                 keys: tuple[str, ...]) -> None:
        self.policy, self.pre, self.post, self.keys = policy, preprocessor, postprocessor, keys

    def reset(self) -> None:
        self.policy.reset()
        self.pre.reset()
        self.post.reset()

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        import torch

        with torch.no_grad():
            batch = {k: torch.from_numpy(np.ascontiguousarray(obs[k]))[None] for k in self.keys}
            action = self.post(self.policy.select_action(self.pre(batch)))
        out: NDArray[np.float32] = action.detach().cpu().numpy().astype(np.float32).reshape(-1)
        return out


def load(folder: Path, expect_features: Any = None) -> Any:
    """The lerobot policy in ``folder`` as a :class:`sherlearn.policies.policy.Policy`.

    Raises:
        CheckpointError: no processor files, a config or weights lerobot cannot read, or
            features that do not match the environment's (the message names them).
    """
    if not (folder / PREPROCESSOR).is_file():
        raise CheckpointError(f"{folder} is a lerobot policy without its processors "
                              f"({PREPROCESSOR}: its normalisation); pass the pretrained_model "
                              "folder that lerobot-train wrote")
    cfg = _read_config(folder)
    inputs, action = _features(folder, cfg)
    check_features(folder, inputs, action, expect_features)
    cfg.device = "cpu"
    policy, pre, post = _instantiate(folder, cfg)
    policy.eval()
    config = {"kind": f"lerobot:{cfg.type}", "lerobot_config": json.loads(
        (folder / CONFIG).read_text())}
    actor = PretrainedActor(policy, pre, post, tuple(inputs))
    return Policy(config["kind"], actor, inputs, action, config, folder)


def _read_config(folder: Path) -> Any:
    """lerobot's ``PreTrainedConfig`` of ``folder``."""
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    try:
        import lerobot.policies  # noqa: F401 - registers the policy configs (act, diffusion, ...)
        from lerobot.configs.policies import PreTrainedConfig
    except ImportError as err:
        raise CheckpointError(f"{folder} is a lerobot policy; loading it needs lerobot "
                              f"({err})") from None
    try:
        return PreTrainedConfig.from_pretrained(folder)
    except Exception as err:  # noqa: BLE001 - draccus and lerobot raise many kinds
        raise CheckpointError(f"{folder}/{CONFIG}: lerobot cannot read it "
                              f"({' '.join(str(err).split())[:200]})") from None


def _features(folder: Path, cfg: Any) -> tuple[dict[str, FeatureSpec], FeatureSpec]:
    """Its input and action specs (by key and shape); camera inputs are refused."""
    from lerobot.configs.types import FeatureType

    inputs = {k: FeatureSpec(k, tuple(int(s) for s in ft.shape))
              for k, ft in cfg.input_features.items()}
    visual = [k for k, ft in cfg.input_features.items() if ft.type is FeatureType.VISUAL]
    if visual:
        raise CheckpointError(f"{folder}: the lerobot policy reads camera features {visual}; "
                              "sherlearn eval's observation holds no images (train it on a "
                              "state-only recording)")
    act = cfg.output_features.get(ACTION_KEY)
    if act is None:
        raise CheckpointError(f"{folder}/{CONFIG} has no {ACTION_KEY!r} output feature")
    return inputs, FeatureSpec(ACTION_KEY, tuple(int(s) for s in act.shape))


def _instantiate(folder: Path, cfg: Any) -> tuple[Any, Any, Any]:
    """The policy with its weights and its pre- and post-processors, on the CPU."""
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    try:
        policy = get_policy_class(cfg.type).from_pretrained(folder, config=cfg)
        pre, post = make_pre_post_processors(
            cfg, pretrained_path=str(folder),
            preprocessor_overrides={"device_processor": {"device": "cpu"}},
            postprocessor_overrides={"device_processor": {"device": "cpu"}})
    except CheckpointError:
        raise
    except Exception as err:  # noqa: BLE001 - lerobot, safetensors, draccus
        raise CheckpointError(f"{folder}: lerobot cannot load the {cfg.type!r} policy "
                              f"({type(err).__name__}: {' '.join(str(err).split())[:200]})"
                              ) from None
    return policy, pre, post
