"""Reinforcement learning behind the safety shield: stable-baselines3 SAC or PPO on the env.

    agent a in [-1, 1]^12 --x action_scale--> nominal twist --env.step--> SafetyLayer (shield)
        --> robots;  observation dict --select + normalise + flatten--> Box for SB3

The safety layer is inside ``VesselFollowingEnv.step``, so the agent only ever acts through it
(:mod:`sherlearn.train.shield` counts its interventions). The agent's action space is the unit
box scaled by ``action_scale`` (m/s, rad/s per component; by default 4x the demonstrations'
action std, capped at the joint-speed bound), which keeps exploration near the task's speeds.

Warm start (``--dataset``): before RL, the actor's deterministic action is regressed onto the
demonstrations' nominal twists (scaled to the unit box) for ``warm_start_steps`` steps.

Checkpoints: SB3's own ``save`` pickles; here only the policy's ``state_dict`` goes to
safetensors (with the observation normalisation) and the rest to JSON. ``--resume`` restores the
networks (actor, critics, targets), their optimizers, the step count and SAC's replay buffer
(:mod:`sherlearn.train.rl_state`). What differs between SAC and PPO is their
:class:`~sherlearn.policies.algorithms.Algorithm`.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.policies.algorithms import OBS_CLIP, Algorithm, algorithm
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.rl import RLModule
from sherlearn.policies.specs import ACTION_KEY, FeatureSpec
from sherlearn.train.config import RLConfig
from sherlearn.train.data import Columns, load_columns
from sherlearn.train.rl_state import resume_rl, save_rl
from sherlearn.train.shield import PolicyInputs, ShieldStats, UnitActions


def make_shielded_env(cfg: RLConfig, norm: Normalizer, scale: NDArray[np.float32]) -> gym.Env:
    """The simulated environment (the shield in its step) as the agent sees it: a flat
    normalised observation, actions in the unit box."""
    from sherlearn.env.factory import EnvConfig, make_env

    env = make_env(EnvConfig(safety=cfg.safety, time_limit_s=cfg.episode_s))
    return UnitActions(PolicyInputs(env, norm, cfg.inputs), scale)


def default_scale(stats: dict[str, dict[str, Any]] | None) -> NDArray[np.float32]:
    from sherlearn.env.vessel_env import action_bound

    bound = action_bound()
    if stats is None:
        return (bound * 0.25).astype(np.float32)
    std = np.asarray(stats[ACTION_KEY]["std"], dtype=np.float32)
    # 4 std of the demonstrations; components the demonstrator never used get a small range
    out: NDArray[np.float32] = np.clip(np.maximum(4.0 * std, 0.02 * bound), 1e-6, bound).astype(np.float32)
    return out


def _default_obs_stats(inputs: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Without a dataset: scales of the task (mm positions, 0.1 N forces)."""
    from sherlearn.features import FEATURE_BY_KEY

    out = {}
    for k in inputs:
        dim = FEATURE_BY_KEY[k].dim
        std = np.full(dim, 0.1 if "force" in k else 0.01, np.float32)
        out[k] = {"mean": np.zeros(dim, np.float32), "std": std}
    return out


def _normalizer(inputs: tuple[str, ...], stats: dict[str, Any] | None) -> Normalizer:
    if stats:
        return Normalizer(stats={k: stats[k] for k in inputs})
    return Normalizer(stats=_default_obs_stats(inputs))


def _specs(inputs: tuple[str, ...]) -> dict[str, FeatureSpec]:
    from sherlearn.features import FEATURE_BY_KEY

    return {k: FeatureSpec(k, (FEATURE_BY_KEY[k].dim,), FEATURE_BY_KEY[k].names)
            for k in (*inputs, ACTION_KEY)}


def _sb3_kwargs(cfg: RLConfig, algo: Algorithm, warm: bool) -> dict[str, Any]:
    starts = 0 if warm else cfg.learning_starts
    return {"policy_kwargs": {"net_arch": list(cfg.net_arch)}, "seed": cfg.seed,
            "learning_rate": cfg.lr, "batch_size": cfg.batch, "verbose": 0, "device": "cpu",
            **algo.sb3_kwargs(cfg.total_steps, starts)}


def warm_start(model: Any, algo: Algorithm, columns: Columns, norm: Normalizer,
               inputs: tuple[str, ...], scale: NDArray[np.float32], steps: int, seed: int
               ) -> dict[str, float]:
    """Regress the actor's deterministic action onto the demonstrations (unit-box targets)."""
    policy = model.policy
    x = torch.cat([norm(k, torch.from_numpy(columns.arrays[k])) for k in inputs], 1)
    x = x.clamp(-OBS_CLIP, OBS_CLIP)
    y = torch.from_numpy(columns.arrays[ACTION_KEY] / scale).clamp(-0.98, 0.98)
    opt = torch.optim.Adam(algo.actor_parameters(policy), lr=1e-3)
    rng = np.random.default_rng(seed)
    first = last = float("nan")
    for i in range(steps):
        idx = torch.from_numpy(rng.integers(0, x.shape[0], 256))
        pred: Any = algo.mean_action(policy, x[idx])
        loss = (pred - y[idx]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        last = float(loss.detach())
        first = last if i == 0 else first
    return {"warm_start_loss_first": first, "warm_start_loss_last": last}


@dataclass
class RLReport:
    output: Path
    algo: str
    steps: int
    wall_s: float
    shield: dict[str, Any]
    warm: dict[str, float]

    def summary(self) -> str:
        s = self.shield
        return (f"trained {self.algo} for {self.steps} env steps behind the shield ({self.wall_s:.0f} s): "
                f"{s['episodes']} episodes, {s['successes']} completed, mean return (last 10) "
                f"{s['mean_return_last_10']}; shield intervened on "
                f"{s['intervened']['right']}/{s['steps']} right and {s['intervened']['left']}/"
                f"{s['steps']} left ticks (barrier/AFC/fault on {s['constrained']['right']} right, "
                f"{s['constrained']['left']} left), max sclera force {s['max_sclera_force_mN']:.1f} mN;"
                f" checkpoint in {self.output}/")


def _learn(model: Any, cfg: RLConfig, shield: ShieldStats, start: int, resume: bool,
           progress: bool) -> float:
    """``model.learn`` up to ``cfg.total_steps``, counting the shield; the wall time."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Count(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.bar = tqdm(total=cfg.total_steps, initial=start, desc=f"{cfg.algo}",
                            disable=not progress, dynamic_ncols=True)

        def _on_step(self) -> bool:
            for info, r, d in zip(self.locals["infos"], self.locals["rewards"],
                                  self.locals["dones"], strict=True):
                shield.count(info, float(r), bool(d))
            self.bar.update(1)
            if shield.steps % 200 == 0:
                self.bar.set_postfix(episodes=shield.episodes, ret=shield.summary()[
                    "mean_return_last_10"], shield=f"{shield.intervened['right']}")
            return True

    t0 = time.perf_counter()
    cb = Count()
    model.learn(total_timesteps=cfg.total_steps - start, callback=cb,
                reset_num_timesteps=not resume)
    cb.bar.close()
    return time.perf_counter() - t0


def _checkpoint_config(cfg: RLConfig, shield: ShieldStats, warm: dict[str, float],
                       dataset: str | Path | None) -> dict[str, Any]:
    specs = _specs(cfg.inputs)
    return {
        "kind": cfg.algo,
        "features": {"inputs": {k: specs[k].to_json() for k in cfg.inputs},
                     "action": specs[ACTION_KEY].to_json()},
        "model": {"inputs": list(cfg.inputs), "dims": {k: s.shape[0] for k, s in specs.items()},
                  "net_arch": list(cfg.net_arch), "algo": cfg.algo},
        "train": {**asdict(cfg), "dataset": None if dataset is None else str(dataset)},
        "step": cfg.total_steps,
        "shield": shield.summary(),
        "warm_start": warm,
    }


def train_rl(cfg: RLConfig, output: str | Path, dataset: str | Path | None = None,
             resume: bool = False, progress: bool = True) -> RLReport:
    """Train ``cfg.algo`` in the environment behind the shield (warm-started from the
    demonstrations in ``dataset`` if given); the checkpoint goes to ``output``."""
    out, algo = Path(output), algorithm(cfg.algo)
    columns = None if dataset is None else load_columns(dataset, (*cfg.inputs, ACTION_KEY))
    stats = None if columns is None else columns.stats
    norm, scale = _normalizer(cfg.inputs, stats), default_scale(stats)
    env = make_shielded_env(cfg, norm, scale)
    torch.manual_seed(cfg.seed)
    model = algo.sb3()("MlpPolicy", env, **_sb3_kwargs(cfg, algo, warm=columns is not None))
    module = RLModule(model.policy, norm, scale)
    start, shield, warm = 0, ShieldStats(), dict[str, float]()
    if resume:
        start, shield = resume_rl(out, cfg.algo, module, model)
    elif columns is not None and cfg.warm_start_steps:
        warm = warm_start(model, algo, columns, norm, cfg.inputs, scale, cfg.warm_start_steps,
                          cfg.seed)
    if start >= cfg.total_steps:
        raise ConfigError(f"{out} is already at step {start}; pass --steps > {start}")
    wall = _learn(model, cfg, shield, start, resume, progress)
    save_rl(out, _checkpoint_config(cfg, shield, warm, dataset), module, model,
            cfg.total_steps, shield)
    (out / "train_log.json").write_text(json.dumps({"wall_s": wall, **shield.summary(),
                                                    "warm_start": warm}, indent=1))
    return RLReport(out, cfg.algo, cfg.total_steps, wall, shield.summary(), warm)
