"""Reinforcement learning behind the safety shield: stable-baselines3 SAC or PPO on the env.

    agent a in [-1, 1]^12 --x action_scale--> nominal twist --env.step--> SafetyLayer (shield)
        --> robots;  observation dict --select + normalise + flatten--> Box for SB3

The safety layer is inside ``VesselFollowingEnv.step``, so the agent only ever acts through it;
:class:`ShieldCounter` counts its interventions from ``info["safety"]`` (per arm: any
intervention, barrier active, AFC active, faults). The agent's action space is the unit box
scaled by ``action_scale`` (m/s, rad/s per component; by default 4x the demonstrations' action
std, capped at the joint-speed bound), which keeps exploration near the task's speeds.

Warm start (``--dataset``): before RL, the actor's deterministic action is regressed onto the
demonstrations' nominal twists (scaled to the unit box) for ``warm_start_steps`` steps.

Checkpoints: SB3's own ``save`` pickles; here only the policy's ``state_dict`` goes to
safetensors (with the observation normalisation) and the rest to JSON. ``--resume`` restores the
networks (actor, critics, targets), their optimizers, the step count and SAC's replay buffer
(as tensors in the training state: SB3's own buffer files are pickles).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from sherlearn.errors import ConfigError
from sherlearn.policies import checkpoint as ckpt
from sherlearn.policies.checkpoint import Normalizer
from sherlearn.policies.data import ACTION_KEY, DEFAULT_INPUTS, FeatureSpec

OBS_CLIP = 10.0


@dataclass(frozen=True)
class RLConfig:
    algo: str = "sac"
    total_steps: int = 20000
    seed: int = 0
    safety: str = "barrier"
    episode_s: float = 15.0
    net_arch: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    batch_size: int = 256
    learning_starts: int = 1000
    warm_start_steps: int = 2000
    inputs: tuple[str, ...] = DEFAULT_INPUTS

    def __post_init__(self) -> None:
        if self.algo not in ("sac", "ppo"):
            raise ConfigError(f"algo must be sac or ppo, got {self.algo!r}")
        if self.total_steps < 1 or self.episode_s <= 0:
            raise ConfigError("total_steps must be >= 1 and episode_s > 0")
        if self.batch_size < 1 or not self.lr > 0 or self.warm_start_steps < 0:
            raise ConfigError(f"batch_size must be >= 1 (got {self.batch_size}), lr > 0 (got "
                              f"{self.lr}) and warm_start_steps >= 0")


class PolicyInputs(gym.ObservationWrapper):
    """The observation dict as one normalised, clipped float32 vector (SB3 can't take dotted
    dict keys). Same features and normalisation as BC: ``inputs`` of the observation."""

    def __init__(self, env: gym.Env, norm: Normalizer, inputs: tuple[str, ...]) -> None:
        super().__init__(env)
        self.norm, self.inputs = norm, inputs
        space: Any = env.observation_space
        dim = sum(int(space[k].shape[0]) for k in inputs)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (dim,), np.float32)

    def observation(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        return flatten_obs(self.norm, self.inputs, obs)


def flatten_obs(norm: Normalizer, inputs: tuple[str, ...],
                obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
    with torch.no_grad():
        parts = [norm(k, torch.as_tensor(np.asarray(obs[k], dtype=np.float32))) for k in inputs]
    return np.clip(torch.cat(parts).numpy(), -OBS_CLIP, OBS_CLIP).astype(np.float32)


class UnitActions(gym.ActionWrapper):
    """Agent actions in [-1, 1]^12, times ``scale``, are the nominal twist given to the env."""

    def __init__(self, env: gym.Env, scale: NDArray[np.float32]) -> None:
        super().__init__(env)
        self.scale = scale.astype(np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, scale.shape, np.float32)

    def action(self, action: NDArray[np.floating]) -> NDArray[np.float32]:
        return (np.clip(action, -1.0, 1.0) * self.scale).astype(np.float32)


@dataclass
class ShieldStats:
    """What the shield did during training (counted from ``info["safety"]``)."""

    steps: int = 0
    episodes: int = 0
    successes: int = 0
    intervened: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    barrier_active: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    afc_active: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    faults: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    # barrier, AFC or a fault (``intervened`` also counts any twist the QP had to change)
    constrained: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    max_sclera_force_mN: float = 0.0
    episode_returns: list[float] = field(default_factory=list)
    pins_per_episode: list[int] = field(default_factory=list)

    def count(self, info: dict[str, Any], reward: float, done: bool) -> None:
        self.steps += 1
        rep = info.get("safety")
        if rep is not None:
            for arm in ("right", "left"):
                a = rep[arm]
                self.intervened[arm] += int(a.intervened)
                self.barrier_active[arm] += int(a.barrier_active)
                self.afc_active[arm] += int(any(a.afc_active))
                self.faults[arm] += int(a.fault != 0)
                self.constrained[arm] += int(a.barrier_active or any(a.afc_active) or a.fault != 0)
        force = info.get("true_sclera_force")
        if force is not None:
            self.max_sclera_force_mN = max(self.max_sclera_force_mN, 1e3 * max(
                float(np.linalg.norm(force["right"])), float(np.linalg.norm(force["left"]))))
        self._ret = getattr(self, "_ret", 0.0) + reward
        if done:
            self.episodes += 1
            self.successes += int(bool(info.get("success")))
            self.episode_returns.append(round(self._ret, 3))
            self.pins_per_episode.append(len(info.get("pins_touched", ())))
            self._ret = 0.0

    def summary(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k not in ("episode_returns",)}
        d["intervention_rate"] = {a: n / max(1, self.steps) for a, n in self.intervened.items()}
        d["barrier_rate"] = {a: n / max(1, self.steps) for a, n in self.barrier_active.items()}
        d["mean_return_last_10"] = (float(np.mean(self.episode_returns[-10:]))
                                    if self.episode_returns else None)
        d["episode_returns"] = self.episode_returns[-50:]
        return d


def make_env(cfg: RLConfig, norm: Normalizer, scale: NDArray[np.float32]) -> gym.Env:
    import sherlearn.env  # noqa: F401 - registers the environment

    env = gym.make("sherlearn/VesselFollowing-v0", safety=cfg.safety,
                   time_limit_s=cfg.episode_s).unwrapped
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


def _sb3(algo: str) -> Any:
    from stable_baselines3 import PPO, SAC

    return SAC if algo == "sac" else PPO


def _policy_module(model: Any) -> nn.Module:
    return model.policy  # type: ignore[no-any-return]


class RLModule(nn.Module):
    """What the checkpoint holds: the SB3 policy (all its networks) and the normalisation."""

    def __init__(self, policy: nn.Module, norm: Normalizer, scale: NDArray[np.float32]) -> None:
        super().__init__()
        self.policy = policy
        self.norm = norm
        self.register_buffer("action_scale", torch.as_tensor(scale, dtype=torch.float32))


def _build_sb3_policy(algo: str, obs_dim: int, act_dim: int, net_arch: list[int]) -> nn.Module:
    obs_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (obs_dim,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy(obs_space, act_space, lambda _: 0.0, net_arch=net_arch)
    from stable_baselines3.common.policies import ActorCriticPolicy

    return ActorCriticPolicy(obs_space, act_space, lambda _: 0.0, net_arch=net_arch)


class RLActor:
    """Deterministic action of the trained SB3 policy, as the nominal twist."""

    def __init__(self, module: RLModule, inputs: tuple[str, ...]) -> None:
        self.module = module.eval()
        self.inputs = inputs

    def reset(self) -> None:
        pass

    @torch.no_grad()
    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        x = flatten_obs(self.module.norm, self.inputs, obs)
        policy: Any = self.module.policy
        scale: Any = self.module.action_scale
        a, _ = policy.predict(x, deterministic=True)
        out: NDArray[np.float32] = (np.clip(a, -1, 1) * scale.numpy()).astype(np.float32)
        return out


def build(config: dict[str, Any]) -> tuple[nn.Module, Callable[[], RLActor]]:
    m = config["model"]
    inputs = tuple(m["inputs"])
    dims = {k: int(v) for k, v in m["dims"].items()}
    policy = _build_sb3_policy(config["kind"], sum(dims[k] for k in inputs), dims[ACTION_KEY],
                               list(m["net_arch"]))
    module = RLModule(policy, Normalizer(shapes={k: dims[k] for k in inputs}),
                      np.ones(dims[ACTION_KEY], np.float32))
    return module, lambda: RLActor(module, inputs)


# ---------------------------------------------------------------------------- training
def _warm_start(model: Any, algo: str, columns: Any, norm: Normalizer, inputs: tuple[str, ...],
                scale: NDArray[np.float32], steps: int, seed: int) -> dict[str, float]:
    """Regress the actor's deterministic action onto the demonstrations (unit-box targets)."""
    policy = model.policy
    x = torch.cat([norm(k, torch.from_numpy(columns.arrays[k])) for k in inputs], 1)
    x = x.clamp(-OBS_CLIP, OBS_CLIP)
    y = torch.from_numpy(columns.arrays[ACTION_KEY] / scale).clamp(-0.98, 0.98)
    params = (list(policy.actor.parameters()) if algo == "sac"
              else [p for n, p in policy.named_parameters() if "value" not in n])
    opt = torch.optim.Adam(params, lr=1e-3)
    rng = np.random.default_rng(seed)
    first = last = float("nan")
    for i in range(steps):
        idx = torch.from_numpy(rng.integers(0, x.shape[0], 256))
        if algo == "sac":
            pred = policy.actor(x[idx], deterministic=True)
        else:
            pred = policy.get_distribution(x[idx]).distribution.mean.clamp(-1, 1)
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


def train_rl(args: Any) -> RLReport:
    """``sherlearn train --policy sac|ppo`` (``args`` as the command parses them)."""
    from stable_baselines3.common.callbacks import BaseCallback

    def given(value: Any, default: Any) -> Any:  # 0 is refused by RLConfig, not replaced
        return default if value is None else value

    cfg = RLConfig(algo=args.policy, total_steps=given(args.steps, 20000), seed=args.seed,
                   safety=args.safety, episode_s=args.episode_s,
                   batch_size=given(args.batch_size, 256 if args.policy == "sac" else 64),
                   lr=given(args.lr, 3e-4), warm_start_steps=args.warm_start_steps if args.dataset else 0)
    out = Path(args.output)
    columns = None
    if args.dataset is not None:
        from sherlearn.policies.data import load_columns

        columns = load_columns(args.dataset, (*cfg.inputs, ACTION_KEY))
    from sherlearn.features import FEATURE_BY_KEY

    specs = {k: FeatureSpec(k, (FEATURE_BY_KEY[k].dim,), FEATURE_BY_KEY[k].names)
             for k in (*cfg.inputs, ACTION_KEY)}
    dims = {k: s.shape[0] for k, s in specs.items()}
    stats = columns.stats if columns is not None else None
    norm = Normalizer(stats={k: stats[k] for k in cfg.inputs}) if stats else \
        Normalizer(stats=_default_obs_stats(cfg.inputs))
    scale = default_scale(stats)
    env = make_env(cfg, norm, scale)
    torch.manual_seed(cfg.seed)
    algo = _sb3(cfg.algo)
    kw: dict[str, Any] = {"policy_kwargs": {"net_arch": list(cfg.net_arch)}, "seed": cfg.seed,
                          "learning_rate": cfg.lr, "batch_size": cfg.batch_size, "verbose": 0,
                          "device": "cpu"}
    if cfg.algo == "sac":
        kw.update(learning_starts=0 if columns is not None else cfg.learning_starts,
                  buffer_size=max(10000, cfg.total_steps), train_freq=1, gradient_steps=1)
    else:
        kw.update(n_steps=1024 if cfg.total_steps >= 8192 else 128)
    model = algo("MlpPolicy", env, **kw)
    start_step, warm = 0, {}
    shield = ShieldStats()
    module = RLModule(model.policy, norm, scale)
    if args.resume:
        start_step, shield = _resume_rl(out, cfg, module, model)
    elif columns is not None and cfg.warm_start_steps:
        warm = _warm_start(model, cfg.algo, columns, norm, cfg.inputs, scale,
                           cfg.warm_start_steps, cfg.seed)
    if start_step >= cfg.total_steps:
        raise ConfigError(f"{out} is already at step {start_step}; pass --steps > {start_step}")

    class Count(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            from tqdm import tqdm

            self.bar = tqdm(total=cfg.total_steps, initial=start_step, desc=f"{cfg.algo}",
                            disable=args.no_progress, dynamic_ncols=True)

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
    model.learn(total_timesteps=cfg.total_steps - start_step, callback=cb,
                reset_num_timesteps=not args.resume)
    cb.bar.close()
    wall = time.perf_counter() - t0
    config = {
        "kind": cfg.algo,
        "features": {"inputs": {k: specs[k].to_json() for k in cfg.inputs},
                     "action": specs[ACTION_KEY].to_json()},
        "model": {"inputs": list(cfg.inputs), "dims": dims, "net_arch": list(cfg.net_arch),
                  "algo": cfg.algo},
        "train": {**asdict(cfg), "dataset": None if args.dataset is None else str(args.dataset)},
        "step": cfg.total_steps,
        "shield": shield.summary(),
        "warm_start": warm,
    }
    tensors: dict[str, torch.Tensor] = {}
    opt_meta = {}
    for name, opt in _optimizers(model).items():
        t, meta = ckpt.optimizer_to_flat(opt, prefix=name)
        tensors.update(t)
        opt_meta[name] = meta
    if cfg.algo == "sac" and getattr(model, "log_ent_coef", None) is not None:
        tensors["sac.log_ent_coef"] = model.log_ent_coef.detach()
    replay = _replay_to_flat(model, tensors)
    state = {"step": cfg.total_steps, "optimizers": opt_meta, "shield": asdict(shield),
             "replay": replay}
    ckpt.save_checkpoint(out, config, module, (tensors, state))
    (out / "train_log.json").write_text(json.dumps({"wall_s": wall, **shield.summary(),
                                                    "warm_start": warm}, indent=1))
    return RLReport(out, cfg.algo, cfg.total_steps, wall, shield.summary(), warm)


def _default_obs_stats(inputs: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Without a dataset: scales of the task (mm positions, 0.1 N forces)."""
    from sherlearn.features import FEATURE_BY_KEY

    out = {}
    for k in inputs:
        dim = FEATURE_BY_KEY[k].dim
        std = np.full(dim, 0.1 if "force" in k else 0.01, np.float32)
        out[k] = {"mean": np.zeros(dim, np.float32), "std": std}
    return out


def _optimizers(model: Any) -> dict[str, torch.optim.Optimizer]:
    p = model.policy
    if hasattr(p, "actor") and hasattr(p, "critic"):
        opts = {"actor": p.actor.optimizer, "critic": p.critic.optimizer}
        if getattr(model, "ent_coef_optimizer", None) is not None:
            opts["entcoef"] = model.ent_coef_optimizer
        return opts
    return {"policy": p.optimizer}


def _resume_rl(out: Path, cfg: RLConfig, module: RLModule, model: Any) -> tuple[int, ShieldStats]:
    conf = ckpt.read_config(out)
    if conf.get("kind") != cfg.algo:
        raise ConfigError(f"--resume: {out} holds a {conf.get('kind')!r} checkpoint, not "
                          f"{cfg.algo!r}")
    ckpt.load_weights(out, module)
    st = ckpt.load_training_state(out)
    if st is None:
        raise ConfigError(f"--resume: {out} has no training state")
    tensors, meta = st
    for name, opt in _optimizers(model).items():
        ckpt.optimizer_from_flat(opt, tensors, meta["optimizers"][name], prefix=name)
    if "sac.log_ent_coef" in tensors:
        with torch.no_grad():
            model.log_ent_coef.copy_(tensors["sac.log_ent_coef"])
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
