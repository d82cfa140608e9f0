"""One seeded episode: the job that goes to a worker, its result, and the worker's context.

    EpisodeJob(index, seed, agent: AgentConfig, safety, ...) --WorkerContext.run-->
        env (one per safety/time limit/render, kept by the context) + agent (make_agent)
        + robot.runner.run_episode -> EpisodeResult(metrics, force trace, frames, video)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.agents import AgentConfig, make_agent, parse_agent
from sherlearn.errors import ConfigError
from sherlearn.metrics import EpisodeMetrics, episode_metrics, outcome_from_trace
from sherlearn.results import TRACE_KEYS

RENDER_EVERY = 4  # microscope video at a quarter of the control rate (25 fps of 100 Hz)
Frames = dict[str, NDArray[np.float32]]


def resolve_agent(spec: str) -> AgentConfig:
    """Map an eval spec to its AgentConfig and build it once here, to fail early.

    Raises:
        ConfigError: unknown spec, a module that fails to import, a checkpoint that does not
            fit the environment; the message says what to pass instead.
    """
    config = parse_agent(spec, what="policy")
    make_agent(config, seed=0)  # raises ConfigError on a bad spec
    return config


@dataclass(frozen=True)
class EpisodeJob:
    """One seeded episode to run (picklable, goes to a worker)."""

    index: int
    seed: int
    agent: AgentConfig
    safety: str = "barrier"
    time_limit_s: float = 60.0
    keep_frames: bool = False
    video_path: str | None = None
    condition: tuple[tuple[str, Any], ...] = ()
    version: str = "v0"


@dataclass
class EpisodeResult:
    index: int
    seed: int
    metrics: EpisodeMetrics
    trace: dict[str, NDArray[np.float32]]  # time_s + TRACE_KEYS, for figures
    task: str
    condition: dict[str, Any]
    frames: Frames | None = None  # dataset columns, for --record
    wall_s: float = 0.0
    video: str | None = None


def make_jobs(agent: AgentConfig, episodes: int, seed: int = 0, safety: str = "barrier",
              time_limit_s: float = 60.0, keep_frames: bool = False,
              video_dir: Path | None = None, condition: dict[str, Any] | None = None,
              start_index: int = 0, version: str = "v0") -> list[EpisodeJob]:
    """Episode k gets seed ``seed + k``; ``version``: the task (EnvConfig.version)."""
    if episodes < 1:
        raise ConfigError("--episodes must be >= 1")
    if not time_limit_s > 0:
        raise ConfigError("--time-limit-s must be > 0")
    cond = tuple(sorted((condition or {}).items()))
    return [EpisodeJob(start_index + k, seed + k, agent, safety, time_limit_s, keep_frames,
                       str(video_dir / f"episode_{start_index + k:04d}.mp4") if video_dir else None,
                       cond, version)
            for k in range(episodes)]


def _stack(frames: list[Frames]) -> Frames:
    if not frames:
        return {}
    return {k: np.stack([f[k] for f in frames]).astype(np.float32) for k in frames[0]}


class WorkerContext:
    """What one process keeps between its episodes: the environments it made (one per safety
    mode, time limit and rendering) and the agents built once per process (checkpoints).

    Args:
        env: run every episode on this environment (e.g. ``make_env(robot="ros")``) instead
            of making simulated ones; the caller closes it.
    """

    def __init__(self, env: Any = None) -> None:
        self.given_env = env
        self.envs: dict[tuple[str, float, bool, str], Any] = {}
        self.agents: dict[AgentConfig, Any] = {}

    def env(self, job: EpisodeJob) -> Any:
        render = job.video_path is not None
        if self.given_env is not None:
            if render:
                raise ConfigError("a video needs the simulated pair, not the given environment")
            return self.given_env
        key = (job.safety, job.time_limit_s, render, job.version)
        if key not in self.envs:
            from sherlearn.env.factory import make_env

            self.envs[key] = make_env(safety=job.safety, time_limit_s=job.time_limit_s,
                                      render_mode="rgb_array" if render else None,
                                      version=job.version)
        return self.envs[key]

    def agent(self, job: EpisodeJob, control_dt_s: float) -> Any:
        """The job's agent: built per episode from its seed, or once per process."""
        if not job.agent.per_process:
            return make_agent(job.agent, seed=job.seed, control_dt_s=control_dt_s)
        if job.agent not in self.agents:
            self.agents[job.agent] = make_agent(job.agent, seed=job.seed,
                                                control_dt_s=control_dt_s)
        return self.agents[job.agent]

    def run(self, job: EpisodeJob) -> EpisodeResult:
        """Run one episode and compute its metrics."""
        from sherlearn.robot.runner import run_episode

        t0 = time.perf_counter()
        env = self.env(job)
        dt = float(env.control_dt_s)
        policy = self.agent(job, dt)
        frames: list[Frames] = []
        images: list[NDArray[np.uint8]] = []

        def on_frame(frame: Frames, info: dict[str, Any]) -> None:
            frames.append(frame)
            if job.video_path is not None and len(frames) % RENDER_EVERY == 1:
                images.append(env.render())

        before = getattr(policy, "before_step", None)
        trace = run_episode(env, policy, seed=job.seed, on_frame=on_frame,
                            before_step=before if callable(before) else None)
        cols: dict[str, Any] = dict(_stack(frames))
        cols["tracking_error_m"] = np.asarray(trace.tracking_error_m, dtype=float)
        metrics = episode_metrics(cols, outcome_from_trace(trace), dt_s=dt)
        small = {"time_s": np.asarray(trace.time_s, dtype=np.float32)}
        small.update({k: cols[k] for k in TRACE_KEYS if k in cols})
        video = None
        if job.video_path is not None and images:
            video = write_video(Path(job.video_path), images, fps=round(1 / dt / RENDER_EVERY))
        return EpisodeResult(job.index, job.seed, metrics, small, trace.task,
                             dict(job.condition), frames=_stack(frames) if job.keep_frames
                             else None, wall_s=time.perf_counter() - t0, video=video)

    def close(self) -> None:
        """Close the environments made here (not a given one)."""
        for env in self.envs.values():
            env.close()
        self.envs.clear()
        self.agents.clear()


def run_job(job: EpisodeJob, env: Any = None) -> EpisodeResult:
    """Run one episode in this process (a fresh context; ``env`` as in WorkerContext)."""
    ctx = WorkerContext(env)
    try:
        return ctx.run(job)
    finally:
        ctx.close()


def write_video(path: Path, images: Sequence[NDArray[np.uint8]], fps: int) -> str:
    """Write RGB frames (H, W, 3) as an H.264 MP4 (pyav; mpeg4 where H.264 is missing)."""
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as out:
        try:
            stream = out.add_stream("libx264", rate=fps)
        except Exception:  # noqa: BLE001 - codec not in this av build
            stream = out.add_stream("mpeg4", rate=fps)
        h, w = images[0].shape[:2]
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        for img in images:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img[:h - h % 2, :w - w % 2]),
                                               format="rgb24")
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return str(path)
