"""How the AFC gains were chosen: a sweep of K_f and Gamma in paper mode (no barrier).

Scenario: random full-speed nominal commands on every component (the stress scenario
``random``; ``push``, a constant lateral push, kept every gain under 115 mN). The AFC replaces
only the lateral linear components (Eq. 10), so the angular ones still load the port. For each gain pair: the largest true
sclera force (right and left), the time over the sclera-force limit
(sherlearn.params.SCLERA_LIMIT_N, 120 mN), and the chatter of the AFC's commanded
lateral velocity (sign changes per second while active).

The gains reach the safety layer the way every caller's settings do: a SafetyConfig in the
environment's EnvConfig (``make_env(safety_config=...)``), never by patching the environment.

    .venv/bin/python benchmarks/afc_tuning.py
"""

from __future__ import annotations

import itertools

import numpy as np
from stress import scenario

from sherlearn.env.factory import EnvConfig, make_env
from sherlearn.params import SCLERA_LIMIT_N
from sherlearn.safety import AfcConfig, SafetyConfig

TICKS = 800
SCENARIO = "random"


def run(k_f: float, gamma: float) -> tuple[float, float, float, float]:
    cfg = SafetyConfig(afc=AfcConfig(k_f=k_f, gamma=gamma))
    env = make_env(EnvConfig(safety="paper", safety_config=cfg, time_limit_s=1e9))
    dt = env.control_dt_s
    limit_mn = SCLERA_LIMIT_N * 1e3
    env.reset(seed=0)
    gen = scenario(SCENARIO, np.random.default_rng(0), dt)
    fmax = {"right": 0.0, "left": 0.0}
    over, flips, active_ticks, prev = 0, 0, 0, 0.0
    for k in range(TICKS):
        _, _, _, _, info = env.step(gen(k).astype(np.float32))
        for arm in fmax:
            f = float(np.linalg.norm(info["true_sclera_force"][arm])) * 1e3
            fmax[arm] = max(fmax[arm], f)
            over += f > limit_mn
        rep = info["safety"].right
        if rep.afc_active[0]:
            active_ticks += 1
            v = rep.desired_twist[0]
            flips += (v * prev) < 0
            prev = v
    env.close()
    chatter = flips / max(active_ticks * dt, 1e-9)
    return fmax["right"], fmax["left"], 100 * over / (2 * TICKS), chatter


def main() -> int:
    over = f"%>{SCLERA_LIMIT_N * 1e3:g}"
    print(f"{'K_f':>6} {'Gamma':>6} {'max_R_mN':>9} {'max_L_mN':>9} {over:>6} {'flips/s':>8}")
    for k_f, gamma in itertools.product((0.03, 0.1, 0.3), (5.0, 20.0, 80.0)):
        r, lf, pct, chat = run(k_f, gamma)
        print(f"{k_f:>6} {gamma:>6} {r:>9.1f} {lf:>9.1f} {pct:>6.2f} {chat:>8.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
