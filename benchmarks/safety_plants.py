"""The barrier guarantee over randomised plants: 20+ plants drawn over the stated set
(sherlearn.safety.guards.PlantSet; drawn by benchmarks/stress.py.sample_plant), each with
10^4 ticks of hostile streams (benchmarks/stress.py: SCENARIOS + HOSTILE), in barrier mode,
with paper mode on the same plants and streams as the peer.

Prints one row per plant (port stiffness and damping, orbit x, bias; max true and FBG sclera
force per arm in mN, ticks over 120 mN, the tip's least gap to the retina, the largest tip force,
each tool's insertion range, joint excess, faults) and the totals.

    .venv/bin/python benchmarks/safety_plants.py [--plants 20] [--ticks 10000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from stress import HOSTILE, SCENARIOS, run_plant_stress, sample_plant

from sherlearn.params import SCLERA_LIMIT_N

STREAMS = SCENARIOS + HOSTILE
LIMIT_MN = SCLERA_LIMIT_N * 1e3


def _row(i: int, draw: dict[str, float], r, mode: str) -> str:
    f = {a: r.max_true_n[a] * 1e3 for a in ("right", "left")}
    fr = {a: r.max_read_n[a] * 1e3 for a in ("right", "left")}
    gap = min(r.min_retina_gap_m.values()) * 1e3
    tip = max(r.max_tip_force_n.values()) * 1e3
    dmin = min(v[0] for v in r.depth_range_m.values()) * 1e3
    dmax = max(v[1] for v in r.depth_range_m.values()) * 1e3
    over = sum(r.over_true.values()), sum(r.over_read.values())
    return (f"| {i} | {mode} | {draw['port_stiffness_npm']:.0f} | {draw['port_damping_nspm']:.2f} "
            f"| {draw['orbit_stiffness_x']:.2f} / {draw['orbit_damping_x']:.2f} | "
            f"{draw['fbg_bias_sd_n'] * 1e3:.2f} | {f['right']:.1f} / {f['left']:.1f} | "
            f"{fr['right']:.1f} / {fr['left']:.1f} | {over[0]} / {over[1]} | {gap:.3f} | "
            f"{tip:.2f} | {dmin:.2f}-{dmax:.2f} | {r.joint_excess:.1e} | "
            f"{', '.join(f'{k} {v}' for k, v in sorted(r.faults.items())) or '-'} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--ticks", type=int, default=10_000, help="ticks per plant (all streams)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paper", action="store_true", help="also run paper mode (the peer)")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)
    if args.plants < 1 or args.ticks < len(STREAMS):
        ap.error(f"--plants must be >= 1 and --ticks >= {len(STREAMS)}")
    rng = np.random.default_rng(args.seed)
    per = args.ticks // len(STREAMS)
    print("| plant | mode | k port N/m | c port N s/m | orbit k / c x | bias sd mN | max true |F_s| "
          f"R / L mN | max FBG R / L mN | ticks > {LIMIT_MN:g} mN true / FBG | least retina gap mm | "
          "max tip force mN | insertion mm | joint excess | faults (arm-ticks) |")
    print("|" + "---|" * 14)
    out, worst, over, t0 = [], 0.0, 0, time.perf_counter()
    for i in range(args.plants):
        params, draw = sample_plant(rng)
        for mode in ("barrier", "paper") if args.paper else ("barrier",):
            r = run_plant_stress(params, STREAMS, per, seed=args.seed * 1000 + i, mode=mode,
                                 reset_every=per)
            print(_row(i, draw, r, mode), flush=True)
            out.append({"plant": i, "mode": mode, **draw, "ticks": r.ticks,
                        "max_true_mN": {a: v * 1e3 for a, v in r.max_true_n.items()},
                        "max_read_mN": {a: v * 1e3 for a, v in r.max_read_n.items()},
                        "over_true": r.over_true, "over_read": r.over_read,
                        "min_retina_gap_mm": {a: v * 1e3 for a, v in r.min_retina_gap_m.items()},
                        "max_tip_force_mN": {a: v * 1e3 for a, v in r.max_tip_force_n.items()},
                        "depth_range_mm": {a: [x * 1e3 for x in v]
                                           for a, v in r.depth_range_m.items()},
                        "joint_excess": r.joint_excess, "faults": r.faults, "guards": r.guards,
                        "worst": r.worst})
            if mode == "barrier":
                worst = max(worst, *r.max_true_n.values(), *r.max_read_n.values())
                over += sum(r.over_true.values()) + sum(r.over_read.values())
    print(f"\nbarrier: {args.plants} plants x {per * len(STREAMS)} ticks in "
          f"{time.perf_counter() - t0:.0f} s; largest sclera force (true or FBG) "
          f"{worst * 1e3:.1f} mN; ticks over {LIMIT_MN:g} mN: {over}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
