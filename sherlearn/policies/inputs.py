"""A policy's inputs as a stated selection: what a real robot has, unless ``--privileged``.

    default ("real robot"): observation.state without the simulator's waypoint
        (features.PRIVILEGED_STATE_NAMES) + observation.vision (when the dataset has it)
        -> the model's observation.state (lerobot's OBS_STATE); the sclera force as it is
    --privileged: the whole observation.state (+ observation.vision when present)
    either way without the state's copy of the sclera force (features.STATE_FORCE_NAMES): the
    model reads observation.sclera_force itself

The selection is stored in the checkpoint by element name (:class:`InputSelection`,
``config["selection"]``); :class:`Composer` builds the model's vector from an observation dict
(or a batch of columns) the same way at training and at run time. The normalisation statistics
of the composed vector are the sources' own (lerobot's ``meta/stats.json``) sliced element-wise
(:func:`compose_stats`): exact for mean, std, min and max. Checkpoints without a selection read
the whole state (as before) and so need the waypoint (:func:`needs_privileged`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import CheckpointError, ConfigError
from sherlearn.features import PRIVILEGED_STATE_NAMES, STATE_FORCE_NAMES
from sherlearn.policies.specs import (
    SELECTION_KEY,
    STATE_KEY,
    VISION_KEY,
    FeatureSpec,
    InputSelection,
)

NO_VISION_WARNING = (
    "warning: dataset {root} has no observation.vision: the policy sees neither the vessels nor "
    "the pins (no view of the task; its waypoint is the simulator's, left out); record it on "
    "v1 (sherlearn/VesselFollowing-v1, whose vision step writes observation.vision), or pass "
    "--privileged to train on the simulator's waypoint")


REAL_ROBOT_EXTRAS: tuple[str, ...] = (
    "observation.joint_velocity", "observation.tip_force", "observation.tip_pose",
    "observation.pedal", "observation.handle_wrench")
"""Observation features a real SHER pair also has, which ``train --add-input`` may add to the
model's state vector (encoders, the FBG tip force, forward kinematics, the pedals, the handle's
force/torque sensor)."""


def select_inputs(specs: Mapping[str, FeatureSpec], privileged: bool = False,
                  extra: tuple[str, ...] = ()) -> InputSelection:
    """The selection for a dataset whose features are ``specs`` (key -> spec with names);
    ``extra``: whole features of :data:`REAL_ROBOT_EXTRAS` appended, in order."""
    names = specs[STATE_KEY].names
    if names is None:
        raise ConfigError(f"{STATE_KEY} has no element names: cannot leave the simulator's "
                          "waypoint out (re-record with this sherlearn, or pass --privileged)")
    drop = set(STATE_FORCE_NAMES) | (set() if privileged else set(PRIVILEGED_STATE_NAMES))
    state = tuple(n for n in names if n not in drop)
    parts: list[tuple[str, tuple[str, ...]]] = [(STATE_KEY, tuple(state))]
    vision = specs.get(VISION_KEY)
    if vision is not None:
        parts.append((VISION_KEY, tuple(vision.names or ())))
    for key in extra:
        if key not in REAL_ROBOT_EXTRAS:
            raise ConfigError(f"--add-input {key}: not one of {', '.join(REAL_ROBOT_EXTRAS)}")
        spec = specs.get(key)
        if spec is None or not spec.names:
            raise ConfigError(f"--add-input {key}: the dataset has no such feature with element "
                              "names; record it with this sherlearn, or leave it out")
        parts.append((key, tuple(spec.names)))
    return InputSelection(tuple(parts), privileged=privileged)


def selection_of(config: Mapping[str, Any]) -> InputSelection | None:
    """The checkpoint config's selection; None for checkpoints from before selections."""
    sel = config.get(SELECTION_KEY)
    return None if sel is None else InputSelection.from_json(sel)


class Composer:
    """``compose(obs) -> obs'``: the selection's parts concatenated under its target (the
    source keys dropped), every other key unchanged; numpy arrays or torch tensors, any
    leading batch/time axes."""

    def __init__(self, selection: InputSelection, sources: Mapping[str, FeatureSpec]) -> None:
        self.selection = selection
        self.index = [(k, np.asarray(i, dtype=np.int64))
                      for k, i in selection.indices(dict(sources))]
        self.dim = sum(len(i) for _, i in self.index)

    def __call__(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        missing = [k for k, _ in self.index if k not in obs]
        if missing:
            raise CheckpointError(f"the policy's inputs need observation key(s) {missing}; the "
                                  f"observation has {sorted(obs)}")
        parts = [obs[k][..., i] for k, i in self.index]
        out = {k: v for k, v in obs.items() if k not in self.selection.keys}
        if isinstance(parts[0], np.ndarray):
            out[self.selection.target] = np.concatenate(parts, axis=-1)
        else:
            import torch

            out[self.selection.target] = torch.cat(parts, dim=-1)
        return out

    def spec(self) -> FeatureSpec:
        return FeatureSpec(self.selection.target, (self.dim,), self.selection.names)

    def stats(self, stats: Mapping[str, Mapping[str, Any]]) -> dict[str, NDArray[np.float32]]:
        """The composed vector's statistics: each source's, sliced element-wise."""
        return {s: np.concatenate([np.asarray(stats[k][s], dtype=np.float32).reshape(-1)[i]
                                   for k, i in self.index])
                for s in ("mean", "std", "min", "max") if all(s in stats[k] for k, _ in self.index)}


def needs_privileged(config: Mapping[str, Any], inputs: Mapping[str, Any] | None = None) -> bool:
    """Whether a checkpoint reads the simulator's waypoint (trained with ``--privileged``, or
    before input selections while reading ``observation.state``)."""
    sel = selection_of(config)
    if sel is not None:
        return any(k == STATE_KEY and set(n) & set(PRIVILEGED_STATE_NAMES) for k, n in sel.parts)
    if inputs is None:
        inputs = (config.get("features") or {}).get("inputs") or {}
    return STATE_KEY in inputs


def check_deployable(policy_or_config: Any, robot: str, path: Any = None) -> None:
    """Refuse (ConfigError) a checkpoint that needs the simulator's waypoint on ``robot="ros"``
    (where it is NaN); a :class:`~sherlearn.policies.policy.Policy`, its config, or its folder."""
    if robot != "ros":
        return
    if isinstance(policy_or_config, str | Path):
        path = policy_or_config
        config, inputs = _folder_config(Path(path))
    else:
        config = getattr(policy_or_config, "config", policy_or_config)
        inputs = getattr(policy_or_config, "inputs", None)
    if not needs_privileged(config or {}, inputs):
        return
    where = path if path is not None else getattr(policy_or_config, "path", "(config)")
    raise ConfigError(f"checkpoint {where} was trained with --privileged (the simulator's "
                      f"waypoint {', '.join(PRIVILEGED_STATE_NAMES)}, NaN on the real pair); "
                      "retrain without --privileged to run it on the real pair")


def reads_vision(folder: str | Path) -> bool:
    """Whether the checkpoint in ``folder`` reads ``observation.vision`` (so the environment
    must run its vision step, on the real pair too)."""
    config, _ = _folder_config(Path(folder))
    sel = selection_of(config or {})
    return sel is not None and VISION_KEY in sel.keys


def _folder_config(folder: Path) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """A checkpoint folder's config, read without loading weights (lerobot-train's own
    folders: no selection, the whole observation.state)."""
    import json

    from sherlearn.policies.checkpoint import CONFIG, SHERLEARN_CONFIG, read_config

    if not (folder / SHERLEARN_CONFIG).is_file():
        try:
            lerobots = json.loads((folder / CONFIG).read_text())
        except (OSError, ValueError):
            lerobots = None
        if isinstance(lerobots, dict) and "type" in lerobots and "format" not in lerobots:
            return {}, {STATE_KEY: None}
    return read_config(folder), None


STD_FLOORS: tuple[tuple[tuple[str, ...], float, str], ...] = (
    (("_tip_px", "_tip_py", "_tip_pz", "_insertion_depth", "target_dx", "target_dy",
      "target_dz", "right_x", "right_y", "right_z", "left_x", "left_y", "left_z"), 5e-4, "m"),
    (("_yaw", "_pitch", "_shaft_x", "_shaft_y", "_shaft_z"), 1e-2, "rad"),
    (("_du", "_dv", "tip_u", "tip_v"), 2e-2, "image widths"),
    (("_Fx", "_Fy"), 5e-3, "N"),
    (("_vel",), 5e-4, "m/s or rad/s"),
)
"""``train --std-floor``: the least standard deviation each input element is normalised by, by
name suffix. [E] the scale below which a policy should not react: 0.5 mm of position (the task's
reach tolerance is 0.3 mm), 0.01 rad, 2 % of the image (2.6 px), 5 mN of sclera force (the FBG's
noise is 0.3 mN, the load tens of mN), 0.5 mm/s. An element the demonstrations barely varied
(the expert's left tip moves 25 um sd sideways while the eye turns) is otherwise normalised by
its tiny spread, so a learned policy's 0.3 mm of drift reads as 12 sd, far outside anything it
was trained on."""


def std_floor(name: str) -> float:
    """The floor of :data:`STD_FLOORS` for the input element ``name`` (0: none)."""
    for suffixes, floor, _ in STD_FLOORS:
        if name.endswith(suffixes):
            return floor
    return 0.0


def floor_stats(stats: Mapping[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """``stats`` (mean, std, ...) of a vector with element ``names``, its std raised to each
    element's :func:`std_floor`."""
    out = dict(stats)
    std = np.asarray(stats["std"], dtype=np.float32).reshape(-1)
    floors = np.array([std_floor(n) for n in names], dtype=np.float32)
    out["std"] = np.maximum(std, floors).astype(np.float32)
    return out
