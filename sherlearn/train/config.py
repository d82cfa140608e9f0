"""The trainers' settings, written once: the CLI's defaults and help come from here.

Importing this module imports neither torch nor stable-baselines3 (``sherlearn --help``
reads it).
"""

from __future__ import annotations

from dataclasses import dataclass

from sherlearn.errors import ConfigError
from sherlearn.policies.algorithms import ALGORITHMS, algorithm
from sherlearn.policies.specs import DEFAULT_INPUTS


@dataclass(frozen=True)
class TrainConfig:
    """What every supervised learner shares (CLI flags of ``sherlearn train``)."""

    steps: int = 5000
    batch_size: int = 256  # per process
    lr: float = 1e-3
    weight_decay: float = 0.0
    grad_clip_norm: float = 10.0
    warmup_steps: int = 100
    cosine: bool = True  # cosine decay to 10% of lr after warm-up
    seed: int = 0
    save_every: int = 0  # 0: only at the end
    log_every: int = 25
    val_episodes: int | None = None  # held out for the open-loop error; None: default_val_episodes

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        if self.save_every < 0 or self.warmup_steps < 0:
            raise ConfigError("save_every and warmup_steps must be >= 0")
        if self.val_episodes is not None and self.val_episodes < 0:
            raise ConfigError(f"val_episodes must be >= 0, got {self.val_episodes}")


def default_val_episodes(episodes: int) -> int:
    """Episodes held out by default: 10 % (rounded), at least 1 from 5 episodes, none below."""
    return 0 if episodes < 5 else max(1, round(0.1 * episodes))


RL_KINDS: tuple[str, ...] = tuple(a.name for a in ALGORITHMS)


@dataclass(frozen=True)
class SupervisedDefaults:
    """A supervised kind's defaults for ``--steps``, ``--batch-size`` and ``--lr``."""

    kind: str
    steps: int
    batch_size: int
    lr: float


SUPERVISED: tuple[SupervisedDefaults, ...] = (
    SupervisedDefaults("bc", 5000, 256, 1e-3),
    SupervisedDefaults("act", 3000, 32, 1e-4),
    SupervisedDefaults("diffusion", 3000, 64, 1e-4),
)
SUPERVISED_KINDS: tuple[str, ...] = tuple(d.kind for d in SUPERVISED)


def supervised_defaults(kind: str) -> SupervisedDefaults:
    for d in SUPERVISED:
        if d.kind == kind:
            return d
    raise ConfigError(f"unknown supervised policy {kind!r}; choose one of: "
                      f"{', '.join(SUPERVISED_KINDS)}")


@dataclass(frozen=True)
class ModelOptions:
    """A supervised policy's shape (``None``: the kind's own default)."""

    chunk: int | None = None  # actions predicted per observation (diffusion: its horizon)
    n_action_steps: int | None = None  # actions executed before replanning
    images: bool = False  # act/diffusion: the dataset's camera features too
    temporal_ensemble: float | None = None  # act: ACT's temporal ensembling coefficient
    action_norm: str | None = None  # act/diffusion: lerobot's mode for the action (quantiles)


@dataclass(frozen=True)
class RLConfig:
    """RL behind the shield (``sherlearn train --policy sac|ppo``).

    ``batch_size`` None is the algorithm's own default (:class:`~sherlearn.policies.algorithms.
    Algorithm`); ``learning_starts`` applies to off-policy algorithms without a warm start.
    """

    algo: str = "sac"
    total_steps: int = 20000
    seed: int = 0
    safety: str = "barrier"
    episode_s: float = 15.0
    net_arch: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    batch_size: int | None = None
    learning_starts: int = 1000
    warm_start_steps: int = 2000
    inputs: tuple[str, ...] = DEFAULT_INPUTS

    def __post_init__(self) -> None:
        algo = algorithm(self.algo)
        if self.batch_size is None:
            object.__setattr__(self, "batch_size", algo.batch_size)
        if self.total_steps < 1 or self.episode_s <= 0:
            raise ConfigError("total_steps must be >= 1 and episode_s > 0")
        if self.batch < 1 or not self.lr > 0 or self.warm_start_steps < 0:
            raise ConfigError(f"batch_size must be >= 1 (got {self.batch_size}), lr > 0 (got "
                              f"{self.lr}) and warm_start_steps >= 0")

    @property
    def batch(self) -> int:
        """``batch_size``, resolved."""
        assert self.batch_size is not None  # set in __post_init__
        return self.batch_size
