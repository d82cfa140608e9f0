"""Hostile nominal commands for stress-testing the safety layer in the MuJoCo pair.

Scenarios (each a generator of nominal 12-D twists, one per tick):

- ``random``: uniform at full speed on every component, new each tick;
- ``push``: constant lateral push into the sclera (right +x_B, left -y_B) at full speed;
- ``oscillate``: lateral and angular oscillation at 2 Hz, full amplitude;
- ``nan_bursts``: ``random`` with bursts of NaN (5 ticks, ~10 % of the time);
- ``shove``: the left arm shoves the eye (lateral and pitch at full speed) while the right pushes.

:func:`run_stress` drives the environment's own step (the safety layer in the loop) and returns
the largest sclera forces (true, from the physics, and as the FBG read them) and joint excursions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

SCENARIOS = ("random", "push", "oscillate", "nan_bursts", "shove")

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
    raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")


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


def run_stress(
    mode: str, ticks_per_scenario: int, scenarios: Iterable[str] = SCENARIOS,
    reset_every: int = 1000, seed: int = 0, progress: bool = False,
) -> StressResult:
    """Run the scenarios through ``VesselFollowingEnv(safety=mode)`` and collect the extremes."""
    from sherlearn.env.vessel_env import VesselFollowingEnv
    from sherlearn.params import ROBOTS

    env = VesselFollowingEnv(safety=mode, time_limit_s=1e9)
    res = StressResult(mode)
    over = {"right": 0, "left": 0}
    q_min, q_max = ROBOTS["right"].q_min, ROBOTS["right"].q_max
    rng = np.random.default_rng(seed)
    for name in scenarios:
        sc_max = {"right": 0.0, "left": 0.0}
        gen = None
        for k in range(ticks_per_scenario):
            if k % reset_every == 0:
                env.reset(seed=int(rng.integers(0, 2**31 - 1)))
                gen = scenario(name, rng, env.params.sim.control_dt_s)
            assert gen is not None
            obs, _, _, _, info = env.step(gen(k).astype(np.float32))
            rep = info["safety"]
            res.ticks += 1
            for i, arm in enumerate(("right", "left")):
                true = float(np.linalg.norm(info["true_sclera_force"][arm])) * 1e3
                read = float(np.linalg.norm(obs["observation.sclera_force"][2 * i:2 * i + 2])) * 1e3
                res.max_true_force_mN[arm] = max(res.max_true_force_mN[arm], true)
                res.max_read_force_mN[arm] = max(res.max_read_force_mN[arm], read)
                sc_max[arm] = max(sc_max[arm], true)
                over[arm] += true > 120.0
                q = env.sim.reading(arm).q
                res.joint_excess = max(res.joint_excess, float(np.max(q - q_max)),
                                       float(np.max(q_min - q)))
                res.faults += int(rep[arm].fault) != 0
        res.per_scenario[name] = {f"max_{a}_mN": v for a, v in sc_max.items()}
        if progress:
            print(f"  {mode:8s} {name:10s} max right {sc_max['right']:.1f} mN, "
                  f"left {sc_max['left']:.1f} mN", flush=True)
    res.pct_over_120 = {a: 100.0 * over[a] / max(res.ticks, 1) for a in over}
    res.joint_excess = max(res.joint_excess, 0.0)
    return res
