"""The real-log condition in simulation: one hand, cooperative, no force control.

    SingleHandOperator (right handle; left arm held) -> safety ``off`` (joint limits only)
      -> the simulated pair on the surgical plant -> the right FBG reading's norm and the
         insertion depth, every control tick -> a :class:`~sherlearn.calibration.stats.Trace`

The trace is the *measured* force (the FBG model: bias, noise, 200 Hz updates), as the real
logs hold the tool's own reading. Each trial runs for its operator's ``duration_s`` (the
protocol, not the task, ends it: the vessel task's waypoints play no part here).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sherlearn.calibration.stats import Trace
from sherlearn.features import state_index
from sherlearn.params import AllParams

PLANTS = ("surgical", "v0")
SAFETY = "off"
_DEPTH = state_index("right_insertion_depth")


def plant_params(plant: str = "surgical") -> AllParams:
    """``surgical``: :meth:`AllParams.surgical` (issue 15's port and orbit); ``v0``:
    :class:`AllParams` as it was."""
    return AllParams.surgical() if plant == "surgical" else AllParams()


def plant_name(plant: str = "surgical") -> str:
    return plant


def make_reallog_env(plant: str = "surgical", time_limit_s: float = 30.0) -> Any:
    from sherlearn.env.factory import make_env

    return make_env(params=plant_params(plant), safety=SAFETY, time_limit_s=time_limit_s)


def run_trial(env: Any, op: Any, seed: int) -> Trace:
    """One trial of ``op`` (already reset) on ``env`` for ``op.duration_s``."""
    obs, _ = env.reset(seed=seed)
    n = int(round(op.duration_s / env.control_dt_s))
    t = np.empty(n)
    f = np.empty(n)
    d = np.empty(n)
    for k in range(n):
        op.before_step(env)
        obs, _, _, _, _ = env.step(op(obs))
        sf = obs["observation.sclera_force"]
        t[k] = (k + 1) * env.control_dt_s
        f[k] = float(np.hypot(sf[0], sf[1]))
        d[k] = float(obs["observation.state"][_DEPTH])
    return Trace(t, f, d, label=f"sim seed {seed}")


def run_trials(trials: int, seed: int = 0, plant: str = "surgical",
               progress: Callable[[int], None] | None = None,
               profile: Any = None) -> list[Trace]:
    """``trials`` trials of one simulated surgeon (its skill from ``seed``, trial k's noise from
    ``(seed, k)``); ``progress(k)`` after each."""
    from sherlearn.teleop.operators.single_hand import SingleHandOperator

    env = make_reallog_env(plant)
    try:
        op = SingleHandOperator(profile, seed=seed, control_dt_s=env.control_dt_s)
        out = []
        for k in range(trials):
            if k:
                op.reset()
            out.append(run_trial(env, op, seed * 1000 + k))
            if progress is not None:
                progress(k + 1)
        return out
    finally:
        env.close()
