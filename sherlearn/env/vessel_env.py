"""``sherlearn/VesselFollowing-v0``: the bimanual vessel-following trial in MuJoCo.

Action: the 12-D nominal body twist (right vx..wz, then left), m/s and rad/s, *before* the safety
layer. Every action goes through :class:`sherlearn.safety.SafetyLayer` (``safety=`` chooses its
mode) inside :meth:`VesselFollowingEnv.step`; its report is in ``info["safety"]``.

Observation: a dict of float32 vectors, the ``observation.*`` keys of
:mod:`sherlearn.features` (``observation.state``, ``observation.sclera_force``, ...).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from sherlearn.env.sim import SimPair
from sherlearn.env.task import VesselTrial, vessel_order_text
from sherlearn.errors import InvalidActionError
from sherlearn.features import OBSERVATION_FEATURES
from sherlearn.params import ARMS, ROBOTS, AllParams, SimParams
from sherlearn.robot import ControlLoop, PairObservation, observation_dict
from sherlearn.safety import PairReport, SafetyConfig, SafetyLayer, SafetyMode

F32 = np.float32


def action_bound() -> NDArray[np.float32]:
    """Largest nominal twist per component: the joint speed limits, as a body twist bound."""
    per_arm = []
    for arm in ARMS:
        rp = ROBOTS[arm]
        per_arm += [rp.prismatic_speed_mps] * 3 + [rp.revolute_speed_radps] * 3
    return np.array(per_arm, dtype=F32)


class VesselFollowingEnv(gym.Env[dict[str, NDArray[np.float32]], NDArray[np.float32]]):
    """The trial, with the safety layer in the loop of every action.

    Args:
        safety: ``"barrier"`` (default), ``"paper"`` or ``"off"``.
        time_limit_s: episode length before truncation.
        physics_dt_s, control_dt_s: simulation rates (1 kHz and 100 Hz by default).
        render_mode: ``"rgb_array"`` renders the microscope camera (needs ``MUJOCO_GL=egl``
            on a headless machine).
        params: the plant (eye, port, sensors); its ``sim`` rates are replaced by the rates
            above. The safety layer never reads it.
        safety_config: the safety layer's settings (``safety`` sets their mode).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        safety: str | SafetyMode = "barrier",
        time_limit_s: float = 60.0,
        physics_dt_s: float = 0.001,
        control_dt_s: float = 0.01,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        params: AllParams | None = None,
        safety_config: SafetyConfig | None = None,
    ) -> None:
        super().__init__()
        plant = params or AllParams()
        self.params = AllParams(plant.eye, plant.sensors,
                                SimParams(physics_dt_s, control_dt_s, time_limit_s))
        self.safety_mode = SafetyMode.parse(safety)
        self.sim = SimPair(self.params)
        self.trial = VesselTrial(self.sim, self.params.eye)
        self.safety = SafetyLayer(self.safety_mode, control_dt_s, safety_config)
        self.loop = ControlLoop(self.sim, self.safety)
        self.render_mode = render_mode
        self._size = (height, width)
        self._renderer: mujoco.Renderer | None = None
        self.max_steps = int(round(time_limit_s / control_dt_s))
        bound = action_bound()
        self.action_space = gym.spaces.Box(-bound, bound, dtype=F32)
        self.observation_space = gym.spaces.Dict({  # type: ignore[assignment]
            f.key: gym.spaces.Box(-np.inf, np.inf, (f.dim,), dtype=F32)
            for f in OBSERVATION_FEATURES
        })
        self._steps = 0
        self._prev_dist = 0.0
        self.handle_wrench = np.zeros(12, dtype=F32)
        self.pedal = np.zeros(2, dtype=F32)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        super().reset(seed=seed)
        sim_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.sim.reset(seed=sim_seed)
        self.trial.reset(self.np_random)
        obs = self.loop.reset()
        self._steps = 0
        target = self.trial.target_world()
        self._prev_dist = self._target_distance(target)
        return self._observation(obs, target), self._info(None, {})

    def step(
        self, action: NDArray[np.floating]
    ) -> tuple[dict[str, NDArray[np.float32]], float, bool, bool, dict[str, Any]]:
        arr = np.asarray(action)
        if arr.shape != (12,):
            raise InvalidActionError(
                f"action must have shape (12,): right (vx, vy, vz, wx, wy, wz) then left, in "
                f"m/s and rad/s; got shape {arr.shape}"
            )
        if not np.issubdtype(arr.dtype, np.number):
            raise InvalidActionError(f"action must be numeric, got dtype {arr.dtype}")
        # Non-finite values pass on: the safety layer stops that arm and reports it.
        obs, report = self.loop.tick(arr.astype(float))
        self._steps += 1
        truth = self.sim.truth()
        events = self.trial.update(truth, obs.arms["right"].insertion_depth)
        target = self.trial.target_world()  # the next waypoint, after this tick's update
        reward = self._reward(events, truth, target)
        st = self.trial.state
        terminated = st.returned or st.left_eye
        truncated = self._steps >= self.max_steps and not terminated
        return (self._observation(obs, target), reward, terminated, truncated,
                self._info(report, events))

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.sim.model, *self._size)
        self._renderer.update_scene(self.sim.data, camera="microscope")
        frame: NDArray[np.uint8] = self._renderer.render()
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ helpers
    @property
    def task_text(self) -> str:
        return vessel_order_text(self.trial.state.order)

    def _target_distance(self, target_world: NDArray[np.float64]) -> float:
        off = target_world - self.sim.truth().tip_world["right"]
        return math.sqrt(float(off @ off))

    def _reward(self, ev: dict[str, float], truth: Any, target_world: NDArray[np.float64]) -> float:
        dist = self._target_distance(target_world)
        progress = (self._prev_dist - dist) * 1000.0  # per mm towards the target
        self._prev_dist = dist
        force = sum(float(f @ f) for f in truth.sclera_force.values()) / 0.12**2
        r = progress + ev["waypoint"] + 5.0 * ev["pin"] - 5.0 * ev["wrong_pin"]
        r -= 2.0 * ev["retina_contact"] + 0.05 * force
        if self.trial.state.success:
            r += 10.0
        return float(r)

    def _observation(self, obs: PairObservation,
                     target_world: NDArray[np.float64]) -> dict[str, NDArray[np.float32]]:
        target_rel = (self.sim.world_to_base("right", target_world)
                      - obs.arms["right"].tip_pose[:3, 3])
        return observation_dict(obs, target_rel, float(self.trial.current().is_pin),
                                self.trial.state.done_fraction, self.handle_wrench, self.pedal)

    def _info(self, report: PairReport | None, events: dict[str, float]) -> dict[str, Any]:
        st = self.trial.state
        truth = self.sim.truth()
        info: dict[str, Any] = {
            "task": self.task_text,
            "vessel_order": st.order,
            "pins_touched": tuple(st.pins_touched),
            "retina_contacts": st.retina_contacts,
            "success": st.success,
            "time_s": self.sim.time_s,
            "true_sclera_force": {a: truth.sclera_force[a].copy() for a in ARMS},
            "tip_force_norm": float(np.linalg.norm(self.sim.tip_force_world("right"))),
            "eye_rotation_rad": truth.eye_rotation_rad,
            "events": events,
        }
        if st.tracking_error_m:
            info["tracking_error_m"] = st.tracking_error_m[-1]
        if report is not None:
            info["safety"] = report
        return info
