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
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import line, machine, timed_episodes  # noqa: E402

from sherlearn.params import CONTROL_DT_S, PHYSICS_DT_S  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ALOHA_PY = ROOT / ".bench" / "aloha" / "bin" / "python"
SUBSTEPS = round(CONTROL_DT_S / PHYSICS_DT_S)
"""Physics steps per control tick (10: 1 kHz under 100 Hz)."""


class Aloha:
    """gym-aloha's insertion env in its own venv, as a worker that runs one timed chunk of
    physics-only control steps per request (imports and set-up are outside the timing)."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None
        self.steps, self.seconds, self.control_hz = 0, 0.0, float("nan")
        # stderr to a file, not a pipe: a pipe nobody reads fills up with the worker's
        # warnings and blocks it
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed in close()
        if not ALOHA_PY.exists():
            return
        self.proc = subprocess.Popen([str(ALOHA_PY), "-c", ALOHA_SNIPPET], text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._stderr)
        # wait out its imports and set-up, which would otherwise run beside our first episode
        self._request(None)

    def _request(self, seconds: float | None) -> dict[str, float] | None:
        """Send a chunk request (None: only read the next reply); the reply, or None if the
        worker failed (then it is closed and its stderr printed)."""
        if self.proc is None:
            return None
        try:
            assert self.proc.stdin is not None and self.proc.stdout is not None
            if seconds is not None:
                self.proc.stdin.write(f"{seconds}\n")
                self.proc.stdin.flush()
            out: dict[str, float] = json.loads(self.proc.stdout.readline())
            return out
        except (OSError, ValueError, AssertionError) as err:
            self._stderr.seek(0)
            print(f"gym-aloha peer failed: {err} {self._stderr.read()[-500:]}")
            self.close()
            return None

    def chunk(self, seconds: float) -> None:
        out = self._request(seconds)
        if out is None:
            return
        self.steps += out["steps"]
        self.seconds += out["seconds"]
        self.control_hz = out["control_hz"]

    def rate(self) -> dict[str, float] | None:
        if not self.seconds:
            return None
        return {"steps_per_s": self.steps / self.seconds, "control_hz": self.control_hz}

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None
        self._stderr.close()


def _worlds() -> list[tuple[str, Any, Any]]:
    """(label, env, policy) per world: v0 with the scripted surgeon (the v0 demonstrator),
    v1 (surgical port and orbit, generated layouts, the view rule) with the scripted expert,
    without and with its microscope vision step (the peer comparison is without: gym-aloha's
    physics-only env renders nothing)."""
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.env.factory import make_env
    from sherlearn.teleop.scripted import ScriptedSurgeon

    v0 = make_env()
    v1 = make_env(version="v1", vision=False)  # physics, safety, task: as gym-aloha's peer
    v1_vision = make_env(version="v1")  # + the microscope vision step (render, detect, track)
    expert = make_agent(parse_agent("expert"), seed=0, control_dt_s=v1.control_dt_s)
    return [("v0", v0, ScriptedSurgeon()), ("v1", v1, expert),
            ("v1+vision", v1_vision, expert)]


def in_turns(episodes: int = 3, chunk_s: float = 1.0
             ) -> tuple[dict[str, tuple[float, float]], float, dict[str, float] | None]:
    """({world: (closed-loop ticks/s, real-time factor)}, bare mj_step steps/s, gym-aloha's
    rate), timed in turns: one episode of each world, ``chunk_s`` of bare ``mj_step``,
    ``chunk_s`` of gym-aloha, and again; a shared machine's drifting speed then weighs on all
    alike."""
    from sherlearn.robot.sim.pair import SimPair

    worlds = _worlds()
    sim = SimPair()
    m, d = sim.model, sim.data
    for _, env, pol in worlds:  # warm-up, untimed: compiled kernels loaded, caches filled
        obs, _ = env.reset(seed=100)
        for _ in range(200):
            obs, *_ = env.step(pol(obs))
    peer = Aloha()  # returns once the worker is set up
    tally = {label: [0, 0.0] for label, _, _ in worlds}
    steps, bare = 0, 0.0
    try:
        for seed in range(episodes):
            for label, env, pol in worlds:
                n, s = timed_episodes(env, pol, range(seed, seed + 1))
                tally[label][0] += n
                tally[label][1] += s
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < chunk_s:
                mujoco.mj_step(m, d, nstep=1000)
                steps += 1000
            bare += time.perf_counter() - t0
            peer.chunk(chunk_s)
    finally:
        peer.close()
    rates = {}
    for label, env, _ in worlds:
        rate = tally[label][0] / tally[label][1]
        rates[label] = (rate, rate * env.control_dt_s)
    return rates, steps / bare, peer.rate()


ALOHA_SNIPPET = r"""
import json, sys, time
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
print(json.dumps({"ready": True}), flush=True)
for request in sys.stdin:  # one timed chunk per line: its length in seconds
    seconds = float(request)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:  # as control.Environment.step, no images
        task.before_step(a, physics)
        physics.step(n_sub)
        task.after_step(physics)
        task.get_reward(physics)
        n += 1
    print(json.dumps({"steps": n, "seconds": time.perf_counter() - t0,
                      "control_hz": 1.0 / DT}), flush=True)
"""


def main() -> int:
    print(f"machine: {machine()}")
    rates, steps, peer = in_turns()
    limit = steps / SUBSTEPS
    for world, (rate, rtf) in rates.items():
        print(f"closed loop {world}: {rate:.0f} ticks/s ({1e6 / rate:.0f} us per tick), "
              f"real-time factor {rtf:.1f}x (target >= 100x)")
        print(line(f"{world} closed-loop ticks/s vs bare mj_step on our model ({SUBSTEPS} "
                   "substeps/tick)", rate, limit, "ticks/s", f"mj_step {steps:.0f}/s"))
        if peer is None:
            print("gym-aloha peer not set up (bash benchmarks/setup_peers.sh)")
        else:
            print(line(f"{world} real-time factor vs gym-aloha physics-only", rtf,
                       peer["steps_per_s"] / peer["control_hz"], "x real time",
                       "gym-aloha insertion"))
        print(line(f"{world} real-time factor vs target", rtf, 100.0, "x",
                   "DESIGN.md target 100x"))
    (r0, _), (r1, _), (rv, _) = rates["v0"], rates["v1"], rates["v1+vision"]
    print(f"cost of v1 (surgical port, layouts, view rule) beside v0: "
          f"{1e6 * (1 / r1 - 1 / r0):+.0f} us per tick ({100 * (r0 / r1 - 1):+.0f} %)")
    print(f"cost of v1's vision step (25 Hz microscope frame, detector, tracker) beside v1: "
          f"{1e6 * (1 / rv - 1 / r1):+.0f} us per tick ({100 * (r1 / rv - 1):+.0f} %)")
    from safety_latency import record_inputs, time_layer

    safety_s = float(np.mean(time_layer(record_inputs(), repeats=2)))
    ceiling_tick_s = SUBSTEPS / steps + safety_s
    print(f"ceiling: {SUBSTEPS} x mj_step {1e6 * SUBSTEPS / steps:.1f} us + safety layer "
          "(both arms, mean) "
          f"{1e6 * safety_s:.1f} us = {1e6 * ceiling_tick_s:.1f} us per tick")
    print(line("ceiling: physics + safety layer alone vs target", CONTROL_DT_S / ceiling_tick_s, 100.0,
               "x real time", "DESIGN.md target 100x"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
