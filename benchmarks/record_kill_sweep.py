"""SIGKILL sweep: `sherlearn record --resume` killed at N random moments, most inside saves;
after each kill plain ``LeRobotDataset`` must load every saved episode, contiguous.

The sweep is tests/test_record_kill.py's :func:`sweep` (22 kills in CI), here with more kills:
how the kills are drawn and what is checked is said there. 2026-12-15, 2-core shared VM, load
4.1: 100 kills in 595 s, 86 inside saves (52 in lerobot's staged writes, 34 in the publish), 6
between saves, 8 at startup/resume; 15 left an uncommitted episode's files; every load OK.

    .venv/bin/python benchmarks/record_kill_sweep.py [--kills 100] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=100, help="kills (default 100)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the kill moments (default 1)")
    args = ap.parse_args()
    if args.kills < 1:
        ap.error("--kills must be >= 1")
    from test_record_kill import summary, sweep

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="kill_sweep_") as tmp:
        kills = sweep(Path(tmp), args.kills, args.seed)  # raises at the first bad load
    print(f"# {machine()}; {time.perf_counter() - t0:.0f} s")
    print(summary(kills))
    steps: dict[str, int] = {}
    for k in kills:  # file and episode numbers as N
        step = re.sub(r"\d+", "N", k.step) or "(none)"
        steps[step] = steps.get(step, 0) + 1
    for step, n in sorted(steps.items(), key=lambda kv: -kv[1]):
        print(f"  {n:4d}  killed at/after: {step}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
