"""Learned policies that output the *nominal* twist; the safety layer stays in the env's step.

This package is for acting (models, checkpoints, the loader); it imports neither the
environment nor the recorder nor the trainers (:mod:`sherlearn.train` trains these models).

- :mod:`sherlearn.policies.bc`: behaviour cloning, a compact MLP (optionally action chunks).
- :mod:`sherlearn.policies.lerobot_policies`: lerobot's ACT and diffusion on our features.
- :mod:`sherlearn.policies.rl`: stable-baselines3 SAC / PPO (trained behind the safety shield);
  :mod:`sherlearn.policies.algorithms` says what differs between them.
- :mod:`sherlearn.policies.loader`: ``load_policy(folder)``, the one loader and acting
  interface for all of them (safetensors + JSON checkpoints, never unpickled).
- :mod:`sherlearn.policies.lerobot_pretrained`: a ``pretrained_model`` folder that lerobot's
  own trainer wrote, loaded by ``load_policy`` too.
- :mod:`sherlearn.policies.specs`: the feature specs a checkpoint carries.

Importing this package imports neither torch nor lerobot; ``load_policy`` does, when called.
"""

from __future__ import annotations

from typing import Any


def load_policy(path: Any, expect_features: Any = None, **kwargs: Any) -> Any:
    """See :func:`sherlearn.policies.loader.load_policy`."""
    from sherlearn.policies.loader import load_policy as _load

    return _load(path, expect_features, **kwargs)


__all__ = ["load_policy"]
