"""Policy checkpoints: ``config.json`` + ``model.safetensors`` (+ training state to resume).

Never pickle: tensors go through safetensors, everything else through JSON, and nothing here
(nor anywhere a checkpoint is read) calls ``torch.load``. A folder holds::

    config.json               format, kind, features (names + shapes), model and training config
    model.safetensors         weights and the normalisation buffers (``norm.*``)
    training_state.safetensors / training_state.json   optimizer moments, RNG states, step

The normalisation lives in the weights file as buffers of :class:`Normalizer`, so a checkpoint
carries the dataset statistics it was trained with.

lerobot's layout (``act``, ``diffusion``; a module with ``write_lerobot_files``): lerobot's
``ACTPolicy.from_pretrained(DIR)`` needs ``config.json`` to be *its* config (with ``type``) and
``model.safetensors`` to hold the policy's weights under its own names, so there::

    config.json, policy_{pre,post}processor*.json / .safetensors   lerobot's (written by lerobot)
    model.safetensors          the lerobot policy's weights (``policy.*`` without the prefix)
    normalization.safetensors  the other tensors of the module (``norm.*``)
    sherlearn.json             what config.json holds in the plain layout; written last
    training_state.*           as above

Checkpoints of the plain layout (every kind, before lerobot's layout) still load.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from sherlearn.errors import CheckpointError

FORMAT = "sherlearn-policy"
VERSION = 1
CONFIG = "config.json"
WEIGHTS = "model.safetensors"
STATE = "training_state.safetensors"
STATE_JSON = "training_state.json"
SHERLEARN_CONFIG = "sherlearn.json"  # lerobot's layout: our config beside lerobot's config.json
NORM_WEIGHTS = "normalization.safetensors"  # lerobot's layout: the tensors outside the policy
POLICY_PREFIX = "policy."


class Normalizer(nn.Module):
    """Mean/std normalisation per feature key, as buffers (``norm.<key>.mean`` / ``.std``).

    ``(x - mean) / (std + eps)``, lerobot's MEAN_STD mode; ``eps`` keeps constant elements finite.
    """

    def __init__(self, stats: Mapping[str, Mapping[str, Any]] | None = None,
                 shapes: Mapping[str, int] | None = None, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.keys: list[str] = []
        if stats is not None:
            for k, st in stats.items():
                self._add(k, torch.as_tensor(st["mean"], dtype=torch.float32).reshape(-1),
                          torch.as_tensor(st["std"], dtype=torch.float32).reshape(-1))
        elif shapes is not None:
            for k, dim in shapes.items():
                self._add(k, torch.zeros(dim), torch.ones(dim))

    @staticmethod
    def _name(key: str) -> str:
        return key.replace(".", "__")

    def _add(self, key: str, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.keys.append(key)
        self.register_buffer(f"{self._name(key)}_mean", mean.clone())
        self.register_buffer(f"{self._name(key)}_std", std.clone())

    def mean(self, key: str) -> torch.Tensor:
        mean: torch.Tensor = getattr(self, f"{self._name(key)}_mean")
        return mean

    def std(self, key: str) -> torch.Tensor:
        std: torch.Tensor = getattr(self, f"{self._name(key)}_std")
        return std + self.eps

    def forward(self, key: str, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean(key)) / self.std(key)

    def inverse(self, key: str, x: torch.Tensor) -> torch.Tensor:
        return x * self.std(key) + self.mean(key)


def _atomic_write(path: Path, write: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def save_checkpoint(folder: str | Path, config: dict[str, Any], module: nn.Module,
                    training_state: tuple[dict[str, torch.Tensor], dict[str, Any]] | None = None
                    ) -> Path:
    """Write ``config.json`` and ``model.safetensors`` (and the training state) into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    full = {"format": FORMAT, "version": VERSION, **config}
    tensors = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    write_lerobot = getattr(module, "write_lerobot_files", None)
    if callable(write_lerobot):
        write_lerobot(folder)
        policy = {k[len(POLICY_PREFIX):]: v for k, v in tensors.items()
                  if k.startswith(POLICY_PREFIX)}
        rest = {k: v for k, v in tensors.items() if not k.startswith(POLICY_PREFIX)}
        _atomic_write(folder / WEIGHTS, lambda p: save_file(_dedupe(policy), str(p),
                                                            metadata={"format": "pt"}))
        _atomic_write(folder / NORM_WEIGHTS, lambda p: save_file(_dedupe(rest), str(p),
                                                                 metadata={"format": FORMAT}))
    else:
        _atomic_write(folder / WEIGHTS, lambda p: save_file(_dedupe(tensors), str(p),
                                                            metadata={"format": FORMAT}))
    if training_state is not None:
        st_tensors, st_json = training_state
        _atomic_write(folder / STATE, lambda p: save_file(
            {k: v.detach().cpu().contiguous() for k, v in st_tensors.items()}, str(p)))
        _atomic_write(folder / STATE_JSON, lambda p: p.write_text(json.dumps(st_json, indent=1)))
    if callable(write_lerobot):
        full["layout"] = "lerobot"
        _atomic_write(folder / SHERLEARN_CONFIG, lambda p: p.write_text(json.dumps(full, indent=2)))
    else:
        (folder / SHERLEARN_CONFIG).unlink(missing_ok=True)  # a lerobot-layout one overwritten
        _atomic_write(folder / CONFIG, lambda p: p.write_text(json.dumps(full, indent=2)))
    return folder


def _dedupe(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """safetensors refuses shared storage (tied weights): give each entry its own copy."""
    seen: set[int] = set()
    out = {}
    for k, v in tensors.items():
        ptr = v.untyped_storage().data_ptr()
        out[k] = v.clone() if ptr in seen else v
        seen.add(ptr)
    return out


def read_config(folder: str | Path) -> dict[str, Any]:
    """The checkpoint's config (``config.json``, or ``sherlearn.json`` beside lerobot's
    ``config.json``), checked to be a sherlearn policy checkpoint."""
    folder = Path(folder)
    if (folder / SHERLEARN_CONFIG).is_file():
        return _check_config(folder, folder / SHERLEARN_CONFIG, _read_json(folder / SHERLEARN_CONFIG))
    path = folder / CONFIG
    if not path.is_file():
        raise CheckpointError(f"{folder} is not a policy checkpoint (no {CONFIG}); train one with "
                              f"`sherlearn train --dataset DIR --policy bc --output {folder}`")
    try:
        cfg: dict[str, Any] = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{path} is not valid JSON: {err}") from err
    return _check_config(folder, path, cfg)


def _check_config(folder: Path, path: Path, cfg: Any) -> dict[str, Any]:
    if isinstance(cfg, dict) and "type" in cfg and "format" not in cfg:
        raise CheckpointError(f"{path} is lerobot's {cfg['type']!r} policy config with no "
                              f"sherlearn.json beside it: load it with "
                              "sherlearn.policies.load_policy (sherlearn eval --policy DIR)")
    if not isinstance(cfg, dict) or cfg.get("format") != FORMAT:
        cfg = cfg if isinstance(cfg, dict) else {}
        raise CheckpointError(f"{path} is not a sherlearn policy checkpoint (format "
                              f"{cfg.get('format')!r}, expected {FORMAT!r})")
    if not isinstance(cfg.get("version", 0), int) or cfg.get("version", 0) > VERSION:
        raise CheckpointError(f"{path} has format version {cfg['version']}; this sherlearn reads "
                              f"up to {VERSION}: upgrade sherlearn")
    if not (folder / WEIGHTS).is_file():
        raise CheckpointError(f"{folder} has {path.name} but no {WEIGHTS}")
    if cfg.get("layout") == "lerobot" and not (folder / NORM_WEIGHTS).is_file():
        raise CheckpointError(f"{folder} has {path.name} but no {NORM_WEIGHTS}")
    return cfg


def load_weights(folder: str | Path, module: nn.Module) -> None:
    """Load ``model.safetensors`` (and, in lerobot's layout, ``normalization.safetensors``)
    into ``module`` (strict: every tensor must match)."""
    folder = Path(folder)
    path = folder / WEIGHTS
    lerobot_layout = (folder / SHERLEARN_CONFIG).is_file()
    tensors = {(POLICY_PREFIX + k if lerobot_layout else k): v for k, v in _load(path).items()}
    if lerobot_layout:
        tensors.update(_load(folder / NORM_WEIGHTS))
    result = module.load_state_dict(tensors, strict=False)
    if result.missing_keys or result.unexpected_keys:
        raise CheckpointError(f"{path} does not fit the model its config.json describes: "
                              f"missing {list(result.missing_keys)[:5]}, unexpected "
                              f"{list(result.unexpected_keys)[:5]}")


def _load(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path))
    except Exception as err:  # noqa: BLE001 - safetensors raises its own and OSError
        raise CheckpointError(f"cannot read {path}: {err}") from err


def load_training_state(folder: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]] | None:
    """The optimizer/RNG tensors and the JSON beside them; None if the folder has neither."""
    folder = Path(folder)
    if not (folder / STATE).is_file() or not (folder / STATE_JSON).is_file():
        return None
    try:
        tensors = load_file(str(folder / STATE))
    except Exception as err:  # noqa: BLE001 - safetensors raises its own and OSError
        raise CheckpointError(f"cannot read {folder / STATE}: {err} (not a safetensors file? "
                              "train afresh with --force)") from None
    return tensors, _read_json(folder / STATE_JSON)


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"cannot read {path}: {err}") from None
    if not isinstance(doc, dict):
        raise CheckpointError(f"{path} holds no JSON object")
    return doc


def _check_safetensors(path: Path) -> None:
    """Open ``path``'s header only (no tensors are read): a safetensors file, or refused."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            f.keys()
    except Exception as err:  # noqa: BLE001 - safetensors raises its own and OSError
        raise CheckpointError(f"cannot read {path}: {' '.join(str(err).split())} (not a "
                              "safetensors file? train afresh with --force)") from None


def check_resumable(folder: str | Path, kind: str) -> dict[str, Any]:
    """Refuse, before anything is built, a folder that ``--resume`` could not continue: its
    ``config.json`` (a ``kind`` checkpoint), weights and training state are checked (the
    safetensors headers and the JSON), no tensor is loaded. Returns the config."""
    folder = Path(folder)
    if not (folder / CONFIG).is_file():
        raise CheckpointError(f"--resume: {folder} holds no checkpoint to resume (no {CONFIG})")
    cfg = read_config(folder)
    if cfg.get("kind") != kind:
        raise CheckpointError(f"--resume: {folder} holds a {cfg.get('kind')!r} checkpoint, not "
                              f"{kind!r}")
    if not (folder / STATE).is_file() or not (folder / STATE_JSON).is_file():
        raise CheckpointError(f"--resume: {folder} has weights but no training state ({STATE} "
                              f"and {STATE_JSON}); train afresh with --force")
    _check_safetensors(folder / WEIGHTS)
    if cfg.get("layout") == "lerobot":
        _check_safetensors(folder / NORM_WEIGHTS)
    _check_safetensors(folder / STATE)
    _read_json(folder / STATE_JSON)
    return cfg


# ---------------------------------------------------------------- optimizer state without pickle
def optimizer_to_flat(opt: torch.optim.Optimizer, prefix: str = "optim"
                      ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer's ``state_dict`` as flat tensors plus JSON (param groups, scalar state)."""
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, st in sd["state"].items():
        for name, val in st.items():
            if torch.is_tensor(val):
                tensors[f"{prefix}.{pid}.{name}"] = val
            else:
                scalars.setdefault(str(pid), {})[name] = val
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def optimizer_from_flat(opt: torch.optim.Optimizer, tensors: Mapping[str, torch.Tensor],
                        meta: Mapping[str, Any], prefix: str = "optim") -> None:
    state: dict[int, dict[str, Any]] = {}
    for key, val in tensors.items():
        if not key.startswith(prefix + "."):
            continue
        _, pid, name = key.split(".", 2)
        state.setdefault(int(pid), {})[name] = val
    for pid, sc in meta.get("scalars", {}).items():
        state.setdefault(int(pid), {}).update(sc)
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
