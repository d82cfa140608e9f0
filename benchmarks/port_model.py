"""The port and orbit of v0 (``AllParams()``) and the surgical plant (``AllParams.surgical()``)
under one scripted stimulus of the right tool, through the safety layer in mode "off":

  A. force-displacement: the tool moved across the shaft at the port, 2 mm/s, 0 -> 2.5 mm;
  B. rate: the same 1 mm move at 1 and 3 mm/s, the force at its end and 2 s later;
  C. force-depth: 1 mm across at 4 mm deep, then inserted 4 -> 20 mm at 2 mm/s (20 mm: the
     retina lies ~21.5 mm down the shaft from the port);
  D. insertion reversal: 1 mm in and out at 1 mm/s, the lateral force the FBG sees;
  E. the cost per control tick: ``make_env(params=...)`` stepped with a zero action, v0 and
     surgical in turns in this process.

Each with the eye free (the whole plant: orbit, both ports) and, for A and C, the eye held (the
port alone). Forces are the true sclera force of the right tool, mN.

    .venv/bin/python benchmarks/port_model.py [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_port_model import axial, depth, drive, held_eye, lateral  # noqa: E402

from sherlearn.params import AllParams  # noqa: E402
from sherlearn.robot.sim.pair import SimPair  # noqa: E402

DT = 0.01
PLANTS = {"v0": AllParams, "surgical": AllParams.surgical}


def _f_mn(sim: SimPair) -> float:
    return float(np.linalg.norm(sim.true_sclera_force("right")) * 1e3)


def _sim(plant: str, eye: str) -> SimPair:
    p = PLANTS[plant]()
    return held_eye(p) if eye == "held" else SimPair(p)


def force_displacement(plant: str, eye: str) -> dict[str, float]:
    sim = _sim(plant, eye)
    out: dict[str, float] = {}
    for k in range(1, 6):  # 0.5 mm steps at 2 mm/s
        drive(sim, lateral(0.002), 0.25)
        out[f"{0.5 * k:.1f}mm"] = _f_mn(sim)
    return out


def rate(plant: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for v in (0.001, 0.003):
        sim = _sim(plant, "free")
        drive(sim, lateral(v), 0.001 / v)
        out[f"{v * 1e3:.0f}mm/s_end"] = _f_mn(sim)
        drive(sim, {}, 2.0)
        out[f"{v * 1e3:.0f}mm/s_2s_later"] = _f_mn(sim)
    return out


def force_depth(plant: str, eye: str) -> dict[str, float]:
    sim = _sim(plant, eye)
    drive(sim, axial(-0.005), 1.6)  # 12 -> 4 mm
    drive(sim, lateral(0.002), 0.5)  # 1 mm across
    drive(sim, {}, 1.0)
    out = {f"{depth(sim) * 1e3:.0f}mm": _f_mn(sim)}
    for _ in range(4):  # 4 mm at 2 mm/s, four times
        drive(sim, axial(0.002), 2.0)
        out[f"{depth(sim) * 1e3:.0f}mm"] = _f_mn(sim)
    return out


def reversal(plant: str) -> dict[str, float]:
    sim = _sim(plant, "free")
    trace = []
    for v in (0.001, -0.001):
        for _ in range(100):
            drive(sim, axial(v), DT)
            trace.append(sim.true_sclera_force("right").copy())
    t = np.array(trace) * 1e3
    return {"lateral_in_mN": float(np.linalg.norm(t[95])),
            "lateral_out_mN": float(np.linalg.norm(t[195])),
            "max_dFdt_mNps": float(np.abs(np.diff(np.linalg.norm(t, axis=1))).max() / DT)}


def tick_cost(ticks: int = 1000, rounds: int = 3) -> dict[str, float]:
    """Mean seconds per env.step, v0 and surgical in turns (best of ``rounds``), in µs."""
    from sherlearn.env.factory import make_env

    envs = {k: make_env(params=f()) for k, f in PLANTS.items()}
    best = {k: float("inf") for k in envs}
    for _ in range(rounds):
        for k, env in envs.items():
            env.reset(seed=0)
            act = np.zeros(env.action_space.shape or (0,))
            t0 = time.perf_counter()
            for _ in range(ticks):
                _, _, term, trunc, _ = env.step(act)
                if term or trunc:
                    env.reset(seed=0)
            best[k] = min(best[k], (time.perf_counter() - t0) / ticks)
    return {f"{k}_us": v * 1e6 for k, v in best.items()} | {
        "surgical_over_v0": best["surgical"] / best["v0"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    res: dict[str, Any] = {}
    for plant in PLANTS:
        res[plant] = {"force_displacement_free": force_displacement(plant, "free"),
                      "force_displacement_held": force_displacement(plant, "held"),
                      "rate_free": rate(plant),
                      "force_depth_free": force_depth(plant, "free"),
                      "force_depth_held": force_depth(plant, "held"),
                      "reversal_free": reversal(plant)}
    res["tick_cost"] = tick_cost()
    for plant in PLANTS:
        for name, row in res[plant].items():
            print(f"{plant:9s} {name:24s} " + "  ".join(f"{k} {v:.1f}" for k, v in row.items()))
    print("tick cost " + "  ".join(f"{k} {v:.2f}" for k, v in res["tick_cost"].items()))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
