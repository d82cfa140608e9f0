"""Run every benchmark script, keep their ``ours=... peer=... ratio=...`` lines, and write the
table of benchmarks/README.md from them (nothing in the table is typed by hand).

    .venv/bin/python benchmarks/run_all.py            # all scripts, then README.md
    .venv/bin/python benchmarks/run_all.py closed_loop safety_latency
"""

from __future__ import annotations

import datetime as dt
import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import machine  # noqa: E402

SCRIPTS = {  # name: (arguments, what it measures)
    "closed_loop": ([], "closed-loop ticks/s and real-time factor (physics, sensors, safety)"),
    "safety_latency": ([], "safety layer latency per tick, both arms"),
    "safety_stress": (["--ticks", "20000"], "peak sclera force under hostile commands"),
    "record_throughput": ([], "recording throughput and save time"),
    "dataset_files": ([], "many episodes: write, first and cached load (one file per episode)"),
    "eval_throughput": ([], "eval episodes per minute on 2 cores"),
    "train_throughput": ([], "BC training samples per second on 2 CPUs"),
    "ros_rate": ([], "ROS 1 command rate and latency"),
}
LINE = re.compile(r"ours=\S+.* peer=\S+.* ratio=\S+")


def run(name: str, args: list[str]) -> tuple[list[str], float, int, str]:
    """Figure lines, wall seconds, exit status, and the full stdout."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE / f"{name}.py"), *args], capture_output=True,
                          text=True, timeout=600)
    wall = time.perf_counter() - t0
    lines = [ln.strip() for ln in proc.stdout.splitlines() if LINE.search(ln)]
    if proc.returncode:
        err = (proc.stderr.strip().splitlines() or ["(no stderr)"])[-1]
        print(f"  {name} exited {proc.returncode}: {err}", flush=True)
        lines.append(f"(exit {proc.returncode}: {err[:160]})")
    return lines, wall, proc.returncode, proc.stdout


def main() -> int:
    names = sys.argv[1:] or [n for n in SCRIPTS if (HERE / f"{n}.py").exists()]
    rows = []
    for name in names:
        args, what = SCRIPTS.get(name, ([], ""))
        print(f"== {name} {' '.join(args)}", flush=True)
        lines, wall, rc, _ = run(name, args)
        for ln in lines:
            print("  " + ln)
        rows.append((name, args, what, lines, wall, rc))
    stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    out = [
        "# Benchmarks",
        "",
        "Every figure below is a line printed by the script named beside it, measured in one run",
        f"of `benchmarks/run_all.py` on {stamp}, machine: {machine()}.",
        "Each line puts our figure beside a peer measured in the same run (`ratio = ours / peer`).",
        "The machine is a shared 2-core box: the load average above says how busy it was, and",
        "tail latencies (p99) mostly measure the other processes, not the code.",
        "",
        "Reproduce one: `.venv/bin/python benchmarks/<script>.py`; all and this table:",
        "`.venv/bin/python benchmarks/run_all.py`. Peers that live in their own venv",
        "(gym-aloha pins `mujoco<3.9`): `bash benchmarks/setup_peers.sh` first.",
        "",
        "| script | measures | figure (ours / peer / ratio) | wall s | exit |",
        "|---|---|---|---|---|",
    ]
    for name, args, what, lines, wall, rc in rows:
        cmd = f"`{name}.py{(' ' + ' '.join(args)) if args else ''}`"
        for k, ln in enumerate(lines or ["(no figure printed)"]):
            out.append(f"| {cmd if k == 0 else ''} | {what if k == 0 else ''} | {ln} | "
                       f"{f'{wall:.0f}' if k == 0 else ''} | {rc if k == 0 else ''} |")
    print("== profile_tick", flush=True)
    _, _, prc, prof = run("profile_tick", [])
    out += ["", "## Where the closed loop's time goes", "",
            "`benchmarks/profile_tick.py` (wall clock per stage of `env.step`, same run):", "",
            "```", *(prof.strip().splitlines() if prc == 0 else [f"(exit {prc})"]), "```"]
    (HERE / "README.md").write_text("\n".join(out) + "\n" + _NOTES)
    print(f"wrote {HERE / 'README.md'}")
    return 0


_NOTES = """
## Other scripts

- `profile_tick.py`: where the closed loop's time goes, by stage (wall clock; table above).
- `afc_tuning.py`: the K_f x Gamma sweep behind the AFC gains (sherlearn/safety/afc.py).
- `teleop_conditions.py`: the four in-silico conditions, BMAC/BMAT x sitting/standing.
- `golden_frames.py`: seeded episodes kept frame by frame; `--compare OLD.npz` says whether a change kept them bit for bit.
- `code_size.py`: module and function sizes of the package (the figures `tests/test_layout.py` holds).
- `stress.py`: the hostile-command drivers behind `safety_stress.py` and `safety_plants.py` (was `sherlearn/safety/stress.py`).
"""


if __name__ == "__main__":
    raise SystemExit(main())
