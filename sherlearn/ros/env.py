"""A gymnasium-style episode over any :class:`~sherlearn.robot.RobotBackend` (the ROS pair).

:class:`BackendEnv` has the parts of ``VesselFollowingEnv`` that ``sherlearn.rollout.run_episode``
and the record / eval commands use (``reset``, ``step``, ``info``, ``handle_wrench``, ``pedal``,
``close``), so they run unchanged on ``--robot ros``::

    policy(obs) -> nominal (12,) -> ControlLoop.tick: SafetyLayer -> SafeCommand -> backend.apply
                                                       backend.observe -> obs, info

The task part of the observation (the right arm's target, pin flag, progress) and the trial's
outcome come from the backend's ``task`` (the stand-in publishes them on ``/sherlearn/task``). On
a real pair without such a source they are NaN / False, and ``true_sclera_force`` falls back to
the FBG reading. Any error inside a step publishes zero velocity before it propagates.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, InvalidActionError
from sherlearn.params import ARMS, AllParams, SimParams
from sherlearn.robot import ControlLoop, PairObservation, RobotBackend, observation_dict
from sherlearn.safety import SafetyLayer, SafetyMode

F32 = np.float32


class BackendEnv:
    """Episodes of the vessel-following trial on a robot backend, safety layer in the loop.

    Args:
        backend: a RobotBackend; ``reset_episode(seed)``, ``task`` and ``stop()`` are used
            when it has them (RosPair does).
        safety: ``"barrier"`` (default), ``"paper"`` or ``"off"``.
        time_limit_s: episode length before truncation.
    """

    def __init__(self, backend: RobotBackend, safety: str | SafetyMode = "barrier",
                 time_limit_s: float = 60.0) -> None:
        self.backend = backend
        self.safety_mode = SafetyMode.parse(safety)
        self.safety = SafetyLayer(self.safety_mode, backend.control_dt_s)
        self.max_steps = int(round(time_limit_s / backend.control_dt_s))
        # the rates, as VesselFollowingEnv exposes them (record and eval read params.sim)
        self.params = AllParams(sim=SimParams(physics_dt_s=backend.control_dt_s / 10,
                                              control_dt_s=backend.control_dt_s,
                                              episode_time_s=time_limit_s))
        self.render_mode = None
        self.handle_wrench = np.zeros(12, dtype=F32)
        self.pedal = np.zeros(2, dtype=F32)
        self.loop: ControlLoop | None = None
        self._steps = 0
        self._episode = 0
        self._t_start = 0.0

    @property
    def task(self) -> dict[str, Any]:
        return getattr(self.backend, "task", None) or {}

    @property
    def task_text(self) -> str:
        return str(self.task.get("task", "follow the vessels"))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        self._episode += 1
        reset_episode = getattr(self.backend, "reset_episode", None)
        if callable(reset_episode):
            reset_episode(seed=seed)
        if self.loop is None:
            self.loop = ControlLoop(self.backend, self.safety)
        obs = self.loop.reset()
        self._t_start = obs.time_s
        self._steps = 0
        return self._observation(obs), self._info(None)

    def step(self, action: NDArray[np.floating]
             ) -> tuple[dict[str, NDArray[np.float32]], float, bool, bool, dict[str, Any]]:
        arr = np.asarray(action)
        if arr.shape != (12,) or not np.issubdtype(arr.dtype, np.number):
            self._stop()
            raise InvalidActionError(
                f"action must be 12 numbers: right (vx, vy, vz, wx, wy, wz) then left, in m/s "
                f"and rad/s; got shape {arr.shape} dtype {arr.dtype}")
        assert self.loop is not None, "call reset() first"
        try:
            obs, report = self.loop.tick(arr.astype(float))
        except BaseException:
            self._stop()
            raise
        self._steps += 1
        task = self.task
        terminated = bool(task.get("returned") or task.get("left_eye"))
        truncated = self._steps >= self.max_steps and not terminated
        return self._observation(obs), 0.0, terminated, truncated, self._info(report, obs)

    def _stop(self) -> None:
        stop = getattr(self.backend, "stop", None)
        if callable(stop):
            stop()

    def render(self) -> None:
        raise ConfigError("no camera on the ROS backend: record and eval without --video")

    def close(self) -> None:
        self.backend.close()

    # ------------------------------------------------------------------ helpers
    def _observation(self, obs: PairObservation) -> dict[str, NDArray[np.float32]]:
        task = self.task
        target = np.asarray(task.get("target_rel_m", [math.nan] * 3), dtype=float)
        return observation_dict(obs, target, float(task.get("is_pin", math.nan)),
                                float(task.get("progress", math.nan)), self.handle_wrench,
                                self.pedal)

    def _info(self, report: Any, obs: PairObservation | None = None) -> dict[str, Any]:
        task = self.task
        truth = task.get("true_sclera_force")
        if truth is not None:
            true_f = {"right": np.asarray(truth[:2], float), "left": np.asarray(truth[2:], float)}
        elif obs is not None:
            true_f = {a: np.asarray(obs.arms[a].sclera_force, float) for a in ARMS}
        else:
            true_f = {a: np.zeros(2) for a in ARMS}
        info: dict[str, Any] = {
            "task": self.task_text,
            "vessel_order": tuple(task.get("order", ())),
            "pins_touched": tuple(task.get("pins_touched", ())),
            "retina_contacts": int(task.get("retina_contacts", 0)),
            "success": bool(task.get("success", False)),
            "time_s": float(task.get("time_s", obs.time_s - self._t_start if obs is not None
                                     else 0.0)),
            "true_sclera_force": true_f,
            "tip_force_norm": float(task.get("tip_force_norm", math.nan)),
            "events": {},
        }
        if task.get("tracking_error_m") is not None:
            info["tracking_error_m"] = float(task["tracking_error_m"])
        if report is not None:
            info["safety"] = report
        return info
