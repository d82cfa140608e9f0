"""One loader and one acting interface for every trained policy.

    load_policy(folder) -> Policy;  policy(observation dict) -> nominal twist (12,) float32

Whatever the kind (``bc``, ``act``, ``diffusion``, ``sac``, ``ppo``), a checkpoint folder is
``config.json`` + ``model.safetensors`` (see :mod:`sherlearn.policies.checkpoint`); nothing is
unpickled and ``torch.load`` is never called. The policy outputs the *nominal* twist: the
safety layer is not inside it, it stays in the environment's step.

A folder that lerobot's own trainer wrote (``lerobot-train``'s ``pretrained_model``: lerobot's
``config.json`` with its ``type``, no ``sherlearn.json``) loads too, through lerobot's
``from_pretrained`` and its processors (:mod:`sherlearn.policies.lerobot_pretrained`); its kind
is ``lerobot:<type>``.

The feature check (:func:`sherlearn.policies.policy.check_features`): the checkpoint's input
features must match the environment's; a mismatch is refused with a :class:`CheckpointError`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sherlearn.errors import CheckpointError
from sherlearn.policies.policy import ExpectFeatures, Policy, check_features
from sherlearn.policies.specs import ACTION_KEY, FeatureSpec

# kind -> module with build(config) -> (module, make_actor)
KINDS: dict[str, str] = {
    "bc": "sherlearn.policies.bc",
    "act": "sherlearn.policies.lerobot_policies",
    "diffusion": "sherlearn.policies.lerobot_policies",
    "sac": "sherlearn.policies.rl",
    "ppo": "sherlearn.policies.rl",
}


def load_policy(path: str | Path, expect_features: ExpectFeatures | Any | None = None, *,
                threads: int | None = 1) -> Policy:
    """Load any sherlearn policy checkpoint folder for acting.

    Args:
        path: a folder written by ``sherlearn train`` (``config.json`` + ``model.safetensors``),
            or a ``pretrained_model`` folder written by ``lerobot-train``.
        expect_features: the environment's observation features: a ``gym.spaces.Dict``
            (``env.observation_space``), or a mapping key -> shape / FeatureSpec. ``None``
            checks against sherlearn's data contract (:mod:`sherlearn.features`).
        threads: torch CPU threads for this process (batch-1 inference: 1 is fastest, and
            eval's worker processes would otherwise oversubscribe the cores); None: leave as is.

    Returns:
        A :class:`Policy`: ``policy(obs_dict) -> np.ndarray (12,) float32``, the nominal twist
        (m/s, rad/s; right then left), and ``policy.reset()`` per episode.

    Raises:
        CheckpointError: not a checkpoint, unknown kind, unreadable weights, or features that
            do not match (the message names the feature).
    """
    from sherlearn.policies import checkpoint as ckpt
    from sherlearn.policies import lerobot_pretrained

    folder = Path(path)
    if lerobot_pretrained.is_lerobot_pretrained(folder):
        _set_threads(threads)
        policy: Policy = lerobot_pretrained.load(folder, expect_features)
        return policy
    config = ckpt.read_config(folder)
    kind = config.get("kind")
    if kind not in KINDS:
        raise CheckpointError(f"{folder}/config.json has kind {kind!r}; known kinds: "
                              f"{sorted(KINDS)}")
    inputs, action = _features(folder, config)
    check_features(folder, inputs, action, expect_features)
    builder: Callable[[dict[str, Any]], tuple[Any, Callable[[], Any]]] = \
        importlib.import_module(KINDS[kind]).build
    _set_threads(threads)
    module, make_actor = builder(config)
    ckpt.load_weights(folder, module)
    return Policy(kind, make_actor(), inputs, action, config, folder, _composer(config, inputs))


def _composer(config: dict[str, Any], inputs: dict[str, FeatureSpec]) -> Any:
    """The checkpoint's input selection as a composer; None before selections (whole state)."""
    from sherlearn.policies.inputs import Composer, selection_of

    sel = selection_of(config)
    if sel is None:
        return None
    try:
        return Composer(sel, inputs)
    except (KeyError, ValueError) as err:
        raise CheckpointError(f"checkpoint config's selection does not fit its inputs: "
                              f"{str(err).splitlines()[0]}") from None


def _features(folder: Path, config: dict[str, Any]) -> tuple[dict[str, FeatureSpec], FeatureSpec]:
    """The input and action specs a checkpoint's config names."""
    feats = config.get("features", {})
    try:
        inputs = {k: FeatureSpec.from_json(k, v) for k, v in feats["inputs"].items()}
        action = FeatureSpec.from_json(ACTION_KEY, feats["action"])
    except (KeyError, TypeError) as err:
        raise CheckpointError(f"{folder}/config.json lacks its feature list ({err})") from err
    return inputs, action


def _set_threads(threads: int | None) -> None:
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
