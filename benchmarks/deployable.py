"""Issue 16's study: policies from observations a real robot has, on v1, in ``barrier`` mode.

    demonstrations (sherlearn record, v1, --agent expert or an operator model, seeds 0..N-1)
      -> sherlearn train --policy bc|act|diffusion (default inputs: no simulator waypoint,
         observation.vision from the microscope detector), each with a stated step budget
      -> sherlearn eval on held-out seeds (1000..), barrier mode
      -> one table: success, peak sclera force, ticks over 120 mN, retina contacts, barrier and
         retina-guard % of ticks, safety.correction, training wall time

Every stage is the CLI a user runs (the commands are printed and logged), so each figure can be
reproduced one command at a time. A stage whose output exists is skipped (``--force`` redoes
it), so the study resumes after an interruption. Training runs can go in parallel
(``--parallel``: one torch thread each), as they would on a 2-core machine.

    .venv/bin/python benchmarks/deployable.py --out /work/exp/expert --demos 50 --eval 50
    .venv/bin/python benchmarks/deployable.py --out /work/exp/bmat --agent operator:bmat:sitting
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

ROOT = Path(__file__).resolve().parents[1]
SHERLEARN = [sys.executable, "-m", "sherlearn"]
BUDGETS = {"bc": ["--steps", "5000"],
           "act": ["--fps", "25", "--steps", "8000"],
           "diffusion": ["--fps", "25", "--steps", "4000"]}
"""Per kind: optimizer steps (each fits in 30 minutes on one core of this 2-core machine) and
the rate it trains and acts at (ACT, diffusion: 25 fps, the microscope camera's rate; BC: the
100 Hz control rate)."""


def _run(cmd: list[str], log: Path) -> float:
    """Run ``cmd`` (output to ``log``); its wall time [s]; exit on failure."""
    print("$", " ".join(cmd[2:] if cmd[:2] == SHERLEARN[:2] else cmd), flush=True)
    t0 = time.perf_counter()
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with log.open("w") as f:
        rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    if rc != 0:
        sys.exit(f"failed ({rc}): see {log}")
    return time.perf_counter() - t0


def _record_cmd(args: argparse.Namespace, root: Path, seed: int, episodes: int) -> list[str]:
    return [*SHERLEARN, "record", "--version", "v1", "--agent", args.agent, "--episodes",
            str(episodes), "--seed", str(seed), "--root", str(root), "--no-keyboard",
            "--no-progress", "--no-log", *(["--video"] if args.video else [])]


def record(args: argparse.Namespace, out: Path) -> Path:
    """The demonstrations, seeds 0..N-1: in ``--record-parts`` parallel ``sherlearn record``
    sessions (seeds split in runs), then merged by lerobot's own ``lerobot-edit-dataset``."""
    root = out / "demos"
    if (root / "meta" / "info.json").is_file() and not args.force:
        return root
    t0 = time.perf_counter()
    if args.record_parts <= 1:
        _run(_record_cmd(args, root, 0, args.demos), out / "record.log")
    else:
        sizes = [len(range(k, args.demos, args.record_parts)) for k in range(args.record_parts)]
        seeds = [sum(sizes[:k]) for k in range(args.record_parts)]
        parts = [out / f"demos_part{k}" for k in range(args.record_parts)]
        procs = []
        for part, seed, n in zip(parts, seeds, sizes, strict=True):
            cmd = _record_cmd(args, part, seed, n)
            print("$", " ".join(cmd[2:]), "&", flush=True)
            log = (out / f"record_{part.name}.log").open("w")
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                                          env={**os.environ, "HF_HUB_OFFLINE": "1"}))
        if any(p.wait() != 0 for p in procs):
            sys.exit(f"recording failed: see {out}/record_demos_part*.log")
        merge(parts, root, out / "merge.log")
    (out / "record_wall_s.txt").write_text(f"{time.perf_counter() - t0:.1f}\n")
    return root


def merge(parts: list[Path], root: Path, log: Path) -> None:
    """``lerobot-edit-dataset --operation.type merge`` (episode conditions kept)."""
    edit = str(Path(sys.executable).with_name("lerobot-edit-dataset"))
    ids = [f"local/{p.name}" for p in parts]
    _run([edit, "--new_repo_id", "local/demos", "--new_root", str(root), "--operation.type",
          "merge", "--operation.repo_ids", str(ids), "--operation.roots",
          str([str(p) for p in parts])], log)


def train_cmd(kind: str, demos: Path, out: Path, args: argparse.Namespace) -> list[str]:
    extra = ["--privileged"] if args.privileged else []
    extra += ["--images"] if args.images and kind != "bc" else []
    return [*SHERLEARN, "train", "--policy", kind, "--dataset", str(demos), "--output",
            str(out / kind), "--force", "--threads", "1", "--val-episodes", str(args.val),
            *BUDGETS[kind], *extra, *args.train_args]


def train_all(args: argparse.Namespace, demos: Path, out: Path) -> dict[str, float]:
    todo = [k for k in args.kinds if args.force or not (out / k / "config.json").is_file()]
    walls: dict[str, float] = {}
    procs: list[tuple[str, subprocess.Popen[bytes], float, Any]] = []
    for kind in todo:
        cmd = train_cmd(kind, demos, out, args)
        if not args.parallel:
            walls[kind] = _run(cmd, out / f"train_{kind}.log")
            continue
        print("$", " ".join(cmd[2:]), "&", flush=True)
        log = (out / f"train_{kind}.log").open("w")
        env = {**os.environ, "HF_HUB_OFFLINE": "1"}
        procs.append((kind, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                             cwd=ROOT), time.perf_counter(), log))
    for kind, p, t0, log in procs:
        if p.wait() != 0:
            sys.exit(f"training {kind} failed: see {out / f'train_{kind}.log'}")
        walls[kind] = time.perf_counter() - t0
        log.close()
    for kind, wall in walls.items():
        (out / kind / "train_wall_s.txt").write_text(f"{wall:.1f}\n")
    return walls


def evaluate(args: argparse.Namespace, out: Path, kind: str) -> dict[str, Any]:
    dest = out / f"eval_{kind}"
    if args.force or not (dest / "metrics.json").is_file():
        cmd = [*SHERLEARN, "eval", "--agent", f"checkpoint:{out / kind}", "--version", "v1",
               "--episodes", str(args.eval), "--seed", str(args.eval_seed), "--safety",
               "barrier", "--output", str(dest), "--force", "--no-figures", "--workers",
               str(args.workers)]
        _run(cmd, out / f"eval_{kind}.log")
    return dict(json.loads((dest / "metrics.json").read_text()))


def _wall(out: Path, kind: str) -> float:
    p = out / kind / "train_wall_s.txt"
    return float(p.read_text()) if p.is_file() else float("nan")


def row(kind: str, m: dict[str, Any], out: Path) -> dict[str, Any]:
    """The table's figures from an eval's metrics.json (maxima over the episodes; the guards'
    % of ticks pooled over every tick)."""
    safe = m.get("safe_by_itself", {}).get("arms", {})
    r: dict[str, Any] = {"policy": kind, "success_rate": m.get("success_rate"),
                         "successes": m.get("successes"), "episodes": m.get("episodes"),
                         "train_wall_min": round(_wall(out, kind) / 60.0, 1),
                         "retina_contacts_max": m.get("retina_contacts", {}).get("max")}
    for arm in ("right", "left"):
        per, a = m.get("arms", {}).get(arm, {}), safe.get(arm, {})
        r[f"{arm}_max_mN"] = per.get("sclera_force_max_mN", {}).get("max")
        r[f"{arm}_pct_over_120mN_max"] = per.get("pct_time_sclera_over_120mN", {}).get("max")
        r[f"{arm}_barrier_pct"] = a.get("pct_time_barrier_active")
        r[f"{arm}_retina_guard_pct"] = a.get("pct_time_guard_retina")
        r[f"{arm}_correction_mean_mps"] = a.get("correction_mean_mps")
    r["safe_by_itself"] = m.get("safe_by_itself", {}).get("safe")
    return r


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--agent", default="expert", help="the demonstrator (default expert)")
    p.add_argument("--demos", type=int, default=55)
    p.add_argument("--eval", type=int, default=50)
    p.add_argument("--val", type=int, default=5, help="demonstrations held out of training "
                   "for the open-loop error (default 5: train on the rest)")
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--kinds", nargs="+", default=["bc", "act", "diffusion"])
    p.add_argument("--privileged", action="store_true")
    p.add_argument("--images", action="store_true")
    p.add_argument("--video", action="store_true")
    p.add_argument("--parallel", action="store_true")
    p.add_argument("--record-parts", type=int, default=2,
                   help="parallel recording sessions, merged with lerobot-edit-dataset")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--force", action="store_true")
    p.add_argument("--stage", choices=["all", "record", "train", "eval"], default="all")
    p.add_argument("train_args", nargs="*", help="after --: more sherlearn train flags")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    demos = record(args, args.out)
    if args.stage in ("all", "train"):
        train_all(args, demos, args.out)
    if args.stage in ("all", "eval"):
        rows = [row(k, evaluate(args, args.out, k), args.out) for k in args.kinds]
        (args.out / "table.json").write_text(json.dumps(rows, indent=1))
        for r in rows:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
