"""What ``sherlearn record`` records (:class:`RecordConfig`) and what a session did
(:class:`RecordResult`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.record.spec import DEFAULT_REPO_ID, DEFAULT_ROBOT_TYPE
from sherlearn.safety import SafetyMode

SAFETY_MODES = SafetyMode.names()


@dataclass(frozen=True)
class RecordConfig:
    """What ``sherlearn record`` records. Validated when built.

    Attributes:
        root: dataset folder. repo_id: its label (``LeRobotDataset(repo_id, root=...)``).
        episodes: episodes to save in this session.
        fps: dataset frame rate; must divide the control rate (params.CONTROL_RATE_HZ)
            exactly.
        seed: seed of dataset episode 0; episode i uses ``seed + i`` (a re-record reuses it).
        safety, mode, posture, operator: the condition, recorded with each episode
            (operator: how the caller named the agent, e.g. ``scripted``; the agent registry
            that builds it checks mode and posture).
        version: the simulated task, ``"v0"`` (the paper's phantom; the library's default, as
            :class:`~sherlearn.env.factory.EnvConfig`'s) or ``"v1"`` (the surgical world; the
            default of ``sherlearn record``); unused when the caller hands its own env.
        episode_time_s: longest episode (the trial's time limit) [s]; None: the version's
            (60 s on v0, 120 s on v1).
        reset_time_s: pause between episodes [s] (right arrow skips it).
        video: record ``observation.images.microscope`` (offscreen, MUJOCO_GL=egl), one image
            per dataset frame, at ``fps``: a lerobot video feature of ``video_size`` (height,
            width) [px]; None: the vision step's frame size where the environment has one
            (128x128 on v1: its frames are stored, nothing is rendered twice), else 96x96
            (:mod:`sherlearn.record.microscope`).

    ``observation.vision`` is recorded when the environment's observation has it (its vision
    step: v1 by default); a resumed dataset without it goes on without it.
        log: write the full-rate MCAP log; log_path: where (default beside the dataset,
            ``<root>.logs/session-<UTC time>.mcap``).
        keyboard: listen for right/left/escape (None: when stdin is a TTY).
        checkpoint_every: commit the dataset every N saved episodes (1: kill-safe).
    """

    root: Path
    repo_id: str = DEFAULT_REPO_ID
    episodes: int = 1
    fps: int = CONTROL_RATE_HZ
    seed: int = 0
    safety: str = "barrier"
    mode: str = "bmat"
    posture: str = "sitting"
    operator: str = "scripted"
    resume: bool = False
    episode_time_s: float | None = None
    reset_time_s: float = 0.0
    video: bool = False
    video_size: tuple[int, int] | None = None
    log: bool = True
    log_path: Path | None = None
    keyboard: bool | None = None
    progress: bool = True
    checkpoint_every: int = 1
    robot_type: str = DEFAULT_ROBOT_TYPE
    version: str = "v0"

    def __post_init__(self) -> None:
        from sherlearn.env.factory import VERSIONS

        if self.version not in VERSIONS:
            raise ConfigError(f"unknown task version {self.version!r}; choose one of: "
                              f"{', '.join(VERSIONS)}")
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.safety not in SAFETY_MODES:
            raise ConfigError(f"unknown safety mode {self.safety!r}; choose one of: "
                              f"{', '.join(SAFETY_MODES)}")
        if self.episode_time_s is not None and not (
                self.episode_time_s > 0 and math.isfinite(self.episode_time_s)):
            raise ConfigError(f"--episode-time-s must be positive, got {self.episode_time_s}")
        if not (self.reset_time_s >= 0 and math.isfinite(self.reset_time_s)):
            raise ConfigError(f"--reset-time-s must be >= 0, got {self.reset_time_s}")
        if self.checkpoint_every < 1:
            raise ConfigError("--checkpoint-every must be >= 1")

    def stride(self, control_rate_hz: float) -> int:
        """Control ticks per dataset frame."""
        ratio = control_rate_hz / self.fps if self.fps > 0 else 0.0
        stride = round(ratio)
        if self.fps < 1 or stride < 1 or abs(ratio - stride) > 1e-9:
            n = round(control_rate_hz)
            valid = [d for d in range(n, 0, -1) if n % d == 0]
            raise ConfigError(f"--fps {self.fps} does not divide the {control_rate_hz:g} Hz "
                              f"control rate; choose one of: {', '.join(map(str, valid))}")
        return stride

    def default_log_path(self) -> Path:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        return self.root.parent / f"{self.root.name}.logs" / f"session-{stamp}.mcap"


@dataclass
class RecordResult:
    saved: list[int] = field(default_factory=list)
    discarded: int = 0
    log_path: Path | None = None
    stopped: bool = False
    total_episodes: int = 0
    recovered: list[str] = field(default_factory=list)
