"""An SB3 model's training state without SB3's pickles: the optimizers' moments, SAC's
entropy coefficient and its replay buffer (the filled rows) as safetensors tensors, the rest
as JSON; ``--resume`` puts them back."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sherlearn.errors import ConfigError
from sherlearn.policies import checkpoint as ckpt
from sherlearn.policies.rl import RLModule
from sherlearn.train.shield import ShieldStats

ENT_COEF = "sac.log_ent_coef"


def save_rl(out: Path, config: dict[str, Any], module: RLModule, model: Any, step: int,
            shield: ShieldStats) -> None:
    """The checkpoint (config, weights) and the training state of ``model`` at ``step``."""
    tensors: dict[str, torch.Tensor] = {}
    opt_meta = {}
    for name, opt in _optimizers(model).items():
        t, meta = ckpt.optimizer_to_flat(opt, prefix=name)
        tensors.update(t)
        opt_meta[name] = meta
    if getattr(model, "log_ent_coef", None) is not None:
        tensors[ENT_COEF] = model.log_ent_coef.detach()
    replay = _replay_to_flat(model, tensors)
    state = {"step": step, "optimizers": opt_meta, "shield": asdict(shield), "replay": replay}
    ckpt.save_checkpoint(out, config, module, (tensors, state))


def _optimizers(model: Any) -> dict[str, torch.optim.Optimizer]:
    p = model.policy
    if hasattr(p, "actor") and hasattr(p, "critic"):
        opts = {"actor": p.actor.optimizer, "critic": p.critic.optimizer}
        if getattr(model, "ent_coef_optimizer", None) is not None:
            opts["entcoef"] = model.ent_coef_optimizer
        return opts
    return {"policy": p.optimizer}


def resume_rl(out: Path, algo: str, module: RLModule, model: Any) -> tuple[int, ShieldStats]:
    """Weights, optimizers, step, shield counts and replay buffer from ``out``."""
    conf = ckpt.read_config(out)
    if conf.get("kind") != algo:
        raise ConfigError(f"--resume: {out} holds a {conf.get('kind')!r} checkpoint, not "
                          f"{algo!r}")
    ckpt.load_weights(out, module)
    st = ckpt.load_training_state(out)
    if st is None:
        raise ConfigError(f"--resume: {out} has no training state")
    tensors, meta = st
    for name, opt in _optimizers(model).items():
        ckpt.optimizer_from_flat(opt, tensors, meta["optimizers"][name], prefix=name)
    if ENT_COEF in tensors:
        with torch.no_grad():
            model.log_ent_coef.copy_(tensors[ENT_COEF])
    if meta.get("replay"):
        _replay_from_flat(model, tensors, meta["replay"])
    model.num_timesteps = int(meta["step"])
    sh = ShieldStats(**{k: v for k, v in meta["shield"].items()})
    return int(meta["step"]), sh


_REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _replay_to_flat(model: Any, tensors: dict[str, torch.Tensor]) -> dict[str, Any] | None:
    """SAC's replay buffer (its filled rows) as tensors, without SB3's pickle; None for PPO."""
    buf = getattr(model, "replay_buffer", None)
    if buf is None:
        return None
    n = buf.buffer_size if buf.full else buf.pos
    for name in _REPLAY_FIELDS:
        arr = getattr(buf, name, None)
        if isinstance(arr, np.ndarray):
            tensors[f"replay.{name}"] = torch.from_numpy(np.ascontiguousarray(arr[:n]))
    return {"rows": int(n), "pos": int(buf.pos), "full": bool(buf.full)}


def _replay_from_flat(model: Any, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
    """Put a saved replay buffer back (the newest rows first if the new buffer is smaller)."""
    buf = model.replay_buffer
    rows = int(meta["rows"])
    if meta["full"]:  # oldest first, so that the newest survive a smaller buffer
        order = np.r_[np.arange(meta["pos"], rows), np.arange(0, meta["pos"])]
    else:
        order = np.arange(rows)
    keep = order[-buf.buffer_size:]
    for name in _REPLAY_FIELDS:
        key = f"replay.{name}"
        arr = getattr(buf, name, None)
        if key in tensors and isinstance(arr, np.ndarray):
            arr[: len(keep)] = tensors[key].numpy()[keep]
    buf.full = len(keep) == buf.buffer_size
    buf.pos = len(keep) % buf.buffer_size
