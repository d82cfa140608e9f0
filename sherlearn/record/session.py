"""The record loop behind ``sherlearn record``: sessions into a dataset and a full-rate log.

Per attempt at an episode, one episode of the shared runner (sherlearn.robot.runner)::

    env.reset(seed) -> agent.reset() -> open the attempt (condition, log, progress bar)
    every control tick:
        agent(obs) -> nominal twist -> env.step (safety layer -> robot) -> frame
        frame -> MCAP log (every tick)
        frame -> dataset  (every ``stride``-th tick, stride = control rate / fps)
    end of the trial, or a control: end early (save) | re-record (discard, same seed) | stop
    save_episode(condition)  (finalize + commit: crash-safe)    -> reset phase

The agent (who drives) comes from the caller: any policy ``obs -> (12,)`` nominal twist, with
optional ``reset()`` and ``before_step(env)``; ``sherlearn record`` builds it with
``sherlearn.agents``.

Ctrl-C or an exception discards the episode being recorded (saved ones stay) and says so.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.features import VISION_FEATURE
from sherlearn.record.config import RecordConfig, RecordResult
from sherlearn.record.controls import Controls, reset_phase
from sherlearn.record.dataset import (
    MICROSCOPE_KEY,
    EpisodeWriter,
    dataset_features,
)
from sherlearn.record.microscope import FALLBACK_SIZE, Microscope, default_size
from sherlearn.robot.runner import EpisodeHooks, run_episode

__all__ = ["Controls", "RecordConfig", "RecordResult", "record_session"]


BAR_FORMAT = ("{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim "
              "[{elapsed}<{remaining}, {rate_noinv_fmt}{postfix}]")

Agent = Callable[[dict[str, NDArray[np.float32]]], NDArray[np.floating]]


def _make_env(cfg: RecordConfig) -> Any:
    """The simulated pair for ``cfg`` (``sherlearn.env.factory.make_env``)."""
    if cfg.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
    from sherlearn.env.factory import EnvConfig, make_env

    video: dict[str, Any] = {}
    if cfg.video:  # env.render() is the images' source only without a vision step
        h, w = cfg.video_size or FALLBACK_SIZE
        video = {"render_mode": "rgb_array", "height": h, "width": w}
    return make_env(EnvConfig(safety=cfg.safety, time_limit_s=cfg.episode_time_s,
                              version=cfg.version, **video))


def has_vision(env: Any) -> bool:
    """The environment's observation has ``observation.vision`` (its vision step is on)."""
    spaces = getattr(getattr(env, "observation_space", None), "spaces", None)
    return isinstance(spaces, Mapping) and VISION_FEATURE.key in spaces


def record_session(cfg: RecordConfig, agent: Agent, env: Any = None,
                   controls: Controls | None = None, out: Any = None) -> RecordResult:
    """Record ``cfg.episodes`` episodes driven by ``agent``; see the module docstring.

    Args:
        agent: who drives: ``agent(obs) -> (12,)`` nominal twist; optional ``reset()`` (each
            episode) and ``before_step(env)`` (writes ``env.handle_wrench`` / ``env.pedal``).
        env: the environment (default: the simulated pair of ``cfg``).
        controls: end early / re-record / stop (default: keys when stdin is a TTY).
        out: where the progress lines go (default stdout).
    """
    out = out or sys.stdout
    session = _Session(cfg, env if env is not None else _make_env(cfg), controls, out)
    try:
        session.run(agent)
    except BaseException as err:
        session.abort(err)
        raise
    return session.finish()


class _Session:
    """The dataset writer, the log and the controls of one ``record_session`` call."""

    def __init__(self, cfg: RecordConfig, env: Any, controls: Controls | None,
                 out: Any) -> None:
        self.cfg, self.env, self.out = cfg, env, out
        self.dt = float(env.control_dt_s)
        self.stride = cfg.stride(1.0 / self.dt)
        self.vision = has_vision(env)
        self.video_size = cfg.video_size or default_size(env)
        self.camera = Microscope(env, self.video_size) if cfg.video else None
        self.writer = _open_writer(cfg, self.vision, self.video_size)
        self.result = RecordResult(recovered=list(self.writer.recovered))
        for line in self.writer.recovered:
            print(f"recovered an interrupted save: {line}", file=out)
        self.controls = controls or Controls(cfg.keyboard)
        self.log: Any = None
        if cfg.log:
            self.result.log_path = cfg.log_path or cfg.default_log_path()
            self.log = _open_log(cfg, env, self.dt, self.result.log_path, self.vision)
        self.in_episode = False
        self.labeller: Any = None
        self.attempt = -1  # attempts this session (saved, re-recorded or interrupted)

    def run(self, agent: Agent) -> None:
        """Attempts until ``cfg.episodes`` are saved or a control stops the session."""
        cfg, controls = self.cfg, self.controls
        before_step = getattr(agent, "before_step", None)
        # a learner driving while a teacher labels (--agent dagger): the action column is the
        # teacher's command, the safety.* columns the executed one's (sherlearn.agents.dagger)
        self.labeller = agent if getattr(agent, "labels_actions", False) else None
        if controls.listening:
            print("keys: right arrow = end episode (save), left arrow = re-record, esc = stop",
                  file=self.out)
        while len(self.result.saved) < cfg.episodes and not controls.events["stop_recording"]:
            take = _Take(self, self.writer.num_episodes)
            trace = run_episode(env=self.env, policy=agent, seed=take.seed,
                                hooks=take.hooks(before_step))
            take.close_bar(trace.steps)
            if controls.events["rerecord_episode"]:
                self._rerecord(take)
                continue
            if self._save(take, trace.steps, trace.success):
                break
            if len(self.result.saved) < cfg.episodes:
                self.writer.prepare_next()  # reopen the dataset while the next episode starts
            if cfg.reset_time_s > 0 and len(self.result.saved) < cfg.episodes:
                reset_phase(cfg.reset_time_s, controls, self.out)

    def _rerecord(self, take: _Take) -> None:
        """Drop the attempt; the next one reuses its index and seed."""
        self.writer.discard_episode()
        self.in_episode = False
        self.writer.prepare_next()
        if self.log:
            self.log.end_attempt(None, "re-record")
        self.result.discarded += 1
        print(f"episode {take.index}: re-recording (attempt discarded)", file=self.out)
        self.controls.clear()

    def _save(self, take: _Take, ticks: int, success: bool) -> bool:
        """Save the attempt as an episode; True when a control stops the session."""
        controls, peak = self.controls, take.peak
        ended_early = bool(controls.events["exit_early"]) and not success
        cond = take.cond
        cond.update(ticks=ticks, frames=self.writer.frames_in_episode, success=success,
                    ended_early=ended_early,
                    max_sclera_force_mN={"right": round(peak[0], 2), "left": round(peak[1], 2)})
        saved = self.writer.save_episode(cond)
        self.in_episode = False
        if self.log:
            self.log.end_attempt(saved, "ended early" if ended_early else "")
        self.result.saved.append(saved)
        print(f"episode {saved}: saved {cond['frames']} frames "
              f"({ticks * self.dt:.2f} s, success={cond['success']}, "
              f"max sclera force R {peak[0]:.1f} / L {peak[1]:.1f} mN)", file=self.out)
        stop = controls.events["stop_recording"]
        controls.clear()
        if stop:
            self.result.stopped = True
        return bool(stop)

    def abort(self, err: BaseException) -> None:
        """Ctrl-C or an error: keep the saved episodes, drop the one being recorded, say so."""
        writer = self.writer
        dropped = writer.frames_in_episode
        try:
            writer.finalize()
            if self.log and self.in_episode:
                self.log.end_attempt(None, "interrupted")
        except Exception as err2:  # noqa: BLE001 - report, then re-raise the first error
            print(f"sherlearn record: while closing after the error: {err2}", file=sys.stderr)
        what = "interrupted" if isinstance(err, KeyboardInterrupt) else "stopped by an error"
        if self.in_episode:
            print(f"sherlearn record: {what} during episode {writer.num_episodes}: it was "
                  f"discarded ({dropped} frames); {writer.num_episodes} episode(s) are saved in "
                  f"{self.cfg.root} (resume with --resume)", file=sys.stderr)
        if self.log:
            self.log.close()
        self.controls.close()
        if self.camera is not None:
            self.camera.close()

    def finish(self) -> RecordResult:
        self.writer.finalize()
        if self.log:
            self.log.close()
        self.controls.close()
        if self.camera is not None:
            self.camera.close()
        self.result.total_episodes = self.writer.num_episodes
        return self.result


def _open_writer(cfg: RecordConfig, vision: bool, video_size: tuple[int, int]
                 ) -> EpisodeWriter:
    """A new dataset at ``cfg.root``, or the one there with ``cfg.resume``; ``vision``: with
    ``observation.vision`` (a resumed dataset without it goes on without it)."""
    feats = dataset_features(cfg.video, video_size, vision=vision)
    if cfg.resume:
        return EpisodeWriter.resume(cfg.root, cfg.repo_id, cfg.fps, cfg.robot_type, feats,
                                    checkpoint_every=cfg.checkpoint_every)
    return EpisodeWriter.create(cfg.root, cfg.repo_id, cfg.fps, cfg.robot_type,
                                use_video=cfg.video, features=feats,
                                checkpoint_every=cfg.checkpoint_every)


def _open_log(cfg: RecordConfig, env: Any, dt: float, path: Path, vision: bool) -> Any:
    """The session's full-rate MCAP log at ``path``."""
    from sherlearn.record.foxglove_msgs import scene_of
    from sherlearn.record.mcap_log import SessionLog

    return SessionLog(path, dt, {
        "dataset_fps": cfg.fps, "repo_id": cfg.repo_id, "robot_type": cfg.robot_type,
        "dataset_root": str(cfg.root), "features": dataset_features(vision=vision)},
        scene=scene_of(env))


class _Take:
    """One attempt at episode ``index``: the runner's hooks that log and record each tick."""

    def __init__(self, session: _Session, index: int) -> None:
        self.s, self.index = session, index
        self.seed = session.cfg.seed + index
        self.cond: dict[str, Any] = {}
        self.peak = [0.0, 0.0]
        self.tick = 0
        self.task = ""
        self.clock = 0.0
        self.image: NDArray[np.uint8] | None = None
        self.bar: Any = None

    def hooks(self, before_step: Callable[[Any], None] | None) -> EpisodeHooks:
        return EpisodeHooks(on_reset=self.on_reset, before_step=before_step,
                            on_frame=self.on_frame,
                            should_stop=lambda: bool(self.s.controls.events["exit_early"]),
                            trace=False)

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Open the attempt: its condition, the log's attempt, the first image, the bar."""
        s, cfg = self.s, self.s.cfg
        self.task = info["task"]
        self.cond = _condition(cfg, self.seed, s.dt, s.env, info)
        if s.labeller is not None:
            self.cond["action_labels"] = dict(s.labeller.description)
        s.attempt += 1
        if s.log is not None and s.result.log_path is not None:
            s.log.start_attempt(self.task, self.cond)
            self.cond["log"] = {"file": s.result.log_path.name, "attempt": s.log.attempt}
        s.in_episode = True
        self.image = s.camera.image() if s.camera is not None else None
        self.bar = _progress_bar(cfg, s.env, s.dt, len(s.result.saved), self.index, self.seed)
        self.clock = float(info.get("time_s", 0.0))  # the robot's clock at the observation [s]

    def on_frame(self, frame: dict[str, Any], info: dict[str, Any]) -> None:
        """One tick: the log (every tick), the dataset (every ``stride``-th), the bar."""
        s, tick = self.s, self.tick
        on_stride = tick % s.stride == 0
        if s.labeller is not None:
            frame["action"] = s.labeller.label  # float32, a new array each tick
        if s.log:
            s.log.log_tick(frame, tick, self.clock, self.image if on_stride else None)
        self.clock = float(info.get("time_s", self.clock + s.dt))
        if on_stride:
            if self.image is not None:
                frame[MICROSCOPE_KEY] = self.image
            s.writer.add_frame(frame, self.task)
        if s.camera is not None and (tick + 1) % s.stride == 0:
            self.image = s.camera.image()  # of the next tick's observation
        self._show_force(frame["observation.sclera_force"], tick)
        s.controls.poll(s.attempt, tick)
        self.tick += 1

    def _show_force(self, fs: NDArray[np.float32], tick: int) -> None:
        """The sclera forces (mN) and their peaks on the bar, every 10 ticks."""
        r, l_ = math.hypot(fs[0], fs[1]) * 1e3, math.hypot(fs[2], fs[3]) * 1e3
        peak = self.peak
        peak[0], peak[1] = max(peak[0], r), max(peak[1], l_)
        if tick % 10 == 9:
            self.bar.update(10)
            self.bar.set_postfix_str(f"sclera R {r:5.1f} mN  L {l_:5.1f} mN  "
                                     f"(max {peak[0]:.0f}/{peak[1]:.0f})", refresh=False)

    def close_bar(self, ticks: int) -> None:
        """An episode that ended sooner (success, a key) closes at 100 % of its own length."""
        self.bar.total = self.bar.n = ticks
        self.bar.refresh()
        self.bar.close()


def _condition(cfg: RecordConfig, seed: int, dt: float, env: Any,
               info: dict[str, Any]) -> dict[str, Any]:
    """The episode's condition as recorded with it (the saved fields are added at the end);
    ``version`` only off v0 (v0's conditions stay as they were)."""
    limit = cfg.episode_time_s
    if limit is None:
        limit = float(getattr(env, "time_limit_s", env.max_steps * dt))
    cond = {"mode": cfg.mode, "posture": cfg.posture, "operator": cfg.operator,
            "seed": seed, "safety": cfg.safety, "fps": cfg.fps,
            "control_rate_hz": 1.0 / dt, "episode_time_s": limit,
            "task": info["task"], "vessel_order": list(info["vessel_order"]),
            "source": "sherlearn record",
            "recorded_utc": datetime.now(UTC).isoformat(timespec="seconds")}
    if cfg.version != "v0":
        cond["version"] = cfg.version
    return cond


def _progress_bar(cfg: RecordConfig, env: Any, dt: float, saved: int, index: int,
                  seed: int) -> Any:
    """One bar per episode: which of this session's, and simulated seconds of its limit."""
    from tqdm import tqdm

    return tqdm(total=env.max_steps, unit="s", unit_scale=dt, bar_format=BAR_FORMAT,
                desc=f"episode {saved + 1}/{cfg.episodes} (index {index}, seed {seed})",
                leave=False, disable=not cfg.progress, mininterval=0.25)
