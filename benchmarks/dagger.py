"""DAgger on v1: the learner's own rollouts, labelled by the scripted expert, beside the demos.

    round 0: sherlearn train --policy bc on the expert's demonstrations      -> bc_0
    round r: sherlearn record --agent dagger:bc_{r-1} (the learner drives, the expert labels;
             seeds disjoint from the demos' and the eval's) -> dagger_r
             lerobot-edit-dataset merge (data_{r-1}, dagger_r) -> data_r
             sherlearn train --policy bc on data_r                             -> bc_r
             sherlearn eval bc_r on the held-out seeds (barrier mode)          -> eval_r
    -> one table: round, episodes and frames trained on, success, pins, peak sclera force,
       barrier and retina-guard % of ticks

Every stage is the CLI a user runs (logged beside its output); a stage whose output exists is
skipped, so the study resumes after an interruption. The learner's inputs are the default ones
(what a real pair has: no simulator waypoint); only the labeller, the scripted expert, steers
by the simulator's waypoint, as a surgeon correcting the robot would by sight.

    .venv/bin/python benchmarks/dagger.py --demos /work/exp/expert/demos --out /work/exp/dagger
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from deployable import SHERLEARN, _run, merge  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def record_round(args: argparse.Namespace, learner: Path, r: int) -> list[Path]:
    """The learner's rollouts of round ``r``, in ``--parts`` parallel sessions (their folders:
    each round's data is merged from the recorded parts, never from a merged dataset, since
    lerobot 0.6.1's merge keeps its sources' ``meta/episodes/file_index`` and so cannot read a
    dataset it merged from per-episode metadata files)."""
    parts = [args.out / f"dagger_{r}_part{k}" for k in range(args.parts)]
    if all((p / "meta" / "info.json").is_file() for p in parts):
        return parts
    first = args.seed_base + (r - 1) * args.per_round
    sizes = [len(range(k, args.per_round, args.parts)) for k in range(args.parts)]
    procs = []
    for k, (part, n) in enumerate(zip(parts, sizes, strict=True)):
        cmd = [*SHERLEARN, "record", "--version", "v1", "--agent",
               f"dagger:{learner}" + (f":{args.beta:g}" if args.beta else ""),
               "--episodes", str(n), "--seed", str(first + sum(sizes[:k])), "--root", str(part),
               "--episode-time-s", str(args.time_limit_s), "--no-keyboard", "--no-progress",
               "--no-log"]
        print("$", " ".join(cmd[2:]), "&", flush=True)
        log = (args.out / f"record_{part.name}.log").open("w")
        procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                                      env={**os.environ, "HF_HUB_OFFLINE": "1"}))
    if any(p.wait() != 0 for p in procs):
        sys.exit(f"recording failed: see {args.out}/record_dagger_{r}_part*.log")
    return parts


def train(args: argparse.Namespace, data: Path, r: int) -> tuple[Path, float]:
    out = args.out / f"bc_{r}"
    if (out / "config.json").is_file():
        return out, float((out / "train_wall_s.txt").read_text()) \
            if (out / "train_wall_s.txt").is_file() else float("nan")
    cmd = [*SHERLEARN, "train", "--policy", "bc", "--dataset", str(data), "--output", str(out),
           "--force", "--threads", "1", "--val-episodes", str(args.val), "--steps",
           str(args.steps), "--no-progress", *args.train_args]
    wall = _run(cmd, args.out / f"train_bc_{r}.log")
    (out / "train_wall_s.txt").write_text(f"{wall:.1f}\n")
    return out, wall


def evaluate(args: argparse.Namespace, policy: Path, r: int) -> dict[str, Any]:
    dest = args.out / f"eval_{r}"
    if not (dest / "metrics.json").is_file():
        _run([*SHERLEARN, "eval", "--agent", f"checkpoint:{policy}", "--version", "v1",
              "--episodes", str(args.eval), "--seed", str(args.eval_seed), "--safety", "barrier",
              "--time-limit-s", str(args.time_limit_s), "--workers", str(args.workers),
              "--no-figures", "--output", str(dest), "--force"], args.out / f"eval_{r}.log")
    metrics: dict[str, Any] = json.loads((dest / "metrics.json").read_text())
    return metrics


def dataset_size(root: Path) -> tuple[int, int]:
    info = json.loads((root / "meta" / "info.json").read_text())
    return int(info["total_episodes"]), int(info["total_frames"])


def row(r: int, data: Path, wall: float, m: dict[str, Any]) -> dict[str, Any]:
    eps, frames = dataset_size(data)
    arms = m.get("arms", {})
    safe = m.get("safety_by_itself", m.get("safe_by_itself", {}))
    pins = m.get("pins_touched", {})
    return {
        "round": r, "episodes": eps, "frames": frames, "train_wall_s": round(wall, 1),
        "success": f"{m['successes']}/{m['episodes']}",
        "success_rate": m["success_rate"], "success_rate_ci95": m.get("success_rate_ci95"),
        "pins_mean": pins.get("mean") if isinstance(pins, dict) else pins,
        "max_sclera_force_mN": {a: v["sclera_force_max_mN"]["max"] for a, v in arms.items()},
        "max_pct_time_over_120mN": {a: v["pct_time_sclera_over_120mN"]["max"]
                                    for a, v in arms.items()},
        "retina_contacts": m.get("retina_contacts"),
        "safe_by_itself": safe,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", type=Path, required=True, help="the expert's demonstrations")
    p.add_argument("--demos-parts", type=Path, nargs="*", default=[],
                   help="the recorded parts --demos was merged from (merged again with each "
                   "round's rollouts; default: --demos itself)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--per-round", type=int, default=20, help="learner rollouts per round")
    p.add_argument("--parts", type=int, default=2, help="parallel recording sessions")
    p.add_argument("--beta", type=float, default=0.0, help="per-tick chance the expert drives")
    p.add_argument("--seed-base", type=int, default=2000,
                   help="first rollout seed (the demos use 0.., the eval 1000..)")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--val", type=int, default=5)
    p.add_argument("--eval", type=int, default=10)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--time-limit-s", type=float, default=60.0)
    p.add_argument("--train-args", nargs=argparse.REMAINDER, default=[],
                   help="passed to sherlearn train (last)")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    data = args.demos
    t0 = time.perf_counter()
    policy, wall = train(args, data, 0)
    rows.append(row(0, data, wall, evaluate(args, policy, 0)))
    print(json.dumps(rows[-1]), flush=True)
    sources = list(args.demos_parts or [args.demos])
    for r in range(1, args.rounds + 1):
        sources += record_round(args, policy, r)
        merged = args.out / f"data_{r}"
        if not (merged / "meta" / "info.json").is_file():
            merge(sources, merged, args.out / f"merge_data_{r}.log")
        data = merged
        policy, wall = train(args, data, r)
        rows.append(row(r, data, wall, evaluate(args, policy, r)))
        print(json.dumps(rows[-1]), flush=True)
    (args.out / "dagger.json").write_text(json.dumps(
        {"rows": rows, "wall_s": round(time.perf_counter() - t0, 1),
         "args": {k: str(v) for k, v in vars(args).items()}}, indent=1))
    print(f"{'round':>5} {'episodes':>8} {'frames':>8} {'success':>8} {'pins':>5}")
    for x in rows:
        print(f"{x['round']:>5} {x['episodes']:>8} {x['frames']:>8} {x['success']:>8} "
              f"{x['pins_mean'] if x['pins_mean'] is not None else float('nan'):>5.2f}")


if __name__ == "__main__":
    main()
