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

Each rate is printed twice: by the wall clock, and by the CPU time of the process that runs it
(``time.process_time``, all its threads: the vision step's renderer draws on threads of its own;
gym-aloha's worker reports its own). On a shared machine (2 cores, tests running beside) the wall
clock also counts the time the scheduler gives to other processes, which lands on whichever world
happens to run then; the CPU time does not, so its ratios are the steadier (cache and memory
contention still count in both).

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
from _common import line, machine  # noqa: E402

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
        self.steps, self.seconds, self.cpu_seconds, self.control_hz = 0, 0.0, 0.0, float("nan")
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
        self.cpu_seconds += out["cpu_seconds"]
        self.control_hz = out["control_hz"]

    def rate(self) -> dict[str, float] | None:
        if not self.seconds:
            return None
        return {"steps_per_s": self.steps / self.seconds,
                "steps_per_cpu_s": self.steps / self.cpu_seconds, "control_hz": self.control_hz}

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


def timed_episodes(env: Any, policy: Any, seeds: range) -> tuple[int, float, float]:
    """_common.timed_episodes with both clocks: (ticks, wall seconds, process CPU seconds
    inside env.step); the policy's own time is left out."""
    reset = getattr(policy, "reset", None)
    before = getattr(policy, "before_step", None)
    ticks, wall, cpu = 0, 0.0, 0.0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        if callable(reset):
            reset()
        while True:
            if callable(before):
                before(env)
            act = policy(obs)
            c0 = time.process_time()  # the wall clock inside, as _common.timed_episodes
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = env.step(act)
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            ticks += 1
            if term or trunc:
                break
    return ticks, wall, cpu


def in_turns(episodes: int = 3, chunk_s: float = 1.0
             ) -> tuple[dict[str, tuple[float, float]], tuple[float, float],
                        dict[str, float] | None]:
    """({world: (closed-loop ticks/s by the wall clock, by CPU time)}, bare mj_step steps/s by
    each clock, gym-aloha's rates), timed in turns: one episode of each world, ``chunk_s`` of bare ``mj_step``,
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
    tally = {label: [0.0, 0.0, 0.0] for label, _, _ in worlds}
    steps, bare, bare_cpu = 0, 0.0, 0.0
    try:
        for seed in range(episodes):
            for label, env, pol in worlds:
                for k, x in enumerate(timed_episodes(env, pol, range(seed, seed + 1))):
                    tally[label][k] += x
            t0, c0 = time.perf_counter(), time.process_time()
            while time.perf_counter() - t0 < chunk_s:
                mujoco.mj_step(m, d, nstep=1000)
                steps += 1000
            bare_cpu += time.process_time() - c0
            bare += time.perf_counter() - t0
            peer.chunk(chunk_s)
    finally:
        peer.close()
    print("ticks timed: " + ", ".join(f"{label} {n:.0f} in {wall:.2f} s"
                                      for label, (n, wall, _) in tally.items()))
    rates = {label: (n / wall, n / cpu) for label, (n, wall, cpu) in tally.items()}
    return rates, (steps / bare, steps / bare_cpu), peer.rate()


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
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:  # as control.Environment.step, no images
        task.before_step(a, physics)
        physics.step(n_sub)
        task.after_step(physics)
        task.get_reward(physics)
        n += 1
    print(json.dumps({"steps": n, "seconds": time.perf_counter() - t0,
                      "cpu_seconds": time.process_time() - c0, "control_hz": 1.0 / DT}),
          flush=True)
"""


def main() -> int:
    print(f"machine: {machine()}")
    rates, (steps, steps_cpu), peer = in_turns()
    dt = CONTROL_DT_S
    for world, (rate, rate_cpu) in rates.items():
        print(f"closed loop {world}: {rate:.0f} ticks/s ({1e6 / rate:.0f} us per tick), "
              f"real-time factor {rate * dt:.1f}x (target >= 100x); by CPU time "
              f"{1e6 / rate_cpu:.0f} us per tick, {rate_cpu * dt:.1f}x")
        print(line(f"{world} closed-loop ticks/s vs bare mj_step on our model ({SUBSTEPS} "
                   "substeps/tick)", rate, steps / SUBSTEPS, "ticks/s", f"mj_step {steps:.0f}/s"))
        if peer is None:
            print("gym-aloha peer not set up (bash benchmarks/setup_peers.sh)")
        else:
            hz = peer["control_hz"]
            print(line(f"{world} real-time factor vs gym-aloha physics-only", rate * dt,
                       peer["steps_per_s"] / hz, "x real time", "gym-aloha insertion"))
            print(line(f"{world} real-time factor vs gym-aloha physics-only, by CPU time",
                       rate_cpu * dt, peer["steps_per_cpu_s"] / hz, "x real time per CPU s",
                       "gym-aloha insertion"))
        print(line(f"{world} real-time factor vs target", rate * dt, 100.0, "x",
                   "DESIGN.md target 100x"))
    (r0, c0), (r1, c1), (rv, cv) = rates["v0"], rates["v1"], rates["v1+vision"]
    print(f"cost of v1 (surgical port, layouts, view rule) beside v0: "
          f"{1e6 * (1 / r1 - 1 / r0):+.0f} us per tick ({100 * (r0 / r1 - 1):+.0f} %); by CPU "
          f"time {1e6 * (1 / c1 - 1 / c0):+.0f} us ({100 * (c0 / c1 - 1):+.0f} %)")
    print(f"cost of v1's vision step (25 Hz microscope frame, detector, tracker) beside v1: "
          f"{1e6 * (1 / rv - 1 / r1):+.0f} us per tick ({100 * (r1 / rv - 1):+.0f} %); by CPU "
          f"time {1e6 * (1 / cv - 1 / c1):+.0f} us ({100 * (c1 / cv - 1):+.0f} %)")
    print(f"bare mj_step: {steps:.0f}/s by the wall clock, {steps_cpu:.0f}/s by CPU time")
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
