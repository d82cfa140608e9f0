"""Episodes per minute of ``sherlearn eval`` on 2 cores, beside the same episodes run serially.

ours: sherlearn.evaluate.run_jobs over 2 worker processes (rollout + metrics + traces), as
      ``sherlearn eval --workers 2`` runs them.
peer: the same seeded episodes, one after another in this process, with the shared rollout
      (sherlearn.robot.runner.run_episode) and nothing else.

Prints ``ours=... peer=... ratio=...`` in episodes per minute (wall clock), and the CPU
seconds per episode of each: on a shared machine (other jobs on the same 2 cores) the wall-clock
ratio shows the contention, the CPU figures what the cores would give when idle. Runs in well
under 2 minutes.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/eval_throughput.py [--episodes 4] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import time


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--time-limit-s", type=float, default=60.0)
    args = ap.parse_args()

    from sherlearn.env.factory import make_env
    from sherlearn.evaluate import make_jobs, resolve_agent, run_jobs
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    policy = resolve_agent("scripted")
    jobs = make_jobs(policy, args.episodes, seed=0, time_limit_s=args.time_limit_s)

    t0, c0 = time.perf_counter(), time.process_time()
    env = make_env(safety="barrier", time_limit_s=args.time_limit_s)
    sim_s = 0.0
    for job in jobs:
        sim_s += run_episode(env, ScriptedSurgeon(), seed=job.seed).completion_time_s
    peer_s, peer_cpu = time.perf_counter() - t0, time.process_time() - c0

    t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu_s()
    results = run_jobs(jobs, args.workers, progress=False)
    ours_s = time.perf_counter() - t0
    ours_cpu = time.process_time() - c0 + _children_cpu_s() - k0  # workers are reaped children
    assert len(results) == args.episodes

    ours = args.episodes / ours_s * 60.0
    peer = args.episodes / peer_s * 60.0
    print(f"eval throughput, {args.episodes} scripted episodes ({sim_s:.0f} s simulated), "
          f"{args.workers} workers, {os.cpu_count()} CPUs visible, safety barrier")
    load = os.getloadavg()[0]
    print(f"ours={ours:.1f} episodes/min ({ours_s:.1f} s, {args.workers} workers) "
          f"peer={peer:.1f} episodes/min ({peer_s:.1f} s, serial, one process) "
          f"ratio={ours / peer:.2f}")
    n = args.episodes
    print(f"cpu per episode: ours={ours_cpu / n:.2f} s peer={peer_cpu / n:.2f} s; on "
          f"{args.workers} idle cores that is ours<={60 * args.workers * n / ours_cpu:.0f} "
          f"episodes/min, peer<={60 * n / peer_cpu:.0f}; load average now {load:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
