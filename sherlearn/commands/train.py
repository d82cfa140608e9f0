"""``sherlearn train``: a policy from a recorded dataset (bc, act, diffusion) or the env (sac, ppo).

Distributed: ``accelerate launch --multi_gpu --num_processes N --num_machines 1 --mixed_precision no
--dynamo_backend no -m sherlearn.cli train ...`` runs the same training in N processes (data
parallel, torch DDP; gloo on a CPU-only machine, where ``--multi_gpu`` just selects accelerate's
torchrun launcher); no accelerate config file is needed. ``torchrun --nproc_per_node N -m
sherlearn.cli train ...`` works too.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from sherlearn.commands._args import (
    add_safety_argument,
    check_output_folder,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    seed,
)
from sherlearn.policies.algorithms import ALGORITHMS
from sherlearn.policies.inputs import REAL_ROBOT_EXTRAS
from sherlearn.train.config import (
    RL_KINDS,
    SUPERVISED,
    SUPERVISED_KINDS,
    ModelOptions,
    RLConfig,
    TrainConfig,
    supervised_defaults,
)

DESCRIPTION = (
    "Train a policy that outputs the nominal 12-D twist. bc/act/diffusion learn from a LeRobot "
    "dataset recorded by `sherlearn record`; sac/ppo learn in the MuJoCo environment behind the "
    "safety layer (the shield), optionally warm-started from a dataset. The checkpoint "
    "(config.json + model.safetensors) goes to --output and loads with `sherlearn eval --policy "
    "OUTPUT`. Run across processes with `accelerate launch --multi_gpu --num_processes N "
    "--num_machines 1 --mixed_precision no --dynamo_backend no -m sherlearn.cli train ...` "
    "(CPU-only machines too).")


def _per_kind(field: str) -> str:
    """``bc 5000, act 3000, ...``: the supervised kinds' defaults of ``field``."""
    return ", ".join(f"{d.kind} {getattr(d, field):g}" for d in SUPERVISED)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "train", help="train a policy (bc, act, diffusion from a dataset; sac, ppo in the env)",
        description=DESCRIPTION)
    p.add_argument("--dataset", type=Path, help="LeRobot dataset folder (required for "
                   "bc/act/diffusion; optional warm start for sac/ppo)")
    p.add_argument("--policy", required=True, choices=[*SUPERVISED_KINDS, *RL_KINDS],
                   help="what to train")
    p.add_argument("--output", type=Path, required=True, help="checkpoint folder")
    p.add_argument("--steps", type=positive_int, default=None,
                   help=f"optimizer steps (default {_per_kind('steps')}) or env steps "
                   f"(sac/ppo; default {RLConfig.total_steps})")
    p.add_argument("--seed", type=seed, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true",
                   help="continue the training saved in --output up to --steps")
    p.add_argument("--force", action="store_true",
                   help="train afresh into an --output that already holds files (overwrites "
                   "its checkpoint)")
    p.add_argument("--batch-size", type=positive_int, default=None,
                   help=f"batch per process (default {_per_kind('batch_size')}, "
                   f"{', '.join(f'{a.name} {a.batch_size}' for a in ALGORITHMS)})")
    p.add_argument("--lr", type=positive_float, default=None,
                   help=f"learning rate (default {_per_kind('lr')}, sac/ppo {RLConfig.lr:g})")
    p.add_argument("--schedule", default="cosine", choices=["cosine", "constant"],
                   help=f"learning rate after a {TrainConfig.warmup_steps}-step warm-up: cosine "
                   "decay to 10%% over --steps (default; --resume to a new --steps re-shapes what "
                   "is left) or constant")
    _supervised_arguments(p)
    _rl_arguments(p)
    p.add_argument("--threads", type=positive_int, default=None,
                   help="torch CPU threads per process (default 1: on a shared CPU more threads spin)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _supervised_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--chunk", type=positive_int, default=None,
                   help="actions predicted per observation (bc default 1; act default 20; "
                   "diffusion horizon default 16)")
    p.add_argument("--n-action-steps", type=positive_int, default=None,
                   help="actions executed before the policy replans (default: bc 1, act 10, "
                   "diffusion 8)")
    p.add_argument("--temporal-ensemble", type=nonnegative_float, default=None, metavar="COEFF",
                   help="act: query every tick and average the overlapping chunks with weights "
                   "exp(-COEFF i) (ACT's temporal ensembling; the paper uses 0.01)")
    p.add_argument("--action-norm", choices=("quantiles", "min_max", "mean_std"), default=None,
                   help="act/diffusion: how the action is normalised (lerobot's modes; default "
                   "act mean_std, diffusion min_max). quantiles: on its 1st-99th percentiles, "
                   "so rare large commands do not squeeze the rest into a sliver of diffusion's "
                   "[-1, 1] (beyond them its samples are clipped)")
    p.add_argument("--fps", type=positive_int, default=None,
                   help="train on the dataset subsampled to this rate (default: as recorded)")
    p.add_argument("--images", action="store_true",
                   help="act/diffusion: also use the dataset's camera features (default: state "
                   "only)")
    p.add_argument("--privileged", action="store_true",
                   help="bc/act/diffusion: read the whole observation.state, the simulator's "
                   "waypoint (target_dx/dy/dz, target_is_pin, trial_progress) included; such a "
                   "policy is refused on --robot ros (default: the state without it, plus "
                   "observation.vision when the dataset has it)")
    p.add_argument("--add-input", action="append", metavar="KEY", choices=REAL_ROBOT_EXTRAS,
                   help="bc/act/diffusion: also read this observation feature a real pair has, "
                   "appended to the model's state (repeatable): observation.joint_velocity (the "
                   "encoders: the tool's motion, which a smooth demonstrator's command carries "
                   "over from tick to tick), observation.tip_force, observation.tip_pose, "
                   "observation.pedal, observation.handle_wrench (default: none)")
    p.add_argument("--std-floor", action="store_true",
                   help="bc/act/diffusion: normalise each input by at least its floor (0.5 mm, "
                   "0.01 rad, 2 %% of the image, 5 mN, 0.5 mm/s: STD_FLOORS in "
                   "sherlearn/policies/inputs.py) instead of the demonstrations' own spread, "
                   "which for an element they barely varied turns a policy's small drift into "
                   "many standard deviations (default: lerobot's stats as they are)")
    p.add_argument("--val-episodes", type=nonnegative_int, default=None, metavar="N",
                   help="bc/act/diffusion: hold the last N episodes out of training and report "
                   "the open-loop action error per chunk slot on them (OUTPUT/open_loop.json, "
                   ".png) at each checkpoint, beside the error of their mean action (default: "
                   "10%% of the episodes, at least 1 from 5 episodes, none below; 0: off)")
    p.add_argument("--save-every", type=nonnegative_int, default=0, help="checkpoint every N steps (0: end)")


def _rl_arguments(p: argparse.ArgumentParser) -> None:
    add_safety_argument(p, RLConfig.safety, what="; sac/ppo: the shield's mode")
    p.add_argument("--episode-s", type=positive_float, default=RLConfig.episode_s,
                   help=f"sac/ppo: episode length in simulated seconds (default "
                   f"{RLConfig.episode_s:g})")
    p.add_argument("--warm-start-steps", type=nonnegative_int, default=RLConfig.warm_start_steps,
                   help="sac/ppo with --dataset: supervised steps on the demonstrations before RL "
                   f"(default {RLConfig.warm_start_steps})")


def _check(args: argparse.Namespace) -> None:
    """Refuse what would fail (or overwrite) once training starts, before anything is built."""
    from sherlearn.errors import ConfigError

    if args.resume and args.force:
        raise ConfigError("--resume continues the checkpoint in --output and --force replaces "
                          "it: pass one of them")
    given = [f for f, on in (("--add-input", args.add_input), ("--std-floor", args.std_floor),
                             ("--privileged", args.privileged)) if on]
    if args.action_norm is not None and args.policy not in ("act", "diffusion"):
        raise ConfigError(f"--action-norm: only lerobot's act and diffusion take it, not "
                          f"--policy {args.policy}")
    if args.policy not in SUPERVISED_KINDS and given:
        raise ConfigError(f"{', '.join(given)}: only bc, act and diffusion read them; "
                          f"--policy {args.policy} trains on the environment's observation")
    if args.policy in SUPERVISED_KINDS and args.dataset is None:
        raise ConfigError(f"--policy {args.policy} needs --dataset DIR (a LeRobot dataset from "
                          "`sherlearn record`)")
    if args.dataset is not None and not args.dataset.is_dir():
        raise ConfigError(f"--dataset {args.dataset} is not a LeRobot dataset (no such folder)")
    if args.resume:
        if not args.output.is_dir():
            raise ConfigError(f"--resume: {args.output} holds no checkpoint to resume")
        from sherlearn.policies.checkpoint import check_resumable

        prev = check_resumable(args.output, args.policy)
        if args.policy in SUPERVISED_KINDS and (diff := _resume_differences(prev, args)):
            raise ConfigError(f"--resume: {args.output} was trained with other inputs or "
                              f"normalisation: {'; '.join(diff)}; pass the flags it was "
                              "trained with, or train afresh with --force")
    else:
        check_output_folder(args.output, "--output",
                            hint="--resume to continue its training or --force to train afresh",
                            force=args.force)


_ACTION_NORM_DEFAULT = {"act": "MEAN_STD", "diffusion": "MIN_MAX"}
_ACTION_NORM_MODE = {"quantiles": "QUANTILES", "min_max": "MIN_MAX", "mean_std": "MEAN_STD"}


def _resume_differences(prev: dict[str, Any], args: argparse.Namespace) -> list[str]:
    """How this run's --privileged, --add-input and --action-norm differ from those the
    checkpoint ``prev`` (its config) was trained with; empty: none, or it does not say."""
    out = []
    sel = prev.get("selection")
    if isinstance(sel, dict):
        was_priv = bool(sel.get("privileged", False))
        if was_priv != bool(args.privileged):
            out.append(f"--privileged {'given' if args.privileged else 'not given'}, the "
                       f"checkpoint {'has' if was_priv else 'has not'} it")
        was_extra = [k for k, _ in sel.get("parts", ()) if k in REAL_ROBOT_EXTRAS]
        if was_extra != list(args.add_input or ()):
            out.append(f"--add-input {list(args.add_input or ()) or 'none'}, the checkpoint "
                       f"{was_extra or 'none'}")
    default = _ACTION_NORM_DEFAULT.get(args.policy)
    if default is not None:
        over = ((prev.get("model") or {}).get("lerobot_overrides") or {})
        was = (over.get("normalization_mapping") or {}).get("ACTION", default)
        now = _ACTION_NORM_MODE[args.action_norm] if args.action_norm else default
        if was != now:
            out.append(f"--action-norm {now.lower()}, the checkpoint {was.lower()}")
    return out


def _given(**values: Any) -> dict[str, Any]:
    """The flags that were given (0 included: refused by the config, not replaced)."""
    return {k: v for k, v in values.items() if v is not None}


def train_config(args: argparse.Namespace) -> TrainConfig:
    """The supervised loop's settings: the flags given, else the kind's defaults."""
    d = supervised_defaults(args.policy)
    return TrainConfig(**{"steps": d.steps, "batch_size": d.batch_size, "lr": d.lr,
                          **_given(steps=args.steps, batch_size=args.batch_size, lr=args.lr)},
                       seed=args.seed, save_every=args.save_every, val_episodes=args.val_episodes,
                       cosine=args.schedule == "cosine")


def rl_config(args: argparse.Namespace) -> RLConfig:
    """RL's settings: the flags given, else :class:`RLConfig`'s defaults."""
    return RLConfig(algo=args.policy, seed=args.seed, safety=args.safety,
                    episode_s=args.episode_s,
                    warm_start_steps=args.warm_start_steps if args.dataset else 0,
                    **_given(total_steps=args.steps, batch_size=args.batch_size, lr=args.lr))


def run(args: argparse.Namespace) -> int:
    _check(args)
    import torch

    torch.set_num_threads(args.threads or 1)
    if args.policy in SUPERVISED_KINDS:
        from sherlearn.train.supervised import train_supervised

        model = ModelOptions(args.chunk, args.n_action_steps, args.images, args.temporal_ensemble,
                             args.action_norm)
        res: Any = train_supervised(args.policy, args.dataset, args.output, train_config(args),
                                    model, args.fps, args.resume, not args.no_progress,
                                    privileged=args.privileged,
                                    extra_inputs=tuple(args.add_input or ()),
                                    std_floor=args.std_floor)
    else:
        from sherlearn.train.rl import train_rl

        res = train_rl(rl_config(args), args.output, args.dataset, args.resume,
                       not args.no_progress)
    if os.environ.get("RANK", "0") == "0":  # under accelerate launch, the main process only
        print(res.summary())
    return 0
