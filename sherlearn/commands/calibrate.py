"""``sherlearn calibrate``: the simulator beside the real SHER logs and beside the paper.

    ../shared/data/sher_robot_logs (9 real trials)  ->  per-trial statistics  \\
    the real-log condition in sim (--trials, safety off)  ->  the same statistics -> table 1
    the paper's four conditions in sim (--paper-trials each, safety paper) -> table 2
    -> OUTPUT/calibration.json, OUTPUT/calibration.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from sherlearn.commands._args import positive_int, seed


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "calibrate", help="the simulator vs the real SHER logs and vs the paper's table",
        description="Compare the simulator with real data. Table 1: the real-log condition "
        "(one hand on the right handle, cooperative, no force control, safety off: the "
        "protocol of the nine real logs in ../shared/data) against the logs' own statistics "
        "(per-trial max, in-eye mean, % time over 120 mN, |dF/dt| p95 and max, force-depth "
        "correlation), each with issue 15's acceptance range and PASS/FAIL. Table 2: the "
        "paper's four conditions (BMAC/BMAT x sitting/standing, safety paper) against the "
        "paper's published means and SDs. Writes a JSON and a figure (real vs simulated force "
        "traces, force vs depth). 20 trials take ~1 min; the paper table ~1 min per 5 trials "
        "per condition on 2 CPUs.")
    p.add_argument("--trials", type=positive_int, default=20,
                   help="simulated trials of the real-log condition (default 20)")
    p.add_argument("--paper-trials", type=positive_int, default=5,
                   help="simulated trials per paper condition (default 5; the paper ran 50)")
    p.add_argument("--skip-paper", action="store_true", help="leave out the paper's table")
    p.add_argument("--version", choices=("v0", "v1"), default="v1",
                   help="the task of the paper's table (default v1: the surgical world; v0: "
                   "the phantom the v0 datasets were recorded in)")
    p.add_argument("--plant", choices=("surgical", "v0"), default="surgical",
                   help="the simulated plant (default surgical: AllParams.surgical())")
    p.add_argument("--seed", type=seed, default=0, help="seed of the simulated surgeons")
    p.add_argument("--fit", action="store_true",
                   help="first refit the operator's two amplitudes on this plant (misalign_rad "
                   "to the in-eye mean, sweep_m to the mean per-trial max; the other rows are "
                   "then predictions)")
    p.add_argument("--fit-trials", type=positive_int, default=10,
                   help="trials per fitting round (default 10; up to 4 rounds)")
    p.add_argument("--set", action="append", default=None, metavar="NAME=VALUE",
                   help="change one number of the real-log operator (SingleHandProfile), "
                   "e.g. --set sweep_m=0.0013; repeatable")
    p.add_argument("--data", type=Path, default=None,
                   help="the real data folder (default $SHERLEARN_DATA or ../shared/data)")
    p.add_argument("--output", type=Path, default=Path("outputs/calibrate"),
                   help="folder for calibration.json and calibration.png "
                   "(default outputs/calibrate)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes for the paper table (default: all)")
    p.set_defaults(func=run)


def _bar(total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=False, file=sys.stderr)


def _profile(args: argparse.Namespace, real: dict[str, Any]) -> tuple[Any, list[Any]]:
    """The operator's profile: the defaults, ``--set`` changes, then ``--fit``."""
    from dataclasses import replace

    from sherlearn.calibration.fit import fit_profile, parse_overrides
    from sherlearn.teleop.operators.single_hand import SingleHandProfile

    changes: dict[str, Any] = parse_overrides(args.set)
    profile = replace(SingleHandProfile(), **changes)
    if not args.fit:
        return profile, []
    bar = _bar(4 * args.fit_trials, "fitting")
    try:
        profile, history = fit_profile(real, profile, args.fit_trials, args.seed, args.plant,
                                       progress=lambda k: bar.update(1))
    finally:
        bar.close()
    for h in history:
        print(f"fit round {h['round']}: " + ", ".join(
            f"{p} {v:.4g} -> {s} {h['sim'][s]:.0f} (real {h['real'][s]:.0f})"
            for (p, v), s in zip(h["params"].items(), h["sim"], strict=True)))
    return profile, history


def real_log_table(args: argparse.Namespace) -> tuple[list[Any], dict[str, Any]]:
    """Table 1 rows and the traces behind them."""
    from sherlearn.calibration import compare, reallog, sim

    data = args.data or reallog.default_data_dir()
    logs = reallog.read_robot_logs(data) if (data / reallog.ROBOT_LOGS).is_dir() else []
    force_log = reallog.read_force_log(data)
    real = compare.real_summaries(logs, force_log)
    profile, history = _profile(args, real)
    bar = _bar(args.trials, "real-log condition")
    try:
        traces = sim.run_trials(args.trials, seed=args.seed, plant=args.plant,
                                progress=lambda k: bar.update(1), profile=profile)
    finally:
        bar.close()
    rows = compare.compare(real, traces)
    return rows, {"logs": logs, "force_log": force_log, "sim": traces, "data": data,
                  "profile": profile, "fit": history}


def paper_table(args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Table 2: each published figure beside the simulated one, within 2 SD or not."""
    from sherlearn import evaluate as ev
    from sherlearn.commands.study import CONDITIONS, _jobs
    from sherlearn.report import tables
    from sherlearn.report.sources import ReportEpisode

    ns = argparse.Namespace(days=1, trials_per_day=args.paper_trials, seed=args.seed,
                            safety="paper", time_limit_s=None, version=args.version)
    results = ev.run_jobs(_jobs(ns, list(CONDITIONS)), args.workers)
    eps = [ReportEpisode("calibrate", r.index, {**r.condition, "mode": r.condition["mode"]},
                         r.metrics.to_dict()) for r in results]
    summary = tables.summarize(tables.group(eps, ("posture", "mode")))
    rows = tables.paper_comparison(summary)
    for row in rows:
        ok = math.isfinite(row["ours_mean"]) and \
            abs(row["ours_mean"] - row["paper_mean"]) <= 2 * row["paper_sd"]
        row["verdict"] = "PASS" if ok else "FAIL"
    afc = {c: s.arms["right"].get("afc_activations", (math.nan,))[0]
           for c, s in summary.items()}
    return rows, {"afc_activations_right": afc}


def paper_text(rows: list[dict[str, Any]], afc: dict[str, float]) -> str:
    head = ("condition", "hand", "metric", "paper", "sim", "within 2 SD")
    lines = [head]
    for r in rows:
        lines.append((r["condition"], "DH" if r["arm"] == "right" else
                      "NDH" if r["arm"] == "left" else "-", r["metric"],
                      f"{r['paper_mean']:.2f} +- {r['paper_sd']:.2f}",
                      f"{r['ours_mean']:.2f} +- {r['ours_sd']:.2f}", r["verdict"]))
    widths = [max(len(x[i]) for x in lines) for i in range(len(head))]
    text = "\n".join("  ".join(c.ljust(w) for c, w in zip(x, widths, strict=True)).rstrip()
                     for x in lines)
    acts = ", ".join(f"{c} {v:.1f}" for c, v in afc.items())
    return f"{text}\nAFC activations per trial, dominant hand: {acts}"


def run(args: argparse.Namespace) -> int:
    from sherlearn.calibration import compare, figure, sim

    rows, got = real_log_table(args)
    n_logs = len(got["logs"])
    src = f"{n_logs} real logs in {got['data']}" if n_logs else \
        "documented figures (DESIGN.md section 3): no real logs found"
    print(f"Real-log condition: one hand, cooperative, no force control, safety off; "
          f"{args.trials} simulated trials on the {sim.plant_name(args.plant)} plant vs {src}")
    print(compare.table_text(rows))
    from dataclasses import asdict

    doc: dict[str, Any] = {"plant": sim.plant_name(args.plant), "seed": args.seed,
                           "trials": args.trials, "real_logs": n_logs,
                           "real_log_condition": [r.to_dict() for r in rows],
                           "operator": asdict(got["profile"]), "fit": got["fit"]}
    if not args.skip_paper:
        prow, extra = paper_table(args)
        print(f"\nThe paper's table: {args.paper_trials} simulated trials per condition, "
              f"safety paper, task {args.version} (what `sherlearn study --version "
              f"{args.version}` runs)")
        print(paper_text(prow, extra["afc_activations_right"]))
        doc.update(paper_trials=args.paper_trials, paper=prow, **extra)
    args.output.mkdir(parents=True, exist_ok=True)
    out = args.output / "calibration.json"
    from sherlearn.metrics import jsonable

    out.write_text(json.dumps(jsonable(doc), indent=2, allow_nan=False))
    png = figure.calibration_figure(got["logs"], got["force_log"], got["sim"],
                                    args.output / "calibration.png")
    print(f"\nwrote {out} and {png}")
    return 0
