"""Where the closed loop's time goes: wall-clock time per stage of ``env.step``, scripted trials.

Each stage's function is wrapped with a ``perf_counter`` pair (about 0.2 us per call, counted in
the stage), which distorts far less than cProfile does: cProfile charges its hook to every Python
call, so it inflated the Python stages against the C ones (mj_step, the numba kernels) and made
the physics look like a fifth of the tick when it is a third or more.

On v1 (``--version v1``: the surgical plant, whose ten physics steps run with the port model in
one compiled call, timed as the physics) the task's report and, with ``--vision``, the
microscope's vision step are stages of their own.

    .venv/bin/python benchmarks/profile_tick.py [--episodes 3] [--version v1 [--vision]]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, timed_episodes  # noqa: E402

PHYSICS = "physics (mj_step x10 [+ ports])"


def _timed(acc: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[key] = acc.get(key, 0.0) + time.perf_counter() - t0

    return wrapper


class _Substeps:
    """sherlearn.robot.sim.pair's view of the substeps module, with the fused call timed."""

    def __init__(self, substeps: Any, acc: dict[str, float]) -> None:
        self._s = substeps
        fused = substeps.fused_substeps()
        self._fused = None if fused is None else _timed(acc, PHYSICS, fused)

    def fused_substeps(self) -> Any:
        return self._fused

    def __getattr__(self, name: str) -> Any:
        return getattr(self._s, name)


class _Mujoco:
    """sherlearn.robot.sim.pair's view of the mujoco module, with mj_step timed."""

    def __init__(self, mujoco: Any, acc: dict[str, float]) -> None:
        self._m = mujoco
        self.mj_step = _timed(acc, PHYSICS, mujoco.mj_step)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._m, name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--version", choices=("v0", "v1"), default="v0",
                    help="the world: v0 with the scripted surgeon, v1 (the surgical plant) "
                    "with the scripted expert")
    ap.add_argument("--vision", action="store_true",
                    help="v1 with its microscope vision step (closed_loop.py's v1+vision)")
    args = ap.parse_args()
    import mujoco

    import sherlearn.robot.sim.pair as simmod
    from sherlearn.env.factory import make_env
    from sherlearn.params import CONTROL_RATE_HZ
    from sherlearn.teleop.scripted import ScriptedSurgeon

    if args.version == "v1":
        from sherlearn.agents import make_agent, parse_agent

        env = make_env(version="v1", vision=args.vision)
        pol: Any = make_agent(parse_agent("expert"), seed=0, control_dt_s=env.control_dt_s)
    else:
        env = make_env(vision=args.vision)
        pol = ScriptedSurgeon()
    acc: dict[str, float] = {}
    stages = (
        (env.safety, "tick", "safety layer, both arms"),
        (env.sim, "_contacts", "retina/pin contacts + FBG model"),
        (env.sim, "_read_sensors", "retina/pin contacts + FBG model"),
        (env.task, "update", "task bookkeeping + reward"),
        (env.task, "reward", "task bookkeeping + reward"),
        (env.task, "report", "task report"),
        (env, "_observation", "observation + info dicts"),
        (env, "_info", "observation + info dicts"),
    )
    if env.vision is not None:
        stages += ((env.vision, "tick", "vision step (render, detect, track)"),)
    obs, _ = env.reset(seed=100)  # warm-up: compiled kernels loaded, caches filled
    for _ in range(200):
        obs, *_ = env.step(pol(obs))
    for obj, name, key in stages:
        setattr(obj, name, _timed(acc, key, getattr(obj, name)))
    substeps = simmod.substeps
    simmod.mujoco = _Mujoco(mujoco, acc)  # type: ignore[assignment]
    simmod.substeps = _Substeps(substeps, acc)  # type: ignore[assignment]
    try:
        ticks, busy = timed_episodes(env, pol, range(args.episodes))
    finally:
        simmod.mujoco = mujoco
        simmod.substeps = substeps
    # env.reset runs the sensor stages once per episode too: ~1 tick in 2000, left in
    print(f"machine: {machine()}; {args.version}{' + vision' if env.vision else ''}")
    per = busy / ticks * 1e6
    print(f"{ticks} ticks, {per:.0f} us per env.step (wall clock), "
          f"{1e6 / per / CONTROL_RATE_HZ:.1f}x real time at {CONTROL_RATE_HZ} Hz control")
    known = 0.0
    for key in (PHYSICS, *dict.fromkeys(key for *_, key in stages)):
        us = acc.get(key, 0.0) / ticks * 1e6
        known += us
        print(f"  {key:34s} {us:6.1f} us  {100 * us / per:5.1f} %")
    rest = per - known
    print(f"  {'env.step glue (checks, loop, dicts)':34s} {rest:6.1f} us  {100 * rest / per:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
