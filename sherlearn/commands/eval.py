"""``sherlearn eval``: roll an agent out in MuJoCo, safety layer in the loop; write metrics."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from sherlearn.commands._args import (
    add_agent_argument,
    add_safety_argument,
    check_output_folder,
    deprecated,
    positive_float,
    positive_int,
    seed,
)

VERSIONS = ("v0", "v1")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "eval", help="evaluate a policy in the simulated pair and write metrics.json",
        description="Roll an agent (a policy) out in the MuJoCo vessel-following trial, with "
        "the safety layer in the loop, in parallel over CPU cores; episode k gets seed SEED+k. "
        "Writes OUTPUT/metrics.json (the paper's metrics per arm), per-episode force traces and "
        "figures; optionally the rollouts as a LeRobot dataset and microscope videos.",
    )
    who = p.add_mutually_exclusive_group(required=True)
    add_agent_argument(who)
    who.add_argument("--policy", metavar="SPEC", help="the older spelling of --agent")
    from sherlearn.env.factory import add_robot_arguments

    add_robot_arguments(p)
    p.add_argument("--episodes", type=positive_int, default=10, help="number of episodes (default 10)")
    p.add_argument("--output", type=Path, required=True, help="folder for metrics.json")
    p.add_argument("--force", action="store_true",
                   help="overwrite what --output already holds (metrics, traces, figures)")
    add_safety_argument(p)
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="also write the rollouts as a LeRobot dataset in DIR (a new folder)")
    p.add_argument("--render", action="store_true",
                   help="write microscope videos to OUTPUT/videos/ (MUJOCO_GL=egl)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all CPU cores)")
    p.add_argument("--version", choices=VERSIONS, default="v0",
                   help="the task: v0 (the paper's phantom, default) or v1 (the surgical port "
                   "and orbit, generated vessel layouts, the microscope's view)")
    p.add_argument("--time-limit-s", type=positive_float, default=None,
                   help="episode time limit in seconds (default 60 on v0, 120 on v1)")
    p.add_argument("--no-figures", action="store_true", help="skip the per-episode PNGs")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    """Refuse outputs and flags that cannot work, before anything runs or is written."""
    from sherlearn.errors import ConfigError

    check_output_folder(args.output, "--output", force=args.force)
    if args.record is not None:
        check_output_folder(args.record, "--record", hint=None)
        if args.record.resolve() == args.output.resolve():
            raise ConfigError("--record and --output must be different folders")
    if args.robot == "ros" and args.render:
        raise ConfigError("--render needs the simulated pair; drop it with --robot ros")
    if args.robot == "ros" and args.version != "v0":
        raise ConfigError("--version v1 is a simulated world; drop it with --robot ros")


def _run_jobs(args: argparse.Namespace, jobs: list[Any], agent: Any) -> list[Any]:
    from sherlearn import evaluate as ev
    from sherlearn.agents.builtin import needs_vision

    if args.robot != "ros":
        return ev.run_jobs(jobs, args.workers)
    from sherlearn.env.factory import make_env

    env = make_env(robot="ros", safety=args.safety, time_limit_s=args.time_limit_s,
                   master_uri=args.master_uri, vision=needs_vision(agent) or None)
    try:
        return ev.run_jobs(jobs, env=env)  # one real pair, one rospy node per process
    finally:
        env.close()


def _figures(output: Path, results: list[Any]) -> list[Path]:
    """OUTPUT/figures/force_trace_XXXX.png per episode."""
    from sherlearn.report.figures import force_trace_figure

    figdir = output / "figures"
    figdir.mkdir(exist_ok=True)
    paths = []
    for r in results:
        p = figdir / f"force_trace_{r.index:04d}.png"
        force_trace_figure(r.trace, p, title=f"episode {r.index} (seed {r.seed})")
        paths.append(p)
    return paths


def run(args: argparse.Namespace) -> int:
    _check(args)
    if args.render:
        os.environ.setdefault("MUJOCO_GL", "egl")
    from sherlearn import evaluate as ev

    if args.time_limit_s is None:
        args.time_limit_s = 120.0 if args.version == "v1" else 60.0
    spec = args.agent if args.agent is not None else args.policy
    agent = ev.resolve_agent(spec)
    from sherlearn.agents.builtin import check_deployable

    check_deployable(agent, args.robot)  # no simulator's waypoint on the real pair
    if args.policy is not None:
        deprecated("eval", "--policy", f"--agent {spec}")
    condition = {"policy": spec, "safety": args.safety}
    if args.version != "v0":
        condition["version"] = args.version
    jobs = ev.make_jobs(agent, args.episodes, seed=args.seed, safety=args.safety,
                        time_limit_s=args.time_limit_s, keep_frames=args.record is not None,
                        video_dir=args.output / "videos" if args.render else None,
                        condition=condition, version=args.version)
    results = _run_jobs(args, jobs, agent)
    summary = ev.write_eval_output(args.output, results, condition,
                                   extra={"seed": args.seed, "time_limit_s": args.time_limit_s})
    if not args.no_figures:
        summary.figures = _figures(args.output, results)
    if args.record is not None:
        ev.record_results(args.record, results)
    _print_summary(summary.metrics)
    print(f"metrics in {args.output / 'metrics.json'}"
          + (f"; dataset in {args.record}" if args.record else ""))
    return 0


def _print_summary(m: dict[str, Any]) -> None:
    from sherlearn.params import SCLERA_LIMIT_N

    limit = f"{SCLERA_LIMIT_N * 1e3:g}"
    lo, hi = m["success_rate_ci95"]
    r, left = m["arms"]["right"], m["arms"]["left"]
    over = f"pct_time_sclera_over_{limit}mN"
    print(f"{m['successes']}/{m['episodes']} successful (95% CI {lo:.2f}-{hi:.2f}); "
          f"completion {m['completion_time_s']['mean']:.2f} s; "
          f"max sclera force right {r['sclera_force_max_mN']['max']:.1f} mN, "
          f"left {left['sclera_force_max_mN']['max']:.1f} mN; "
          f"time over {limit} mN right {r[over]['mean']:.2f}%, "
          f"left {left[over]['mean']:.2f}%")
    from sherlearn.metrics import SAFE_BY_ITSELF_KEY, safe_by_itself_line

    if m.get(SAFE_BY_ITSELF_KEY):
        print(safe_by_itself_line(m[SAFE_BY_ITSELF_KEY]))
