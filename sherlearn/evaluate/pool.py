"""Many episodes over worker processes, each with its own :class:`WorkerContext`.

    jobs -> task queue -> N workers (worker loop: one WorkerContext, closed at the end)
         -> result queue -> results in index order

A worker's state lives in its loop, not in module globals; the parent raises the first
error a worker sends back, or says which worker died.
"""

from __future__ import annotations

import os
import pickle
import queue
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from sherlearn.evaluate.jobs import EpisodeJob, EpisodeResult, WorkerContext

POLL_S = 0.5
"""How often the parent looks at its workers while it waits for a result [s]."""


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_jobs(jobs: Sequence[EpisodeJob], workers: int | None = None, progress: bool = True,
             env: Any = None) -> list[EpisodeResult]:
    """Run episodes in parallel over ``workers`` processes (1: in this process), in index
    order. Each job carries its seed, so results do not depend on the worker count.

    ``env``: run every episode on it, in this process (e.g. the real pair over ROS: one pair,
    one rospy node per process); the caller closes it.
    """
    workers = 1 if env is not None else (min(workers or default_workers(), len(jobs)) or 1)
    bar = _progress(len(jobs), progress)
    if workers == 1:
        results = _run_here(jobs, bar, env)
    else:
        results = _run_parallel(jobs, workers, bar)
    bar(None)
    return sorted(results, key=lambda r: r.index)


def _run_here(jobs: Sequence[EpisodeJob], bar: Callable[[EpisodeResult | None], None],
              env: Any) -> list[EpisodeResult]:
    ctx = WorkerContext(env)
    results: list[EpisodeResult] = []
    try:
        for job in jobs:
            results.append(ctx.run(job))
            bar(results[-1])
    finally:
        ctx.close()
    return results


def _sendable(err: BaseException) -> BaseException:
    """``err`` if it survives pickling, else a RuntimeError that says what it was."""
    try:
        pickle.loads(pickle.dumps(err))
    except Exception:  # noqa: BLE001 - any pickling failure
        return RuntimeError(f"{type(err).__name__}: {err}")
    return err


def worker_loop(tasks: Any, results: Any) -> None:
    """A worker process: run jobs from ``tasks`` until None, put (result, error) pairs."""
    ctx = WorkerContext()
    try:
        for job in iter(tasks.get, None):
            try:
                results.put((ctx.run(job), None))
            except Exception as err:  # noqa: BLE001 - the parent raises it
                results.put((None, _sendable(err)))
    finally:
        ctx.close()


def _run_parallel(jobs: Sequence[EpisodeJob], workers: int,
                  bar: Callable[[EpisodeResult | None], None]) -> list[EpisodeResult]:
    mp = _pool_context()
    tasks, answers = mp.Queue(), mp.Queue()
    procs = [mp.Process(target=worker_loop, args=(tasks, answers), daemon=True)
             for _ in range(workers)]
    with warnings.catch_warnings():
        # Python 3.12 warns on any fork of a process with threads (numpy's BLAS pool)
        warnings.filterwarnings("ignore", "This process .* is multi-threaded", DeprecationWarning)
        for p in procs:
            p.start()
    done = False
    try:
        for job in jobs:
            tasks.put(job)
        for _ in procs:
            tasks.put(None)
        results: list[EpisodeResult] = []
        while len(results) < len(jobs):
            results.append(_next(answers, procs))
            bar(results[-1])
        done = True
        return results
    finally:
        for p in procs:
            if not done:
                p.terminate()
            p.join()


def _next(answers: Any, procs: Sequence[Any]) -> EpisodeResult:
    """The next result from a worker; its error raised here; a dead worker named."""
    while True:
        try:
            res, err = answers.get(timeout=POLL_S)
        except queue.Empty:
            dead = [p for p in procs if p.exitcode not in (None, 0)]
            if dead:
                raise RuntimeError(f"an eval worker process died (exit code "
                                   f"{dead[0].exitcode})") from None
            continue
        if err is not None:
            raise err
        result: EpisodeResult = res
        return result


def _pool_context() -> Any:
    """fork unless torch is loaded: fast, and a script needs no ``__main__`` guard (numpy's
    BLAS threads are fork-safe). After torch has started its thread pools (checkpoint
    policies), forkserver: workers fork from a clean server with the simulator imported; like
    spawn, it re-imports a script's ``__main__``, which must then be guarded."""
    import multiprocessing as mp

    if "torch" not in sys.modules and "mujoco.egl" not in sys.modules:
        return mp.get_context("fork")  # (an EGL context, v1's vision step, dies in a fork too)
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
