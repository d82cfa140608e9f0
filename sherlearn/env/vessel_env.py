"""The vessel-following trial as a gymnasium environment, over any robot backend.

One class for the simulated pair and the real one: the backend (:mod:`sherlearn.robot`) gives
readings and takes safe commands, a :class:`~sherlearn.env.task.TaskSource` gives the trial's
target and outcome. ``sherlearn/VesselFollowing-v0`` is this class over the MuJoCo pair
(:func:`sherlearn.env.factory.make_env`).

Action: the 12-D nominal body twist (right vx..wz, then left), m/s and rad/s, *before* the safety
layer. Every action goes through :class:`sherlearn.safety.SafetyLayer` inside :meth:`step`
(:class:`~sherlearn.robot.ControlLoop`); its report is in ``info["safety"]``. Any error inside a
step stops the robot (``backend.stop()``) before it propagates.

Observation: a dict of float32 vectors, the ``observation.*`` keys of
:mod:`sherlearn.features` (``observation.state``, ``observation.sclera_force``, ...), and
``observation.vision`` (:data:`~sherlearn.features.VISION_FEATURE`) where the environment runs
its vision step (:mod:`sherlearn.env.vision`; v1 by default).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from sherlearn.env.observation import observation_dict
from sherlearn.env.task import TaskSource
from sherlearn.env.vision import VisionStep
from sherlearn.errors import ConfigError, InvalidActionError
from sherlearn.features import OBSERVATION_FEATURES, VISION_FEATURE
from sherlearn.params import ARMS, ROBOTS
from sherlearn.robot import ControlLoop, PairObservation, RobotBackend
from sherlearn.safety import PairReport, SafetyConfig, SafetyLayer, SafetyMode

F32 = np.float32
Obs = dict[str, NDArray[np.float32]]


def action_bound() -> NDArray[np.float32]:
    """Largest nominal twist per component: the joint speed limits, as a body twist bound."""
    per_arm = []
    for arm in ARMS:
        rp = ROBOTS[arm]
        per_arm += [rp.prismatic_speed_mps] * 3 + [rp.revolute_speed_radps] * 3
    return np.array(per_arm, dtype=F32)


class VesselFollowingEnv(gym.Env[Obs, NDArray[np.float32]]):
    """The trial on a robot backend, with the safety layer in the loop of every action.

    Build it with :func:`sherlearn.env.factory.make_env` (or ``gym.make``).

    Args:
        backend: the robot pair (:class:`~sherlearn.robot.RobotBackend`).
        task: where the trial's target and outcome come from.
        safety: the safety layer's mode; ``safety_config`` its other settings.
        time_limit_s: episode length before truncation.
        render_mode: ``"rgb_array"`` renders the backend's microscope camera.
        vision: the vision step (``observation.vision``), or None for none.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, backend: RobotBackend, task: TaskSource,
                 safety: str | SafetyMode = "barrier", time_limit_s: float = 60.0,
                 render_mode: str | None = None, width: int = 480, height: int = 480,
                 safety_config: SafetyConfig | None = None,
                 vision: VisionStep | None = None) -> None:
        super().__init__()
        self.backend = backend
        self.task = task
        self.control_dt_s = float(backend.control_dt_s)
        self.time_limit_s = float(time_limit_s)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.control_dt_s)}
        self.safety_mode = SafetyMode.parse(safety)
        self.safety = SafetyLayer(self.safety_mode, self.control_dt_s, safety_config)
        self.loop = ControlLoop(backend, self.safety)
        self.render_mode = render_mode
        self._size = (height, width)
        self.max_steps = int(round(time_limit_s / self.control_dt_s))
        bound = action_bound()
        self.action_space = gym.spaces.Box(-bound, bound, dtype=F32)
        self.vision = vision
        feats = OBSERVATION_FEATURES + ((VISION_FEATURE,) if vision is not None else ())
        self.observation_space = gym.spaces.Dict({  # type: ignore[assignment]
            f.key: gym.spaces.Box(-np.inf, np.inf, (f.dim,), dtype=F32) for f in feats
        })
        self._steps = 0
        self._t_start = 0.0
        self._report: dict[str, Any] = {}
        self.handle_wrench = np.zeros(12, dtype=F32)
        self.pedal = np.zeros(2, dtype=F32)

    @property
    def sim(self) -> Any:
        """The simulated pair under this environment (an error on another backend)."""
        from sherlearn.robot.sim.pair import SimPair

        if not isinstance(self.backend, SimPair):
            raise ConfigError(f"this environment runs on {type(self.backend).__name__}, "
                              "not the simulated pair")
        return self.backend

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        self.backend.reset_episode(int(self.np_random.integers(0, 2**31 - 1)))
        self.task.reset(self.np_random)
        obs = self.loop.reset()
        self._t_start = obs.time_s
        self._steps = 0
        self._report = self.task.report()
        if self.vision is not None:
            self.vision.reset(self._vessel_order(options), obs)
        return self._observation(obs), self._info(None, {}, obs)

    def step(self, action: NDArray[np.floating]
             ) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        arr = np.asarray(action)
        if arr.shape != (12,) or not np.issubdtype(arr.dtype, np.number):
            self.backend.stop()
            raise InvalidActionError(
                f"action must have shape (12,) and be numeric: right (vx, vy, vz, wx, wy, wz) "
                f"then left, in m/s and rad/s; got shape {arr.shape} dtype {arr.dtype}")
        try:  # non-finite values pass on: the safety layer stops that arm and reports it
            obs, report = self.loop.tick(arr.astype(float))
            events = self.task.update()
            reward = self.task.reward(events)
            if self.vision is not None:
                self.vision.tick(obs)
        except BaseException:
            self.backend.stop()
            raise
        self._steps += 1
        self._report = task = self.task.report()
        terminated = bool(task.get("returned") or task.get("left_eye"))
        truncated = self._steps >= self.max_steps and not terminated
        return self._observation(obs), reward, terminated, truncated, self._info(report, events,
                                                                                 obs)

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        render = getattr(self.backend, "render", None)
        if render is None:
            raise ConfigError(f"no camera on {type(self.backend).__name__}: record and eval "
                              "without --video")
        frame: NDArray[np.uint8] = render("microscope", *self._size)
        return frame

    def close(self) -> None:
        self.backend.close()

    # ------------------------------------------------------------------ helpers
    @property
    def task_text(self) -> str:
        return str(self._report.get("task", "follow the vessels"))

    @property
    def microscope_frame(self) -> NDArray[np.uint8] | None:
        """The vision step's latest microscope frame (None without vision): reuse it rather
        than rendering again."""
        return None if self.vision is None else self.vision.frame

    def _vessel_order(self, options: dict[str, Any] | None) -> tuple[str, ...]:
        order = tuple((options or {}).get("vessel_order") or self._report.get("order") or ())
        if not order:
            raise ConfigError("the vision step needs the trial's vessel order and the task "
                              "publishes none: pass env.reset(options={'vessel_order': "
                              "('red', 'green', 'blue', 'yellow')}) in the order of the plan")
        return tuple(str(v) for v in order)

    def _observation(self, obs: PairObservation) -> Obs:
        task = self._report
        target = np.asarray(task.get("target_rel_m", [math.nan] * 3), dtype=float)
        out = observation_dict(obs, target, float(task.get("is_pin", math.nan)),
                               float(task.get("progress", math.nan)), self.handle_wrench,
                               self.pedal)
        if self.vision is not None:
            out[VISION_FEATURE.key] = self.vision.output
        return out

    def _info(self, report: PairReport | None, events: dict[str, float],
              obs: PairObservation) -> dict[str, Any]:
        task = self._report
        truth = task.get("true_sclera_force")
        if truth is not None:
            true_f = {"right": np.array(truth[:2], dtype=float),
                      "left": np.array(truth[2:], dtype=float)}
        else:  # a real pair: the FBG reading is the best there is
            true_f = {a: np.array(obs.arms[a].sclera_force, dtype=float) for a in ARMS}
        info: dict[str, Any] = {
            "task": self.task_text,
            "vessel_order": tuple(task.get("order", ())),
            "pins_touched": tuple(task.get("pins_touched", ())),
            "retina_contacts": int(task.get("retina_contacts", 0)),
            "success": bool(task.get("success", False)),
            "time_s": float(task.get("time_s", obs.time_s - self._t_start)),
            "true_sclera_force": true_f,
            "tip_force_norm": float(task.get("tip_force_norm", math.nan)),
            "eye_rotation_rad": float(task.get("eye_rotation_rad", math.nan)),
            "events": events,
        }
        if task.get("tracking_error_m") is not None:
            info["tracking_error_m"] = float(task["tracking_error_m"])
        for key in ("target_in_view", "view_rotation_needed_rad"):  # v1's view (task_v1)
            if key in task:
                info[key] = task[key]
        if report is not None:
            info["safety"] = report
        return info
