"""Evaluation rollouts: a policy in the MuJoCo pair with the safety layer in the loop.

    spec --resolve_policy--> PolicyFactory (picklable)
    EpisodeJob(seed = S + k) x N --Pool(workers)--> run_job: env + rollout.run_episode
        -> EpisodeResult(metrics, force trace, frames for --record, video for --render)
    --> write_eval_output: DIR/metrics.json, DIR/traces/*.npz, DIR/figures/*.png

A policy is anything with ``__call__(observation) -> 12-vector`` and optionally ``reset()``
(and, for an operator that works the handles or the pedals, ``before_step(env)``).
Policy specs: ``scripted``, ``random``, ``package.module:factory``, a checkpoint folder
(``sherlearn train``'s, or a ``pretrained_model`` folder of ``lerobot-train``), or
``operator:bmat|bmac:sitting|standing`` (a simulated surgeon of sherlearn.teleop);
:func:`register_resolver` adds more (a resolver maps a spec to a PolicyFactory or None).
"""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, MissingDependencyError
from sherlearn.metrics import EpisodeMetrics, aggregate, episode_metrics, outcome_from_trace

Observation = dict[str, NDArray[np.float32]]
CONTROL_DT_S = 0.01
RENDER_EVERY = 4  # microscope video at 25 fps of the 100 Hz loop
TRACE_KEYS = ("observation.sclera_force", "safety.desired_force", "safety.afc_active",
              "observation.tip_force")


# ---------------------------------------------------------------------------- policies
class RandomPolicy:
    """Uniform random nominal twists within ``scale`` times the env's action bound (seeded)."""

    def __init__(self, seed: int | None = None, scale: float = 0.5) -> None:
        from sherlearn.env.vessel_env import action_bound

        self.bound = action_bound().astype(float) * scale
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, observation: Observation) -> NDArray[np.float32]:
        return self.rng.uniform(-self.bound, self.bound).astype(np.float32)


def _scripted(seed: int | None = None) -> Any:
    from sherlearn.teleop.scripted import ScriptedSurgeon

    return ScriptedSurgeon()


def _random(seed: int | None = None) -> Any:
    return RandomPolicy(seed)


def env_features() -> dict[str, dict[str, object]]:
    """The environment's observation and action features (lerobot layout)."""
    from sherlearn.features import ACTION_FEATURE, OBSERVATION_FEATURES

    return {f.key: f.lerobot() for f in (*OBSERVATION_FEATURES, ACTION_FEATURE)}


def _load_policy_fn() -> Callable[..., Any] | None:
    for mod in ("sherlearn.policies.loader", "sherlearn.policies"):
        try:
            fn = getattr(importlib.import_module(mod), "load_policy", None)
        except ImportError:
            continue
        if callable(fn):
            loader: Callable[..., Any] = fn
            return loader
    return None


def _checkpoint(path: str, seed: int | None = None) -> Any:
    """A trained policy through the training module's loader, which refuses a checkpoint
    whose features differ from the environment's (CheckpointError, one line)."""
    load_policy = _load_policy_fn()
    if load_policy is None:
        raise ConfigError(
            f"{path} is a folder, but this build has no checkpoint loader "
            "(sherlearn.policies.load_policy); pass scripted, random or package.module:factory"
        )
    try:
        policy = load_policy(Path(path), env_features())
    except (ValueError, KeyError, FileNotFoundError, OSError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(f"cannot load the checkpoint {path}: {msg}") from None
    import multiprocessing as mp

    if mp.parent_process() is not None and "torch" in sys.modules:
        import torch

        torch.set_num_threads(1)  # one episode per core: no oversubscription
    return policy


OperatorLookup = Callable[..., Any]
"""(mode, posture, seed) -> operator: a policy with reset(seed=) and before_step(env)."""
OPERATOR_LOOKUPS: list[OperatorLookup] = []


def operator_lookup() -> OperatorLookup | None:
    """The simulated-surgeon factory: a registered one, else sherlearn.teleop's
    ``make_operator(mode, posture, seed)`` where it is in this build; None otherwise."""
    if OPERATOR_LOOKUPS:
        return OPERATOR_LOOKUPS[0]
    try:
        from sherlearn.teleop.operators import make_operator
    except ImportError:
        return None
    return make_operator


def _operator(seed: int | None = None, mode: str = "bmat", posture: str = "sitting",
              surgeon_seed: int = 0) -> Any:
    """One simulated surgeon (skill from ``surgeon_seed``), this trial's noise from ``seed``.

    Without operator models in this build: the scripted surgeon, for every condition."""
    make = operator_lookup()
    if make is None:
        return _scripted(seed)
    op = make(mode.lower(), posture.lower(), seed=surgeon_seed)
    if seed is not None:
        op.reset(seed=seed)
    return op


def _user_factory(target: str, seed: int | None = None) -> Any:
    mod_name, _, attr = target.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except Exception as err:  # noqa: BLE001 - any import failure is the user's module
        raise ConfigError(f"policy {target!r}: cannot import module {mod_name!r} "
                          f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"
                          ) from None
    factory = getattr(mod, attr, None)
    if not callable(factory):
        raise ConfigError(f"policy {target!r}: module {mod_name!r} has no callable {attr!r}")
    try:
        policy = factory()
    except Exception as err:  # noqa: BLE001
        raise ConfigError(f"policy {target!r}: {attr}() raised {type(err).__name__}: {err}"
                          ) from None
    if not callable(policy):
        raise ConfigError(f"policy {target!r}: {attr}() must return a callable "
                          "observation -> 12-vector")
    return policy


_BUILDERS: dict[str, Callable[..., Any]] = {
    "scripted": _scripted, "random": _random, "checkpoint": _checkpoint,
    "factory": _user_factory, "operator": _operator,
}


@dataclass(frozen=True)
class PolicyFactory:
    """A picklable recipe for a policy: ``kind`` (a registered builder), its ``target``
    (path or ``module:attr``) and keyword ``options``. Call it (with the episode's seed) in the
    process that runs the episode."""

    kind: str
    target: str = ""
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    def __call__(self, seed: int | None = None) -> Any:
        if self.kind in _BUILDERS:
            build = _BUILDERS[self.kind]
            args = (self.target,) if self.target else ()
            return build(*args, seed=seed, **dict(self.options))
        mod, _, attr = self.kind.partition(":")
        fn = getattr(importlib.import_module(mod), attr)
        return fn(seed=seed, **dict(self.options))


Resolver = Callable[[str], "PolicyFactory | None"]
_RESOLVERS: list[Resolver] = []


def register_resolver(resolver: Resolver, first: bool = True) -> None:
    """Add a spec resolver (spec -> PolicyFactory, or None when the spec is not its own)."""
    if first:
        _RESOLVERS.insert(0, resolver)
    else:
        _RESOLVERS.append(resolver)


def _builtin(spec: str) -> PolicyFactory | None:
    if spec in ("scripted", "random"):
        return PolicyFactory(spec, label=spec)
    if Path(spec).is_dir():
        return PolicyFactory("checkpoint", str(Path(spec)), label=spec)
    if ":" in spec:
        mod, _, attr = spec.partition(":")
        if mod and attr and all(p.isidentifier() for p in (*mod.split("."), attr)):
            return PolicyFactory("factory", spec, label=spec)
    return None


def _operator_spec(spec: str) -> PolicyFactory | None:
    """``operator:MODE:POSTURE[:SURGEON_SEED]``, e.g. ``operator:bmat:sitting``."""
    parts = spec.split(":")
    if parts[0] != "operator":
        return None
    if len(parts) not in (3, 4) or parts[1].lower() not in ("bmat", "bmac") or \
            parts[2].lower() not in ("sitting", "standing"):
        raise ConfigError(f"bad operator spec {spec!r}; use operator:bmat|bmac:sitting|standing"
                          "[:SURGEON_SEED]")
    if len(parts) == 4 and not parts[3].isdigit():
        raise ConfigError(f"bad operator spec {spec!r}: SURGEON_SEED must be an integer")
    opts = (("mode", parts[1].lower()), ("posture", parts[2].lower()),
            ("surgeon_seed", int(parts[3]) if len(parts) == 4 else 0))
    return PolicyFactory("operator", options=opts, label=spec)


register_resolver(_builtin, first=False)
register_resolver(_operator_spec, first=False)


def resolve_policy(spec: str) -> PolicyFactory:
    """Map a ``--policy`` spec to a PolicyFactory, and build it once here to fail early.

    Raises:
        ConfigError: unknown spec, a module that fails to import, a checkpoint that does not
            fit the environment; the message says what to pass instead.
    """
    for resolver in _RESOLVERS:
        factory = resolver(spec)
        if factory is not None:
            factory(seed=0)  # raises ConfigError on a bad spec
            return factory
    hint = (f" (no such folder: {spec})" if ("/" in spec or spec.startswith(".")) else "")
    raise ConfigError(f"unknown policy {spec!r}{hint}; pass scripted, random, "
                      "package.module:factory, a checkpoint folder or operator:MODE:POSTURE")


# ---------------------------------------------------------------------------- one episode
@dataclass(frozen=True)
class EpisodeJob:
    """One seeded episode to run (picklable, goes to a worker)."""

    index: int
    seed: int
    policy: PolicyFactory
    safety: str = "barrier"
    time_limit_s: float = 60.0
    keep_frames: bool = False
    video_path: str | None = None
    condition: tuple[tuple[str, Any], ...] = ()


@dataclass
class EpisodeResult:
    index: int
    seed: int
    metrics: EpisodeMetrics
    trace: dict[str, NDArray[np.float32]]  # time_s + TRACE_KEYS, for figures
    task: str
    condition: dict[str, Any]
    frames: dict[str, NDArray[np.float32]] | None = None  # dataset columns, for --record
    wall_s: float = 0.0
    video: str | None = None


_ENVS: dict[tuple[str, float, bool], Any] = {}


def _env(safety: str, time_limit_s: float, render: bool) -> Any:
    key = (safety, time_limit_s, render)
    if key not in _ENVS:
        from sherlearn.env.factory import make_env

        _ENVS[key] = make_env(safety=safety, time_limit_s=time_limit_s,
                              render_mode="rgb_array" if render else None)
    return _ENVS[key]


@contextlib.contextmanager
def robot_env(robot: str, safety: str, time_limit_s: float, **kw: Any) -> Iterator[Any]:
    """Run this process's episodes on ``robot`` (``sherlearn.env.factory.make_env``) instead
    of a fresh simulator; the environment is closed (robots at zero velocity) on exit."""
    from sherlearn.env.factory import make_env

    env = make_env(robot=robot, safety=safety, time_limit_s=time_limit_s, **kw)
    key = (safety, time_limit_s, False)
    _ENVS[key] = env
    try:
        yield env
    finally:
        _ENVS.pop(key, None)
        env.close()


_CACHED: dict[PolicyFactory, Any] = {}
CACHED_KINDS = ("checkpoint",)
"""Policies built once per process and reset per episode (loading weights is slow); the
others are built per episode from its seed."""


def _policy(job: EpisodeJob) -> Any:
    if job.policy.kind not in CACHED_KINDS:
        return job.policy(seed=job.seed)
    if job.policy not in _CACHED:
        _CACHED[job.policy] = job.policy(seed=job.seed)
    return _CACHED[job.policy]


def _stack(frames: list[dict[str, NDArray[np.float32]]]) -> dict[str, NDArray[np.float32]]:
    if not frames:
        return {}
    return {k: np.stack([f[k] for f in frames]).astype(np.float32) for k in frames[0]}


def run_job(job: EpisodeJob) -> EpisodeResult:
    """Run one episode and compute its metrics (in a worker or in this process)."""
    from sherlearn.robot.runner import run_episode

    t0 = time.perf_counter()
    env = _env(job.safety, job.time_limit_s, job.video_path is not None)
    policy = _policy(job)
    frames: list[dict[str, NDArray[np.float32]]] = []
    images: list[NDArray[np.uint8]] = []

    def on_frame(frame: dict[str, NDArray[np.float32]], info: dict[str, Any]) -> None:
        frames.append(frame)
        if job.video_path is not None and len(frames) % RENDER_EVERY == 1:
            images.append(env.render())

    before = getattr(policy, "before_step", None)
    trace = run_episode(env, policy, seed=job.seed, on_frame=on_frame,
                        before_step=before if callable(before) else None)
    cols: dict[str, Any] = dict(_stack(frames))
    cols["tracking_error_m"] = np.asarray(trace.tracking_error_m, dtype=float)
    metrics = episode_metrics(cols, outcome_from_trace(trace), dt_s=CONTROL_DT_S)
    small = {"time_s": np.asarray(trace.time_s, dtype=np.float32)}
    small.update({k: cols[k] for k in TRACE_KEYS if k in cols})
    video = None
    if job.video_path is not None and images:
        video = write_video(Path(job.video_path), images, fps=round(1 / CONTROL_DT_S / RENDER_EVERY))
    return EpisodeResult(job.index, job.seed, metrics, small, trace.task, dict(job.condition),
                         frames=_stack(frames) if job.keep_frames else None,
                         wall_s=time.perf_counter() - t0, video=video)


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


# ---------------------------------------------------------------------------- many episodes
def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_jobs(jobs: Sequence[EpisodeJob], workers: int | None = None,
             progress: bool = True) -> list[EpisodeResult]:
    """Run episodes in parallel over ``workers`` processes (1: in this process), in index
    order. Each job carries its seed, so results do not depend on the worker count."""
    workers = min(workers or default_workers(), len(jobs)) or 1
    bar = _progress(len(jobs), progress)
    results: list[EpisodeResult] = []
    if workers == 1:
        for job in jobs:
            results.append(run_job(job))
            bar(results[-1])
    else:
        with warnings.catch_warnings():
            # Python 3.12 warns on any fork of a process with threads (numpy's BLAS pool)
            warnings.filterwarnings("ignore", "This process .* is multi-threaded",
                                    DeprecationWarning)
            pool = _pool_context().Pool(workers)
        with pool:
            for res in pool.imap_unordered(run_job, jobs, chunksize=1):
                results.append(res)
                bar(res)
    bar(None)
    return sorted(results, key=lambda r: r.index)


def _pool_context() -> Any:
    """fork unless torch is loaded: fast, and a script needs no ``__main__`` guard (numpy's
    BLAS threads are fork-safe). After torch has started its thread pools (checkpoint
    policies), forkserver: workers fork from a clean server with the simulator imported; like
    spawn, it re-imports a script's ``__main__``, which must then be guarded."""
    import multiprocessing as mp

    if "torch" not in sys.modules:
        return mp.get_context("fork")
    ctx = mp.get_context("forkserver")
    preload = ["sherlearn.evaluate", "sherlearn.env.vessel_env", "sherlearn.robot.runner", "torch"]
    preload += [m for m in ("sherlearn.policies.loader",) if m in sys.modules]
    ctx.set_forkserver_preload(preload)
    return ctx


def _progress(total: int, enabled: bool) -> Callable[[EpisodeResult | None], None]:
    if not enabled:
        return lambda _: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="episodes", leave=False, file=sys.stderr)

    def update(res: EpisodeResult | None) -> None:
        if res is None:
            bar.close()
        else:
            bar.update(1)

    return update


def make_jobs(policy: PolicyFactory, episodes: int, seed: int = 0, safety: str = "barrier",
              time_limit_s: float = 60.0, keep_frames: bool = False,
              video_dir: Path | None = None, condition: dict[str, Any] | None = None,
              start_index: int = 0) -> list[EpisodeJob]:
    """Episode k gets seed ``seed + k``."""
    if episodes < 1:
        raise ConfigError("--episodes must be >= 1")
    if not time_limit_s > 0:
        raise ConfigError("--time-limit-s must be > 0")
    cond = tuple(sorted((condition or {}).items()))
    return [EpisodeJob(start_index + k, seed + k, policy, safety, time_limit_s, keep_frames,
                       str(video_dir / f"episode_{start_index + k:04d}.mp4") if video_dir else None,
                       cond)
            for k in range(episodes)]


# ---------------------------------------------------------------------------- output
@dataclass
class EvalSummary:
    metrics: dict[str, Any]
    output: Path
    figures: list[Path] = field(default_factory=list)


def metrics_document(results: Sequence[EpisodeResult], condition: dict[str, Any],
                     extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The metrics.json document: the aggregate (DESIGN.md section 4), the condition and
    ``per_episode`` (seed, success and each arm's figures)."""
    per = []
    for r in results:
        row = r.metrics.to_dict()
        row["seed"] = r.seed
        row["index"] = r.index
        row["task"] = r.task
        if r.condition:
            row["condition"] = r.condition
        if r.video:
            row["video"] = r.video
        per.append(row)
    doc = {"format": "sherlearn.eval/1", "condition": condition, **(extra or {}),
           **aggregate([r.metrics for r in results])}
    doc["per_episode"] = per
    return doc


def write_eval_output(output: Path, results: Sequence[EpisodeResult], condition: dict[str, Any],
                      extra: dict[str, Any] | None = None, figures: bool = True) -> EvalSummary:
    """Write DIR/metrics.json, DIR/traces/episode_XXXX.npz and DIR/figures/*.png."""
    output.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(results, condition, extra)
    (output / "metrics.json").write_text(json.dumps(doc, indent=2, allow_nan=False))
    traces = output / "traces"
    traces.mkdir(exist_ok=True)
    for r in results:
        arrays: dict[str, Any] = {k.replace(".", "__"): v for k, v in r.trace.items()}
        np.savez_compressed(traces / f"episode_{r.index:04d}.npz", **arrays)
    paths: list[Path] = []
    if figures:
        from sherlearn.report.figures import force_trace_figure

        figdir = output / "figures"
        figdir.mkdir(exist_ok=True)
        for r in results:
            p = figdir / f"force_trace_{r.index:04d}.png"
            force_trace_figure(r.trace, p, title=f"episode {r.index} (seed {r.seed})")
            paths.append(p)
    return EvalSummary(doc, output, paths)


def load_trace(path: Path) -> dict[str, NDArray[np.float32]]:
    with np.load(path) as z:
        return {k.replace("__", "."): z[k] for k in z.files}


def record_results(root: Path, results: Sequence[EpisodeResult], fps: int = 100,
                   repo_id: str = "local/sherlearn-eval") -> Path:
    """Write the rollouts as a LeRobot dataset through sherlearn.record's EpisodeWriter; the
    condition of each episode holds its condition, seed and outcome."""
    try:
        from sherlearn.record import EpisodeWriter
    except ImportError as err:
        raise MissingDependencyError(
            f"--record needs sherlearn.record (the recorder), not in this build ({err})"
        ) from None
    writer = EpisodeWriter.create(root, repo_id=repo_id, fps=fps, use_video=False,
                                  checkpoint_every=max(1, len(results)))
    for r in results:
        if r.frames is None:
            raise ConfigError("internal: results have no frames; make_jobs(keep_frames=True)")
        n = len(next(iter(r.frames.values())))
        for t in range(n):
            writer.add_frame({k: v[t] for k, v in r.frames.items()}, r.task)
        m = r.metrics
        writer.save_episode({**r.condition, "seed": r.seed, "success": m.success,
                             "completion_time_s": m.completion_time_s,
                             "pins_touched": m.pins_touched, "retina_contacts": m.retina_contacts,
                             "tracking_error_mean_um": _num(m.tracking_error_mean_um),
                             "tracking_error_max_um": _num(m.tracking_error_max_um)})
    writer.finalize()
    return root


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None
