"""Figures of the hostile-command stress run (10^5 ticks per mode) for barrier and paper modes.

Scenarios in benchmarks/stress.py: random at full speed, constant lateral push,
oscillation, NaN bursts, the left arm shoving the eye while the right pushes.
The barrier's promise (<= 120 mN, joints in limits) is asserted in tests/test_safety_stress.py;
this script reports both modes side by side. The peer is the paper's own law (paper mode).

    .venv/bin/python benchmarks/safety_stress.py [--ticks 100000]
"""

from __future__ import annotations

import argparse
import time

from stress import SCENARIOS, run_stress

from sherlearn.params import SCLERA_LIMIT_N

LIMIT_MN = SCLERA_LIMIT_N * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=100_000, help="ticks per mode")
    args = ap.parse_args()
    res = {}
    for mode in ("barrier", "paper"):
        t0 = time.perf_counter()
        res[mode] = run_stress(mode, args.ticks // len(SCENARIOS), seed=0, progress=True)
        r = res[mode]
        print(f"{mode}: {r.ticks} ticks in {time.perf_counter() - t0:.0f} s; max true |F_s| "
              f"right {r.max_true_force_mN['right']:.1f} mN, left {r.max_true_force_mN['left']:.1f}"
              f" mN; max FBG reading right {r.max_read_force_mN['right']:.1f}, left "
              f"{r.max_read_force_mN['left']:.1f} mN; % ticks over {LIMIT_MN:g} mN right "
              f"{r.pct_over_120['right']:.2f}, left {r.pct_over_120['left']:.2f}; joint excess "
              f"{r.joint_excess:.2e}; arm-ticks stopped by faults {r.faults}", flush=True)
    for arm in ("right", "left"):
        b, p = res["barrier"].max_true_force_mN[arm], res["paper"].max_true_force_mN[arm]
        print(f"max sclera force {arm} [mN]: ours={b:.1f} peer={p:.1f} ratio={b / p:.3f}  "
              f"[peer: paper mode, the paper's law without the barrier]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
