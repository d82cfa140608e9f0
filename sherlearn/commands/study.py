"""``sherlearn study``: the paper's experiment in silico, then its report.

    {BMAC, BMAT} x {sitting, standing}, DAYS x TRIALS_PER_DAY trials each (paper: 5 x 10)
      -> one simulated expert surgeon per condition (the agent operator:MODE:POSTURE:SEED of
         sherlearn.agents; skill from --seed, each trial's noise from its own seed)
      -> all trials in one worker pool, safety layer in the loop (default: the paper's law)
      -> OUTPUT/<posture>_<mode>/metrics.json per condition -> OUTPUT/report/
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from sherlearn.commands._args import (
    add_safety_argument,
    check_output_folder,
    positive_float,
    positive_int,
    seed,
)

CONDITIONS = (("BMAC", "sitting"), ("BMAC", "standing"), ("BMAT", "sitting"),
              ("BMAT", "standing"))
OPERATOR_MODELS = "sherlearn.teleop.operators"
"""What drives every condition (recorded in each metrics.json as ``operator``)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "study", help="the paper's BMAC/BMAT x sitting/standing study in simulation + report",
        description="Run the paper's vessel-following study in silico: BMAC and BMAT, sitting "
        "and standing, DAYS x TRIALS_PER_DAY trials per condition with the simulated "
        "surgeon models, then write the report (tables beside the paper's, Welch p-values, "
        "figures). The full study (5 x 10 x 4 = 200 trials) takes about 15 minutes on 2 CPUs.",
    )
    p.add_argument("--output", type=Path, default=Path("outputs/study"),
                   help="folder for per-condition metrics and the report (default outputs/study)")
    p.add_argument("--force", action="store_true", help="overwrite what --output already holds")
    p.add_argument("--days", type=positive_int, default=5, help="days per condition (default 5)")
    p.add_argument("--trials-per-day", type=positive_int, default=10, help="trials per day (default 10)")
    p.add_argument("--conditions", nargs="+", default=None, metavar="CONDITION",
                   help="subset, as POSTURE_MODE (sitting_BMAT standing_BMAC) or as the agent "
                   "spelling (operator:bmat:sitting); default: all four")
    add_safety_argument(p, "paper", ": the paper's AFC law")
    p.add_argument("--seed", type=seed, default=0, help="study seed (default 0)")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: all)")
    p.add_argument("--version", choices=("v0", "v1"), default="v0",
                   help="task: v0 the paper's fixed layout (default), v1 generated layouts on "
                   "the surgical plant (the operators' v1 brain)")
    p.add_argument("--time-limit-s", type=positive_float, default=None,
                   help="trial time limit in seconds (default 60 on v0, 120 on v1)")
    p.set_defaults(func=run)


def _condition(name: str) -> tuple[str, str]:
    """``sitting_BMAT`` or ``operator:bmat:sitting`` -> ("BMAT", "sitting")."""
    from sherlearn.errors import ConfigError

    known = {f"{posture}_{mode}".lower(): (mode, posture) for mode, posture in CONDITIONS}
    known.update({f"operator:{m}:{p}".lower(): (m, p) for m, p in CONDITIONS})
    if name.lower() not in known:
        raise ConfigError(f"unknown condition {name!r}; choose from: "
                          + ", ".join(f"{p}_{m}" for m, p in CONDITIONS)
                          + " (or operator:MODE:POSTURE; --seed sets the surgeon)")
    return known[name.lower()]


def _conditions(names: list[str] | None) -> list[tuple[str, str]]:
    return [_condition(n) for n in names] if names else list(CONDITIONS)


def _jobs(args: argparse.Namespace, conds: list[tuple[str, str]]) -> list[Any]:
    """DAYS x TRIALS_PER_DAY jobs per condition; trial seeds depend on the condition, not on
    which subset runs."""
    from sherlearn import evaluate as ev
    from sherlearn.agents import OperatorConfig

    per_cond = args.days * args.trials_per_day
    jobs = []
    for ci, (mode, posture) in enumerate(conds):
        world = "v1" if args.version == "v1" else "auto"
        limit = args.time_limit_s or (120.0 if args.version == "v1" else 60.0)
        base = args.seed * 100_000 + CONDITIONS.index((mode, posture)) * 10_000
        for d in range(args.days):
            agent = OperatorConfig(mode.lower(), posture, surgeon_seed=args.seed, world=world,
                                   day=d + 1 if world == "v1" else 0)
            for t in range(args.trials_per_day):
                k = d * args.trials_per_day + t
                jobs += ev.make_jobs(agent, 1, seed=base + k, safety=args.safety,
                                     time_limit_s=limit, start_index=ci * per_cond + k,
                                     condition={"mode": mode, "posture": posture,
                                                "day": d + 1, "trial": t + 1},
                                     version=args.version)
    return jobs


def run(args: argparse.Namespace) -> int:
    conds = _conditions(args.conditions)
    check_output_folder(args.output, "--output", force=args.force)
    from sherlearn import evaluate as ev
    from sherlearn.report import report_from_paths

    jobs = _jobs(args, conds)
    print(f"{len(jobs)} trials: {len(conds)} conditions x {args.days} days x "
          f"{args.trials_per_day} trials, safety {args.safety}")
    t0 = time.perf_counter()
    results = ev.run_jobs(jobs, args.workers)
    wall = time.perf_counter() - t0
    per_cond = args.days * args.trials_per_day
    folders = [args.output / f"{posture}_{mode}" for mode, posture in conds]
    for ci, ((mode, posture), folder) in enumerate(zip(conds, folders, strict=True)):
        mine = [r for r in results if ci * per_cond <= r.index < (ci + 1) * per_cond]
        ev.write_eval_output(folder, mine, {"mode": mode, "posture": posture},
                             extra={"safety": args.safety, "operator": OPERATOR_MODELS,
                                    "seed": args.seed, "version": args.version})
    note = (f"In-silico replication: {args.days} days x {args.trials_per_day} trials per "
            f"condition, task {args.version}, safety mode {args.safety}, study seed {args.seed}; "
            f"{len(jobs)} trials in {wall:.0f} s.")
    files = report_from_paths(folders, args.output / "report",
                              title="sherlearn study: BMAC vs BMAT, sitting vs standing",
                              note=note)
    print(f"{len(jobs)} trials in {wall:.0f} s; report in {files.markdown} and {files.html}")
    return 0
