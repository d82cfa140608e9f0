"""Where the closed loop's time goes: wall-clock time per stage of ``env.step``, scripted trials.

Each stage's function is wrapped with a ``perf_counter`` pair (about 0.2 us per call, counted in
the stage), which distorts far less than cProfile does: cProfile charges its hook to every Python
call, so it inflated the Python stages against the C ones (mj_step, the numba kernels) and made
the physics look like a fifth of the tick when it is a third or more.

    .venv/bin/python benchmarks/profile_tick.py [--episodes 3]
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


def _timed(acc: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[key] = acc.get(key, 0.0) + time.perf_counter() - t0

    return wrapper


class _Mujoco:
    """sherlearn.robot.sim.pair's view of the mujoco module, with mj_step timed."""

    def __init__(self, mujoco: Any, acc: dict[str, float]) -> None:
        self._m = mujoco
        self.mj_step = _timed(acc, "physics (mj_step x10)", mujoco.mj_step)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._m, name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    args = ap.parse_args()
    import mujoco

    import sherlearn.robot.sim.pair as simmod
    from sherlearn.env.factory import make_env
    from sherlearn.params import CONTROL_RATE_HZ
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env()
    pol = ScriptedSurgeon()
    acc: dict[str, float] = {}
    stages = (
        (env.safety, "tick", "safety layer, both arms"),
        (env.sim, "_contacts", "retina/pin contacts + FBG model"),
        (env.sim, "_read_sensors", "retina/pin contacts + FBG model"),
        (env.task, "update", "task bookkeeping + reward"),
        (env.task, "reward", "task bookkeeping + reward"),
        (env, "_observation", "observation + info dicts"),
        (env, "_info", "observation + info dicts"),
    )
    obs, _ = env.reset(seed=100)  # warm-up: compiled kernels loaded, caches filled
    for _ in range(200):
        obs, *_ = env.step(pol(obs))
    for obj, name, key in stages:
        setattr(obj, name, _timed(acc, key, getattr(obj, name)))
    simmod.mujoco = _Mujoco(mujoco, acc)  # type: ignore[assignment]
    try:
        ticks, busy = timed_episodes(env, pol, range(args.episodes))
    finally:
        simmod.mujoco = mujoco
    # env.reset runs the sensor stages once per episode too: ~1 tick in 2000, left in
    print(f"machine: {machine()}")
    per = busy / ticks * 1e6
    print(f"{ticks} ticks, {per:.0f} us per env.step (wall clock), "
          f"{1e6 / per / CONTROL_RATE_HZ:.1f}x real time at {CONTROL_RATE_HZ} Hz control")
    known = 0.0
    for key in ("physics (mj_step x10)", *dict.fromkeys(key for *_, key in stages)):
        us = acc.get(key, 0.0) / ticks * 1e6
        known += us
        print(f"  {key:34s} {us:6.1f} us  {100 * us / per:5.1f} %")
    rest = per - known
    print(f"  {'env.step glue (checks, loop, dicts)':34s} {rest:6.1f} us  {100 * rest / per:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
