"""The paper's four conditions in silico: BMAC/BMAT x sitting/standing, N seeded trials each.

    HF_HUB_OFFLINE=1 python benchmarks/teleop_conditions.py --trials 20 --output outputs/teleop

Each trial: a fresh simulated operator ``make_operator(mode, posture, seed=1000 + k)`` on the
environment (safety ``barrier`` unless --safety says otherwise) with env seed ``k``. Figures per
condition and arm (true sclera force, the paper's metrics): mean and max |F_s| [mN], % of time
over the sclera-force limit (sherlearn.params.SCLERA_LIMIT_N, 120 mN; the keys say
``over_limit`` and conditions.json names the limit), completion time [s] of the completed
trials, and how often the AFC was active.
Writes ``conditions.json`` (per trial and summary) to --output and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sherlearn.params import SCLERA_LIMIT_N
from sherlearn.safety import SafetyMode

LIMIT_MN = SCLERA_LIMIT_N * 1e3
CONDITIONS = (("bmac", "sitting"), ("bmac", "standing"), ("bmat", "sitting"), ("bmat", "standing"))


def run_trial(env, mode: str, posture: str, k: int) -> dict:
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.operators import make_operator

    op = make_operator(mode, posture, seed=1000 + k)
    tr = run_episode(env, op, seed=k, before_step=op.before_step)
    a = tr.arrays()
    f = a["true_sclera_force"]
    mag = {"right": np.hypot(f[:, 0], f[:, 1]), "left": np.hypot(f[:, 2], f[:, 3])}
    row = {"mode": mode, "posture": posture, "seed": k, "success": tr.success,
           "time_s": tr.completion_time_s, "retina_contacts": tr.retina_contacts,
           "pins": list(tr.pins_touched), "clutches": getattr(op, "clutches", 0)}
    for i, arm in enumerate(("right", "left")):
        m = mag[arm] * 1e3
        row[f"{arm}_mean_mN"] = float(m.mean())
        row[f"{arm}_max_mN"] = float(m.max())
        row[f"{arm}_over_limit_pct"] = float(100.0 * np.mean(m > LIMIT_MN))
        row[f"{arm}_afc_pct"] = float(100.0 * np.mean(a["afc_active"][:, 2 * i:2 * i + 2].max(1)))
    return row


def summarize(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["success"]]
    s = {"trials": len(rows), "completed": len(ok),
         "completed_pct": 100.0 * len(ok) / max(len(rows), 1)}
    for key in ("right_mean_mN", "right_max_mN", "right_over_limit_pct", "right_afc_pct",
                "left_mean_mN", "left_max_mN", "left_over_limit_pct", "left_afc_pct", "clutches"):
        v = np.array([r[key] for r in rows], dtype=float)
        s[key] = [float(v.mean()), float(v.std())]
    t = np.array([r["time_s"] for r in ok]) if ok else np.array([np.nan])
    s["time_s"] = [float(t.mean()), float(t.std())]
    return s


def posture_effect(rows: list[dict]) -> dict:
    """Standing minus sitting per mode, with Welch's t-test p (the paper's statistic)."""
    from scipy import stats

    out = {}
    for mode in ("bmac", "bmat"):
        for key in ("right_mean_mN", "right_max_mN", "left_mean_mN", "left_max_mN", "time_s"):
            a, b = ([r[key] for r in rows if r["mode"] == mode and r["posture"] == p
                     and (key != "time_s" or r["success"])] for p in ("sitting", "standing"))
            if len(a) > 1 and len(b) > 1:
                p_val = float(stats.ttest_ind(b, a, equal_var=False).pvalue)
                out[f"{mode}:{key}"] = {"standing_minus_sitting": float(np.mean(b) - np.mean(a)),
                                        "welch_p": p_val}
    return out


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym

    import sherlearn.env  # noqa: F401

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--safety", choices=SafetyMode.names(), default=SafetyMode.BARRIER.value)
    ap.add_argument("--conditions", default="all", help="comma list like bmac:sitting (default all)")
    ap.add_argument("--output", type=Path, default=Path("outputs/teleop_conditions"))
    args = ap.parse_args(argv)
    conds = CONDITIONS if args.conditions == "all" else tuple(
        tuple(c.split(":")) for c in args.conditions.split(","))
    env = gym.make("sherlearn/VesselFollowing-v0", safety=args.safety).unwrapped
    rows, summary = [], {}
    for mode, posture in conds:
        t0 = time.time()
        cond_rows = [run_trial(env, mode, posture, k) for k in range(args.trials)]
        rows += cond_rows
        summary[f"{mode}:{posture}"] = s = summarize(cond_rows)
        print(f"{mode}:{posture:9s} done {s['completed']}/{s['trials']}  "
              f"R mean {s['right_mean_mN'][0]:.1f} max {s['right_max_mN'][0]:.1f} "
              f">{LIMIT_MN:g} {s['right_over_limit_pct'][0]:.2f}%  L mean {s['left_mean_mN'][0]:.1f} "
              f"max {s['left_max_mN'][0]:.1f} >{LIMIT_MN:g} {s['left_over_limit_pct'][0]:.2f}%  "
              f"AFC R {s['right_afc_pct'][0]:.1f}% L {s['left_afc_pct'][0]:.1f}%  "
              f"time {s['time_s'][0]:.1f}±{s['time_s'][1]:.1f} s  clutches {s['clutches'][0]:.1f}"
              f"  ({time.time() - t0:.0f} s wall)", flush=True)
    effect = posture_effect(rows)
    for key, e in effect.items():
        print(f"standing - sitting  {key:22s} {e['standing_minus_sitting']:+7.2f}  "
              f"Welch p = {e['welch_p']:.2g}")
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "conditions.json").write_text(json.dumps(
        {"sclera_limit_mN": LIMIT_MN, "summary": summary, "posture_effect": effect,
         "trials": rows}, indent=1))
    bad = [k for k, s in summary.items() if s["completed_pct"] < 90.0]
    if bad:
        print(f"below 90% completion: {', '.join(bad)}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
