"""``sherlearn eval``: roll a policy out in MuJoCo, safety layer in the loop; write metrics."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from sherlearn.commands._args import check_output_folder, positive_float, positive_int, seed


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "eval", help="evaluate a policy in the simulated pair and write metrics.json",
        description="Roll a policy out in the MuJoCo vessel-following trial, with the safety "
        "layer in the loop, in parallel over CPU cores; episode k gets seed SEED+k. Writes "
        "OUTPUT/metrics.json (the paper's metrics per arm), per-episode force traces and "
        "figures; optionally the rollouts as a LeRobot dataset and microscope videos.",
    )
    p.add_argument("--policy", required=True, metavar="SPEC",
                   help="scripted, random, package.module:factory, a checkpoint folder, or a "
                   "simulated surgeon operator:bmat|bmac:sitting|standing")
    from sherlearn.env.factory import add_robot_arguments

    add_robot_arguments(p)
    p.add_argument("--episodes", type=positive_int, default=10, help="number of episodes (default 10)")
    p.add_argument("--output", type=Path, required=True, help="folder for metrics.json")
    p.add_argument("--force", action="store_true",
                   help="overwrite what --output already holds (metrics, traces, figures)")
    p.add_argument("--safety", default="barrier", choices=["barrier", "paper", "off"],
                   help="safety-layer mode (default barrier)")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="also write the rollouts as a LeRobot dataset in DIR (a new folder)")
    p.add_argument("--render", action="store_true",
                   help="write microscope videos to OUTPUT/videos/ (MUJOCO_GL=egl)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all CPU cores)")
    p.add_argument("--time-limit-s", type=positive_float, default=60.0,
                   help="episode time limit in seconds (default 60)")
    p.add_argument("--no-figures", action="store_true", help="skip the per-episode PNGs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sherlearn.errors import ConfigError

    check_output_folder(args.output, "--output", force=args.force)
    if args.record is not None:
        check_output_folder(args.record, "--record", hint=None)
        if args.record.resolve() == args.output.resolve():
            raise ConfigError("--record and --output must be different folders")
    if args.robot == "ros" and args.render:
        raise ConfigError("--render needs the simulated pair; drop it with --robot ros")
    if args.render:
        os.environ.setdefault("MUJOCO_GL", "egl")
    from sherlearn import evaluate as ev
    from sherlearn.safety.layer import SafetyMode

    SafetyMode.parse(args.safety)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers must be >= 1")
    policy = ev.resolve_policy(args.policy)
    condition = {"policy": args.policy, "safety": args.safety}
    jobs = ev.make_jobs(policy, args.episodes, seed=args.seed, safety=args.safety,
                        time_limit_s=args.time_limit_s, keep_frames=args.record is not None,
                        video_dir=args.output / "videos" if args.render else None,
                        condition=condition)
    if args.robot == "ros":
        if args.render:
            raise ConfigError("--render needs the simulated pair; drop it with --robot ros")
        with ev.robot_env("ros", args.safety, args.time_limit_s, master_uri=args.master_uri):
            results = ev.run_jobs(jobs, 1)  # one real pair, one rospy node per process
    else:
        results = ev.run_jobs(jobs, args.workers)
    summary = ev.write_eval_output(args.output, results, condition,
                                   extra={"seed": args.seed, "time_limit_s": args.time_limit_s},
                                   figures=not args.no_figures)
    if args.record is not None:
        ev.record_results(args.record, results)
    m = summary.metrics
    lo, hi = m["success_rate_ci95"]
    r, left = m["arms"]["right"], m["arms"]["left"]
    print(f"{m['successes']}/{m['episodes']} successful (95% CI {lo:.2f}-{hi:.2f}); "
          f"completion {m['completion_time_s']['mean']:.2f} s; "
          f"max sclera force right {r['sclera_force_max_mN']['max']:.1f} mN, "
          f"left {left['sclera_force_max_mN']['max']:.1f} mN; "
          f"time over 120 mN right {r['pct_time_sclera_over_120mN']['mean']:.2f}%, "
          f"left {left['pct_time_sclera_over_120mN']['mean']:.2f}%")
    print(f"metrics in {args.output / 'metrics.json'}"
          + (f"; dataset in {args.record}" if args.record else ""))
    return 0
