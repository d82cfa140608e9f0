"""Closed-loop control ticks per second and the real-time factor, beside its peers.

One tick = the safety layer for both arms + 10 physics steps (1 kHz under 100 Hz control) +
ports, retina and pin contacts + FBG sensors + the task's bookkeeping: ``env.step``. The
scripted surgeon's actions are computed outside the timed region. One process, one core.

Peers in the same run:
  - MuJoCo's bare ``mj_step`` on our own model, converted to ticks/s (the limit), timed in
    turns with our episodes;
  - gym-aloha's bimanual MuJoCo environment (physics only, its 50 Hz control), when its venv
    exists (it pins mujoco<3.9 and cannot share ours): ``bash benchmarks/setup_peers.sh``.
Target (DESIGN.md section 6): >= 100x real time on one core.

Also printed, the ceiling that physics and the safety layer alone put on any closed loop with this
model: 10 bare ``mj_step`` + one mean safety-layer tick (both arms, replaying this trial's
inputs, ``safety_latency.py``), nothing else (no sensors, task, observation or gym API).

    .venv/bin/python benchmarks/closed_loop.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import line, machine, timed_episodes  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ALOHA_PY = ROOT / ".bench" / "aloha" / "bin" / "python"


def ours_and_bare(episodes: int = 3, bare_s: float = 1.0) -> tuple[float, float, float]:
    """(closed-loop ticks/s, its real-time factor, bare mj_step steps/s), the two interleaved:
    one episode, then ``bare_s`` of bare ``mj_step``, and so on, so that a shared machine's
    drifting speed weighs on both alike."""
    from sherlearn.env.sim import SimPair
    from sherlearn.env.vessel_env import VesselFollowingEnv
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = VesselFollowingEnv()
    pol = ScriptedSurgeon()
    sim = SimPair()
    m, d = sim.model, sim.data
    ticks, busy, steps, bare = 0, 0.0, 0, 0.0
    for seed in range(episodes):
        n, s = timed_episodes(env, pol, range(seed, seed + 1))
        ticks, busy = ticks + n, busy + s
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < bare_s:
            mujoco.mj_step(m, d, nstep=1000)
            steps += 1000
        bare += time.perf_counter() - t0
    rate = ticks / busy
    return rate, rate * env.params.sim.control_dt_s, steps / bare


ALOHA_SNIPPET = r"""
import json, time
import numpy as np
from dm_control import mujoco
from dm_control.rl import control
from gym_aloha.constants import ASSETS_DIR, DT
from gym_aloha.tasks.sim import BOX_POSE, InsertionTask
from gym_aloha.utils import sample_insertion_pose
BOX_POSE[0] = np.concatenate(sample_insertion_pose(0))
physics = mujoco.Physics.from_xml_path(str(ASSETS_DIR / "bimanual_viperx_insertion.xml"))
task = InsertionTask()
env = control.Environment(physics, task, float("inf"), control_timestep=DT, n_sub_steps=None,
                          flat_observation=False)
with physics.reset_context():  # env.reset() would render the cameras
    task.initialize_episode(physics)
a = np.zeros(14)
n_sub = env._n_sub_steps
n, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < 3.0:  # physics and task, as control.Environment.step, no images
    task.before_step(a, physics)
    physics.step(n_sub)
    task.after_step(physics)
    task.get_reward(physics)
    n += 1
print(json.dumps({"steps_per_s": n / (time.perf_counter() - t0), "control_hz": 1.0 / DT}))
"""


def aloha() -> dict[str, float] | None:
    if not ALOHA_PY.exists():
        return None
    try:
        out = subprocess.run([str(ALOHA_PY), "-c", ALOHA_SNIPPET], capture_output=True,
                             text=True, timeout=120, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError) as err:
        print(f"gym-aloha peer failed: {err}")
        return None


def main() -> int:
    print(f"machine: {machine()}")
    rate, rtf, steps = ours_and_bare()
    print(f"closed loop: {rate:.0f} ticks/s, real-time factor {rtf:.1f}x (target >= 100x)")
    limit = steps / 10
    print(line("closed-loop ticks/s vs bare mj_step on our model (10 substeps/tick)", rate, limit,
               "ticks/s", f"mj_step {steps:.0f}/s"))
    peer = aloha()
    if peer is None:
        print("gym-aloha peer not set up (bash benchmarks/setup_peers.sh)")
    else:
        print(line("real-time factor vs gym-aloha physics-only", rtf,
                   peer["steps_per_s"] / peer["control_hz"], "x real time", "gym-aloha insertion"))
    print(line("real-time factor vs target", rtf, 100.0, "x", "DESIGN.md target 100x"))
    from safety_latency import record_inputs, time_layer

    safety_s = float(np.mean(time_layer(record_inputs(), repeats=2)))
    ceiling_tick_s = 10.0 / steps + safety_s
    print(f"ceiling: 10 x mj_step {1e6 * 10 / steps:.1f} us + safety layer (both arms, mean) "
          f"{1e6 * safety_s:.1f} us = {1e6 * ceiling_tick_s:.1f} us per tick")
    print(line("ceiling: physics + safety layer alone vs target", 0.01 / ceiling_tick_s, 100.0,
               "x real time", "DESIGN.md target 100x"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
