"""The record loop behind ``sherlearn record``: sessions into a dataset and a full-rate log.

Per attempt at an episode::

    env.reset(seed) -> operator.reset()
    every control tick (the shared loop, sherlearn.robot.runner.iterate):
        operator(obs) -> nominal twist -> env.step (safety layer -> robot) -> frame
        frame -> MCAP log (every tick)
        frame -> dataset  (every ``stride``-th tick, stride = control rate / fps)
    end of the trial, or a control: end early (save) | re-record (discard, same seed) | stop
    save_episode(condition)  (finalize + commit: crash-safe)    -> reset phase

Ctrl-C or an exception discards the episode being recorded (saved ones stay) and says so.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.record.dataset import (
    DEFAULT_REPO_ID,
    DEFAULT_ROBOT_TYPE,
    MICROSCOPE_KEY,
    EpisodeWriter,
    dataset_features,
)
from sherlearn.record.operators import OperatorSpec, make_operator

SAFETY_MODES = ("barrier", "paper", "off")


@dataclass(frozen=True)
class RecordConfig:
    """What ``sherlearn record`` records. Validated when built.

    Attributes:
        root: dataset folder. repo_id: its label (``LeRobotDataset(repo_id, root=...)``).
        episodes: episodes to save in this session.
        fps: dataset frame rate; must divide the control rate (100 Hz) exactly.
        seed: seed of dataset episode 0; episode i uses ``seed + i`` (a re-record reuses it).
        safety, mode, posture, operator: the condition, recorded with each episode
            (operator: a name of sherlearn.record.operators, e.g. ``scripted`` or
            ``simulated``, or ``package.module:factory``).
        episode_time_s: longest episode (the trial's time limit) [s].
        reset_time_s: pause between episodes [s] (right arrow skips it).
        video: record ``observation.images.microscope`` (offscreen, MUJOCO_GL=egl).
        log: write the full-rate MCAP log; log_path: where (default beside the dataset,
            ``<root>.logs/session-<UTC time>.mcap``).
        keyboard: listen for right/left/escape (None: when stdin is a TTY).
        checkpoint_every: commit the dataset every N saved episodes (1: kill-safe).
    """

    root: Path
    repo_id: str = DEFAULT_REPO_ID
    episodes: int = 1
    fps: int = 100
    seed: int = 0
    safety: str = "barrier"
    mode: str = "bmat"
    posture: str = "sitting"
    operator: str = "scripted"
    resume: bool = False
    episode_time_s: float = 60.0
    reset_time_s: float = 0.0
    video: bool = False
    video_size: tuple[int, int] = (240, 240)
    log: bool = True
    log_path: Path | None = None
    keyboard: bool | None = None
    progress: bool = True
    checkpoint_every: int = 1
    robot_type: str = DEFAULT_ROBOT_TYPE

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.safety not in SAFETY_MODES:
            raise ConfigError(f"unknown safety mode {self.safety!r}; choose one of: "
                              f"{', '.join(SAFETY_MODES)}")
        OperatorSpec(self.mode, self.posture, self.seed)  # validates mode and posture
        if not (self.episode_time_s > 0 and math.isfinite(self.episode_time_s)):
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


class Controls:
    """End early / re-record / stop, set by keys (lerobot's listener) or by :meth:`poll`.

    Subclass and override :meth:`poll` to drive the controls from code (tests, scripts).
    """

    def __init__(self, keyboard: bool | None = None) -> None:
        self.events = {"exit_early": False, "rerecord_episode": False, "stop_recording": False}
        self._listener: Any = None
        use_keys = sys.stdin.isatty() if keyboard is None else keyboard
        if use_keys:
            try:
                from lerobot.utils.keyboard_input import init_keyboard_listener

                self._listener, self.events = init_keyboard_listener()
            except Exception as err:  # noqa: BLE001 - no TTY/display: run without keys
                print(f"sherlearn record: keyboard controls unavailable ({err})",
                      file=sys.stderr)

    @property
    def listening(self) -> bool:
        return self._listener is not None

    def poll(self, attempt: int, tick: int) -> None:
        """Called every control tick; the default does nothing."""

    def clear(self) -> None:
        self.events["exit_early"] = False
        self.events["rerecord_episode"] = False

    def close(self) -> None:
        if self._listener is not None:
            try:
                self._listener.stop()
            except Exception:  # noqa: BLE001, S110 - best effort on exit
                pass
            self._listener = None


@dataclass
class RecordResult:
    saved: list[int] = field(default_factory=list)
    discarded: int = 0
    log_path: Path | None = None
    stopped: bool = False
    total_episodes: int = 0
    recovered: list[str] = field(default_factory=list)


BAR_FORMAT = ("{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim "
              "[{elapsed}<{remaining}, {rate_noinv_fmt}{postfix}]")


def make_env(cfg: RecordConfig) -> Any:
    """The simulated pair for ``cfg`` (unwrapped VesselFollowingEnv)."""
    if cfg.video:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym

    import sherlearn.env  # noqa: F401 - registers the environment

    kwargs: dict[str, Any] = {"safety": cfg.safety, "time_limit_s": cfg.episode_time_s}
    if cfg.video:
        kwargs.update(render_mode="rgb_array", height=cfg.video_size[0], width=cfg.video_size[1])
    return gym.make("sherlearn/VesselFollowing-v0", **kwargs).unwrapped


def _render(env: Any) -> NDArray[np.uint8]:
    try:
        img = env.render()
    except Exception as err:  # noqa: BLE001 - GL context errors vary by platform
        raise ConfigError(f"--video: offscreen rendering failed ({err}); set MUJOCO_GL=egl "
                          "before anything imports mujoco") from None
    return np.ascontiguousarray(img)


def record_session(cfg: RecordConfig, controls: Controls | None = None,
                   env: Any = None, out: Any = None) -> RecordResult:
    """Record ``cfg.episodes`` episodes; see the module docstring for the loop."""
    from tqdm import tqdm

    from sherlearn.record.foxglove_msgs import scene_of
    from sherlearn.record.mcap_log import SessionLog
    from sherlearn.robot.runner import iterate, make_frame

    out = out or sys.stdout
    env = env if env is not None else make_env(cfg)
    dt = float(env.control_dt_s)
    stride = cfg.stride(1.0 / dt)
    feats = dataset_features(cfg.video, cfg.video_size)
    if cfg.resume:
        writer = EpisodeWriter.resume(cfg.root, cfg.repo_id, cfg.fps, cfg.robot_type, feats,
                                      checkpoint_every=cfg.checkpoint_every)
    else:
        writer = EpisodeWriter.create(cfg.root, cfg.repo_id, cfg.fps, cfg.robot_type,
                                      use_video=cfg.video, video_size=cfg.video_size,
                                      checkpoint_every=cfg.checkpoint_every)
    result = RecordResult(recovered=list(writer.recovered))
    for line in writer.recovered:
        print(f"recovered an interrupted save: {line}", file=out)
    controls = controls or Controls(cfg.keyboard)
    log = None
    if cfg.log:
        result.log_path = cfg.log_path or cfg.default_log_path()
        log = SessionLog(result.log_path, dt, {
            "dataset_fps": cfg.fps, "repo_id": cfg.repo_id, "robot_type": cfg.robot_type,
            "dataset_root": str(cfg.root), "features": dataset_features()},
            scene=scene_of(env))
    operator = make_operator(cfg.operator, OperatorSpec(cfg.mode, cfg.posture, cfg.seed, dt))
    before_step = getattr(operator, "before_step", None)
    if controls.listening:
        print("keys: right arrow = end episode (save), left arrow = re-record, esc = stop",
              file=out)
    in_episode = False
    attempt = -1  # attempts this session (saved, re-recorded or interrupted)
    try:
        while len(result.saved) < cfg.episodes and not controls.events["stop_recording"]:
            index = writer.num_episodes
            seed = cfg.seed + index
            obs, info = env.reset(seed=seed)
            if callable(getattr(operator, "reset", None)):
                operator.reset()
            task = info["task"]
            cond = {"mode": cfg.mode, "posture": cfg.posture, "operator": cfg.operator,
                    "seed": seed, "safety": cfg.safety, "fps": cfg.fps,
                    "control_rate_hz": 1.0 / dt, "episode_time_s": cfg.episode_time_s,
                    "task": task, "vessel_order": list(info["vessel_order"]),
                    "source": "sherlearn record",
                    "recorded_utc": datetime.now(UTC).isoformat(timespec="seconds")}
            attempt += 1
            if log is not None and result.log_path is not None:
                log.start_attempt(task, cond)
                cond["log"] = {"file": result.log_path.name, "attempt": log.attempt}
            in_episode = True
            image = _render(env) if cfg.video else None
            peak = [0.0, 0.0]
            # one bar per episode: which of this session's, and simulated seconds of its limit;
            # an episode that ends sooner (success, a key) closes at 100 % of its own length
            bar = tqdm(total=env.max_steps, unit="s", unit_scale=dt, bar_format=BAR_FORMAT,
                       desc=f"episode {len(result.saved) + 1}/{cfg.episodes} (index {index}, "
                       f"seed {seed})", leave=False, disable=not cfg.progress,
                       mininterval=0.25)
            tick = 0
            clock = float(info.get("time_s", 0.0))  # the robot's clock at the observation [s]
            for tick, (o, action, step_info) in enumerate(iterate(env, operator, obs,
                                                                   before_step)):
                frame: dict[str, Any] = make_frame(o, action, step_info["safety"])
                if log:
                    log.log_tick(frame, tick, clock, image if tick % stride == 0 else None)
                clock = float(step_info.get("time_s", clock + dt))
                if tick % stride == 0:
                    if image is not None:
                        frame[MICROSCOPE_KEY] = image
                    writer.add_frame(frame, task)
                if cfg.video and (tick + 1) % stride == 0:
                    image = _render(env)
                fs = frame["observation.sclera_force"]
                r, l_ = math.hypot(fs[0], fs[1]) * 1e3, math.hypot(fs[2], fs[3]) * 1e3
                peak = [max(peak[0], r), max(peak[1], l_)]
                if tick % 10 == 9:
                    bar.update(10)
                    bar.set_postfix_str(f"sclera R {r:5.1f} mN  L {l_:5.1f} mN  "
                                        f"(max {peak[0]:.0f}/{peak[1]:.0f})", refresh=False)
                controls.poll(attempt, tick)
                if controls.events["exit_early"]:
                    break
            ticks = tick + 1
            bar.total = bar.n = ticks
            bar.refresh()
            bar.close()
            if controls.events["rerecord_episode"]:
                writer.discard_episode()
                in_episode = False
                writer.prepare_next()
                if log:
                    log.end_attempt(None, "re-record")
                result.discarded += 1
                print(f"episode {index}: re-recording (attempt discarded)", file=out)
                controls.clear()
                continue
            ended_early = bool(controls.events["exit_early"]) and not bool(
                step_info.get("success", False))
            cond.update(ticks=ticks, frames=writer.frames_in_episode,
                        success=bool(step_info.get("success", False)),
                        ended_early=ended_early,
                        max_sclera_force_mN={"right": round(peak[0], 2),
                                             "left": round(peak[1], 2)})
            saved = writer.save_episode(cond)
            in_episode = False
            if log:
                log.end_attempt(saved, "ended early" if ended_early else "")
            result.saved.append(saved)
            print(f"episode {saved}: saved {cond['frames']} frames "
                  f"({ticks * dt:.2f} s, success={cond['success']}, "
                  f"max sclera force R {peak[0]:.1f} / L {peak[1]:.1f} mN)", file=out)
            stop = controls.events["stop_recording"]
            controls.clear()
            if stop:
                result.stopped = True
                break
            if len(result.saved) < cfg.episodes:
                writer.prepare_next()  # reopen the dataset while the next episode starts
            if cfg.reset_time_s > 0 and len(result.saved) < cfg.episodes:
                _reset_phase(cfg.reset_time_s, controls, out)
    except BaseException as err:
        dropped = writer.frames_in_episode
        try:
            writer.finalize()
            if log and in_episode:
                log.end_attempt(None, "interrupted")
        except Exception as err2:  # noqa: BLE001 - report, then re-raise the first error
            print(f"sherlearn record: while closing after the error: {err2}", file=sys.stderr)
        what = "interrupted" if isinstance(err, KeyboardInterrupt) else "stopped by an error"
        if in_episode:
            print(f"sherlearn record: {what} during episode {writer.num_episodes}: it was "
                  f"discarded ({dropped} frames); {writer.num_episodes} episode(s) are saved in "
                  f"{cfg.root} (resume with --resume)", file=sys.stderr)
        if log:
            log.close()
        controls.close()
        raise
    writer.finalize()
    if log:
        log.close()
    controls.close()
    result.total_episodes = writer.num_episodes
    return result


def _reset_phase(seconds: float, controls: Controls, out: Any) -> None:
    print(f"reset phase: {seconds:g} s (right arrow skips)", file=out)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not controls.events["exit_early"] \
            and not controls.events["stop_recording"]:
        time.sleep(0.05)
    controls.events["exit_early"] = False
