"""Where the closed loop's time goes: cProfile over one scripted trial, grouped by stage.

    .venv/bin/python benchmarks/profile_tick.py
"""

from __future__ import annotations

import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

STAGES = {  # stage: (file suffix, function names)
    "physics (mj_step x10)": ("~", ("<built-in method mujoco._functions.mj_step>",)),
    "safety layer, both arms": ("safety/layer.py", ("tick",)),
    "ports/retina/pins + FBG model": ("env/sim.py", ("_contacts", "_read_sensors")),
    "task bookkeeping": ("env/task.py", ("update",)),
    "observation + info dicts": ("env/vessel_env.py", ("_observation", "_info")),
}


def main() -> int:
    from sherlearn.env.vessel_env import VesselFollowingEnv
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = VesselFollowingEnv()
    pol = ScriptedSurgeon()
    obs, _ = env.reset(seed=1)
    actions = []
    while True:
        a = pol(obs)
        actions.append(a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.reset(seed=1)
    prof = cProfile.Profile()
    prof.enable()
    for a in actions:
        env.step(a)
    prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[3] for k, v in stats.stats.items()
                if k[2] == "step" and k[0].endswith("vessel_env.py"))
    print(f"machine: {machine()}")
    print(f"{len(actions)} ticks, {total / len(actions) * 1e6:.0f} us per env.step under cProfile")
    for name, (suffix, funcs) in STAGES.items():
        cum = sum(v[3] for k, v in stats.stats.items() if k[2] in funcs and k[0].endswith(suffix))
        print(f"  {name:32s} {cum / len(actions) * 1e6:7.0f} us  {100 * cum / total:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
