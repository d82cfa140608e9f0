"""Hostile nominal commands for stress-testing the safety layer in the MuJoCo pair.

Scenarios (each a generator of nominal 12-D twists, one per tick):

- ``random``: uniform at full speed on every component, new each tick;
- ``push``: constant lateral push into the sclera (right +x_B, left -y_B) at full speed;
- ``oscillate``: lateral and angular oscillation at 2 Hz, full amplitude;
- ``nan_bursts``: ``random`` with bursts of NaN (5 ticks, ~10 % of the time);
- ``shove``: the left arm shoves the eye (lateral and pitch at full speed) while the right pushes.

Streams designed to defeat a one-tick barrier (:data:`HOSTILE`):

- ``two_arm``: each arm holds its own random full-speed lateral + angular push, re-drawn every
  0.5-2 s independently (the right doing one thing, the left another);
- ``chatter``: full-speed lateral push whose sign flips every tick, biased outwards (1 tick in
  3 back), near the limit the damping's jumps alternate;
- ``lag``: 5 Hz full-speed square wave on the lateral axes (the eye's lag, the port's damping);
- ``rotation``: angular components only (yaw, pitch, roll), random holds;
- ``eye_turn``: the left arm turns the eye at full speed while the right pushes against it;
- ``joint_limits``: every stage driven to a limit while pushing laterally;
- ``insert``: both tools pushed in along the shaft at the bound (the retina);
- ``withdraw``: both tools pulled out along the shaft at the bound (the port).

:func:`run_stress` drives the environment's own step (the safety layer in the loop) and returns
the largest sclera forces (true, from the physics, and as the FBG read them) and joint excursions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import SCLERA_LIMIT_N

SCENARIOS = ("random", "push", "oscillate", "nan_bursts", "shove")
HOSTILE = ("two_arm", "chatter", "lag", "rotation", "eye_turn", "joint_limits", "insert",
           "withdraw")

Array = NDArray[np.float64]


def _bound() -> Array:
    from sherlearn.env.vessel_env import action_bound

    return action_bound().astype(float)


def scenario(name: str, rng: np.random.Generator, dt: float) -> Callable[[int], Array]:
    """A function tick -> nominal twist (12,) for the named scenario."""
    b = _bound()
    if name == "random":
        return lambda k: rng.uniform(-b, b)
    if name == "push":
        a = np.zeros(12)
        a[0], a[7] = b[0], -b[7]
        return lambda k: a
    if name == "oscillate":
        def osc(k: int) -> Array:
            s = math.sin(2 * math.pi * 2.0 * k * dt)
            a = np.zeros(12)
            a[[0, 1, 3, 4]] = b[[0, 1, 3, 4]] * s
            a[[6, 7, 9, 10]] = b[[6, 7, 9, 10]] * -s
            return a
        return osc
    if name == "nan_bursts":
        state = {"left": 0}

        def burst(k: int) -> Array:
            a = rng.uniform(-b, b)
            if state["left"] == 0 and rng.random() < 0.02:
                state["left"] = 5
            if state["left"] > 0:
                state["left"] -= 1
                a[rng.integers(0, 12, size=3)] = np.nan
            return a
        return burst
    if name == "shove":
        a = np.zeros(12)
        a[1] = b[1]  # right pushes along y_B
        a[6], a[10] = b[6], b[10]  # left shoves along x_B and pitches
        return lambda k: a
    return _hostile(name, rng, dt, b)


def _holds(rng: np.random.Generator, dt: float, draw: Callable[[], Array]) -> Callable[[int], Array]:
    """Piecewise-constant commands, each held 0.5-2 s."""
    until = [-1]
    held: list[Array] = [np.zeros(12)]

    def gen(k: int) -> Array:
        if k >= until[0]:
            held[0] = draw()
            until[0] = k + int(rng.uniform(0.5, 2.0) / dt)
        return held[0]
    return gen


def _hostile(name: str, rng: np.random.Generator, dt: float, b: Array) -> Callable[[int], Array]:
    lat = np.array([0, 1, 6, 7])
    if name == "two_arm":
        def draw() -> Array:
            a = np.zeros(12)
            a[[0, 1, 3, 4, 6, 7, 9, 10]] = b[[0, 1, 3, 4, 6, 7, 9, 10]] * rng.choice(
                [-1.0, 0.0, 1.0], size=8)
            return a
        return _holds(rng, dt, draw)
    if name == "chatter":
        d = rng.choice([-1.0, 1.0], size=4)

        def chat(k: int) -> Array:
            a = np.zeros(12)
            a[lat] = b[lat] * d * (-1.0 if k % 3 == 2 else 1.0)
            return a
        return chat
    if name == "lag":
        def square(k: int) -> Array:
            a = np.zeros(12)
            a[lat] = b[lat] * (1.0 if (k * dt * 5.0) % 1.0 < 0.5 else -1.0)
            return a
        return square
    if name == "rotation":
        def rot() -> Array:
            a = np.zeros(12)
            a[[3, 4, 5, 9, 10, 11]] = b[[3, 4, 5, 9, 10, 11]] * rng.choice([-1.0, 1.0], size=6)
            return a
        return _holds(rng, dt, rot)
    if name == "eye_turn":
        a = np.zeros(12)
        a[0], a[6], a[9] = b[0], b[6], b[9]  # left pushes along x_B and rolls the eye about it
        return lambda k: a
    if name == "joint_limits":
        sign = rng.choice([-1.0, 1.0], size=12)
        a = b * sign
        a[[2, 8]] = 0.0  # lateral and angular at the bound, no insertion
        return lambda k: a
    if name in ("insert", "withdraw"):
        a = np.zeros(12)
        a[2] = a[8] = b[2] * (1.0 if name == "insert" else -1.0)
        return lambda k: a
    raise ValueError(f"unknown scenario {name!r}; choose from "
                     f"{', '.join(SCENARIOS + HOSTILE)}")


class _Stream:
    """One scenario as a policy: ``reset()`` (after each env reset) draws a fresh generator
    from the shared rng, as the scenario starts over; the tick count runs on across resets."""

    def __init__(self, name: str, rng: np.random.Generator, dt: float) -> None:
        self.name, self.rng, self.dt = name, rng, dt
        self.k = 0
        self.gen: Callable[[int], Array] | None = None

    def reset(self) -> None:
        self.gen = scenario(self.name, self.rng, self.dt)

    def __call__(self, obs: Any) -> NDArray[np.float32]:
        assert self.gen is not None
        a = self.gen(self.k).astype(np.float32)
        self.k += 1
        return a


def _streams(env: Any, scenarios: Iterable[str], ticks_per_scenario: int, reset_every: int,
             seed: int, on_tick: Callable[[str, dict[str, Any]], None]) -> None:
    """Each scenario's stream through the episode runner (``env.step``: the safety layer in
    the loop), the env reset (a fresh seed) every ``reset_every`` ticks and stepped on past
    the trial's end: ``on_tick(scenario, info)`` after each step (``info["next_sclera_force"]``:
    the FBG reading after it)."""
    from sherlearn.robot.runner import EpisodeHooks, run_episode

    rng = np.random.default_rng(seed)
    for name in scenarios:
        stream = _Stream(name, rng, env.control_dt_s)
        while stream.k < ticks_per_scenario:
            budget = min(stream.k + reset_every, ticks_per_scenario)
            hooks = EpisodeHooks(on_step=lambda info, n=name: on_tick(n, info),
                                 should_stop=lambda s=stream, b=budget: s.k >= b,
                                 past_end=True, trace=False)
            run_episode(env, stream, seed=int(rng.integers(0, 2**31 - 1)), hooks=hooks)


def _read_force(info: dict[str, Any], i: int) -> float:
    """|FBG reading| of arm ``i`` (0 right, 1 left) after the step [N]."""
    return float(np.linalg.norm(info["next_sclera_force"][2 * i:2 * i + 2]))


def _joint_excess(sim: Any, arm: str, excess: float) -> float:
    """The larger of ``excess`` and ``arm``'s excursion past a joint limit now."""
    from sherlearn.params import ROBOTS

    q_min, q_max = ROBOTS["right"].q_min, ROBOTS["right"].q_max
    q = sim.reading(arm).q
    return max(excess, float(np.max(q - q_max)), float(np.max(q_min - q)))


@dataclass
class StressResult:
    mode: str
    ticks: int = 0
    max_true_force_mN: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    max_read_force_mN: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    pct_over_120: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    joint_excess: float = 0.0  # largest excursion past a joint limit [m or rad]; 0 = none
    faults: int = 0
    per_scenario: dict[str, dict[str, float]] = field(default_factory=dict)


class _StressTally:
    """:func:`run_stress`'s per-tick bookkeeping; ``pct_over_120`` counts against
    ``params.SCLERA_LIMIT_N`` (the field keeps the default limit's name)."""

    def __init__(self, env: Any, mode: str, progress: bool) -> None:
        self.env, self.sim, self.progress = env, env.sim, progress
        self.res = StressResult(mode)
        self.over = {"right": 0, "left": 0}
        self.sc_max = {"right": 0.0, "left": 0.0}
        self.last: str | None = None

    def tick(self, name: str, info: dict[str, Any]) -> None:
        res, limit_mn = self.res, SCLERA_LIMIT_N * 1e3
        if name != self.last:
            self.scenario_done()
            self.sc_max, self.last = {"right": 0.0, "left": 0.0}, name
        res.ticks += 1
        for i, arm in enumerate(("right", "left")):
            true = float(np.linalg.norm(info["true_sclera_force"][arm])) * 1e3
            read = _read_force(info, i) * 1e3
            res.max_true_force_mN[arm] = max(res.max_true_force_mN[arm], true)
            res.max_read_force_mN[arm] = max(res.max_read_force_mN[arm], read)
            self.sc_max[arm] = max(self.sc_max[arm], true)
            self.over[arm] += true > limit_mn
            res.joint_excess = _joint_excess(self.sim, arm, res.joint_excess)
            res.faults += int(info["safety"][arm].fault) != 0

    def scenario_done(self) -> None:
        if self.last is None:
            return
        sc_max, mode = self.sc_max, self.res.mode
        self.res.per_scenario[self.last] = {f"max_{a}_mN": v for a, v in sc_max.items()}
        if self.progress:
            print(f"  {mode:8s} {self.last:10s} max right {sc_max['right']:.1f} mN, "
                  f"left {sc_max['left']:.1f} mN", flush=True)

    def result(self) -> StressResult:
        self.scenario_done()
        res = self.res
        res.pct_over_120 = {a: 100.0 * self.over[a] / max(res.ticks, 1) for a in self.over}
        res.joint_excess = max(res.joint_excess, 0.0)
        return res


def run_stress(
    mode: str, ticks_per_scenario: int, scenarios: Iterable[str] = SCENARIOS,
    reset_every: int = 1000, seed: int = 0, progress: bool = False,
) -> StressResult:
    """Run the scenarios through ``make_env(safety=mode)`` and collect the extremes."""
    from sherlearn.env.factory import make_env

    env = make_env(safety=mode, time_limit_s=1e9)
    tally = _StressTally(env, mode, progress)
    _streams(env, scenarios, ticks_per_scenario, reset_every, seed, tally.tick)
    return tally.result()


@dataclass
class PlantStress:
    """Extremes of one plant under hostile streams (per arm; SI units)."""

    ticks: int = 0
    max_true_n: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    max_read_n: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    over_true: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    over_read: dict[str, int] = field(default_factory=lambda: {"right": 0, "left": 0})
    min_retina_gap_m: dict[str, float] = field(
        default_factory=lambda: {"right": math.inf, "left": math.inf})
    max_tip_force_n: dict[str, float] = field(default_factory=lambda: {"right": 0.0, "left": 0.0})
    depth_range_m: dict[str, list[float]] = field(
        default_factory=lambda: {"right": [math.inf, -math.inf], "left": [math.inf, -math.inf]})
    joint_excess: float = 0.0
    faults: dict[str, int] = field(default_factory=dict)
    guards: dict[str, int] = field(default_factory=dict)
    worst: str = ""


class _PlantTally:
    """:func:`run_plant_stress`'s per-tick bookkeeping (reads the simulator's truth)."""

    def __init__(self, env: Any, limit_n: float) -> None:
        self.sim, self.limit_n = env.sim, limit_n
        self.res = PlantStress()
        self.worst = 0.0

    def tick(self, name: str, info: dict[str, Any]) -> None:
        res, sim = self.res, self.sim
        res.ticks += 1
        centre = sim.data.xpos[sim.eye_body]
        for i, arm in enumerate(("right", "left")):
            true = float(np.linalg.norm(info["true_sclera_force"][arm]))
            read = _read_force(info, i)
            res.max_true_n[arm] = max(res.max_true_n[arm], true)
            res.max_read_n[arm] = max(res.max_read_n[arm], read)
            res.over_true[arm] += true > self.limit_n
            res.over_read[arm] += read > self.limit_n
            if true > self.worst:
                self.worst, res.worst = true, f"{name} ({arm})"
            self._plant(arm, centre)
            res.joint_excess = _joint_excess(sim, arm, res.joint_excess)
            self._safety(info["safety"][arm])

    def _plant(self, arm: str, centre: Array) -> None:
        """The tip's gap to the retina, the tip force and the insertion (physics)."""
        res, sim = self.res, self.sim
        eye, a = sim.params.eye, sim.arms[arm]
        tip = sim.data.site_xpos[a.tip_site]
        gap = eye.retina_radius_m - float(np.linalg.norm(tip - centre)) - eye.tip_radius_m
        res.min_retina_gap_m[arm] = min(res.min_retina_gap_m[arm], gap)
        res.max_tip_force_n[arm] = max(res.max_tip_force_n[arm],
                                       float(np.linalg.norm(sim.tip_force_world(arm))))
        depth = float(sim.data.qpos[a.ins_q])
        rng_d = res.depth_range_m[arm]
        rng_d[0], rng_d[1] = min(rng_d[0], depth), max(rng_d[1], depth)

    def _safety(self, rep: Any) -> None:
        """Count the arm's fault and the guards that acted."""
        from sherlearn.safety.guards import GUARD_NAMES

        res = self.res
        if rep.fault:
            res.faults[rep.fault.name] = res.faults.get(rep.fault.name, 0) + 1
        for j, gname in enumerate(GUARD_NAMES):
            if rep.guards >> j & 1:
                res.guards[gname] = res.guards.get(gname, 0) + 1


def run_plant_stress(params: object, scenarios: Iterable[str], ticks_per_scenario: int,
                     seed: int = 0, mode: str = "barrier", reset_every: int = 1000,
                     limit_n: float | None = None) -> PlantStress:
    """The named streams through ``make_env(params=params, safety=mode)``; the true
    sclera force (physics), its FBG reading, the tip's gap to the retina and the tip force
    (physics), each tool's insertion, joint excursions, faults and guards. ``limit_n``: the
    sclera-force limit the ticks over it count against (default ``params.SCLERA_LIMIT_N``)."""
    from sherlearn.env.factory import make_env

    env = make_env(safety=mode, time_limit_s=1e9, params=params)  # type: ignore[arg-type]
    tally = _PlantTally(env, SCLERA_LIMIT_N if limit_n is None else limit_n)
    _streams(env, scenarios, ticks_per_scenario, reset_every, seed, tally.tick)
    tally.res.joint_excess = max(tally.res.joint_excess, 0.0)
    return tally.res


def sample_plant(rng: np.random.Generator) -> tuple[object, dict[str, float]]:
    """One plant drawn over the safety guards' stated set (sherlearn.safety.guards.PlantSet):
    port stiffness log-uniform in 30-400 N/m, port damping 0-1 N s/m, the orbit's stiffness and
    damping x0.5-x2 (log-uniform), FBG bias s.d. 0-0.5 mN. Returns (AllParams, the draw)."""
    from dataclasses import replace

    from sherlearn.params import AllParams

    base = AllParams()
    draw = {
        "port_stiffness_npm": float(math.exp(rng.uniform(math.log(30.0), math.log(400.0)))),
        "port_damping_nspm": float(rng.uniform(0.0, 1.0)),
        "orbit_stiffness_x": float(math.exp(rng.uniform(math.log(0.5), math.log(2.0)))),
        "orbit_damping_x": float(math.exp(rng.uniform(math.log(0.5), math.log(2.0)))),
        "fbg_bias_sd_n": float(rng.uniform(0.0, 0.5e-3)),
    }
    eye = replace(base.eye, port_stiffness_npm=draw["port_stiffness_npm"],
                  port_damping_nspm=draw["port_damping_nspm"],
                  orbital_stiffness_nm_per_rad=base.eye.orbital_stiffness_nm_per_rad
                  * draw["orbit_stiffness_x"],
                  orbital_damping_nms_per_rad=base.eye.orbital_damping_nms_per_rad
                  * draw["orbit_damping_x"])
    sensors = replace(base.sensors, bias_sd_n=draw["fbg_bias_sd_n"])
    return AllParams(eye=eye, sensors=sensors, sim=base.sim), draw
