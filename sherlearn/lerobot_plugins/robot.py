"""The SHER pair as a lerobot ``Robot``: every action goes through the safety layer.

:class:`SherRobot` holds a :class:`~sherlearn.safety.SafetyLayer` and a robot backend (the
MuJoCo pair with the trial, :class:`SimTrialPair`, or the real pair over ROS, ``RosPair``)::

    send_action({"right_vx": .., ..., "left_wz": ..})         lerobot's 12 action names
      -> nominal twist (12,)    a missing, extra or non-numeric entry -> NaN: the arm brakes
      -> SafetyLayer.tick(nominal, latest readings) -> SafeCommand, PairReport
      -> backend.apply(SafeCommand)                             the only way to the robot
      <- the applied body twist, under the same 12 names

    get_observation() -> {"right_x": .., "sclera_force.right_Fx": .., ...,
                          "safety.fault.right": .., ...}       floats, lerobot's flat layout

lerobot's recorder folds the float observation entries into one ``observation.state`` vector
(names as above) and stores the teleoperator's action as ``action``: the nominal twist. What the
safety layer made of it is in the next frame's ``safety.*`` entries (the decision on the previous
action; zero at the first frame), so the distinction between nominal and applied survives.

Teleoperators that act on the observation (the scripted surgeon, the BMAT device mapping into the
tool frame) read the robot's latest observation through
:func:`~sherlearn.lerobot_plugins.flat.latest_observation`: lerobot's
loops do not hand the observation to a teleoperator.
"""

from __future__ import annotations

import logging
import math
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from lerobot.robots import Robot
from numpy.typing import NDArray

from sherlearn.env.observation import observation_dict
from sherlearn.errors import ConfigError, RobotConnectionError
from sherlearn.features import SAFETY_FEATURES
from sherlearn.lerobot_plugins.flat import (
    ACTION_NAMES,
    F32,
    SherObs,
    action_vector,
    flatten,
    forget_observation,
    observation_names,
    publish_observation,
)
from sherlearn.params import ARMS, AllParams
from sherlearn.robot import PairObservation, RobotBackend
from sherlearn.safety import PairReport, SafeCommand, SafetyLayer, SafetyMode, verify

if TYPE_CHECKING:
    from sherlearn.env.task import VesselTrial

log = logging.getLogger(__name__)


# ---------------------------------------------------------------- backends
class SimTrialPair:
    """The MuJoCo pair with the vessel-following trial on it: a RobotBackend with a ``task``
    (as ``RosPair`` has from the stand-in), so the observation holds the trial's target.

    The trial is :class:`~sherlearn.env.task.SimTask`'s (``task`` is its report); ``apply``
    takes only a SafeCommand (``SimPair.apply`` verifies it too).
    """

    def __init__(self, seed: int = 0, params: AllParams | None = None) -> None:
        from sherlearn.env.factory import EnvConfig, make_backend
        from sherlearn.env.task import SimTask
        from sherlearn.robot.sim.pair import SimPair

        rates = (params or AllParams()).sim
        sim = make_backend(EnvConfig(robot="sim", params=params, physics_dt_s=rates.physics_dt_s,
                                     control_dt_s=rates.control_dt_s,
                                     time_limit_s=rates.episode_time_s))
        if not isinstance(sim, SimPair):
            raise TypeError(f"robot='sim' gave a {type(sim).__name__}, not a SimPair")
        self.sim = sim
        self.sim_task = SimTask(sim)
        self.rng = np.random.default_rng(seed)
        self.episodes = 0
        self.reset_episode()

    @property
    def trial(self) -> VesselTrial:
        return self.sim_task.trial

    @property
    def control_dt_s(self) -> float:
        return self.sim.control_dt_s

    def reset_episode(self, seed: int | None = None) -> None:
        """Both robots home, a new trial (vessel order, sensor bias) drawn from the pair's rng."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.sim.reset(seed=int(self.rng.integers(0, 2**31 - 1)))
        self.sim_task.reset(self.rng)
        self.episodes += 1

    def observe(self) -> PairObservation:
        return self.sim.observe()

    def apply(self, command: SafeCommand) -> None:
        self.sim.apply(verify(command))
        self.sim_task.update()

    @property
    def task(self) -> dict[str, Any]:
        """:meth:`SimTask.report`: the target, progress and outcome of the trial."""
        return self.sim_task.report()

    @property
    def task_text(self) -> str:
        return str(self.task["task"])

    def stop(self) -> None:
        self.sim.stop()

    def close(self) -> None:
        self.sim.close()


# ---------------------------------------------------------------- the robot
class SessionStats:
    """What a connection did, said once on disconnect (lerobot's CLIs print nothing of it)."""

    def __init__(self) -> None:
        self.actions = 0
        self.faults = dict.fromkeys(ARMS, 0)
        self.path_m = 0.0  # right tool tip's path length, {S}
        self.max_force_n = dict.fromkeys(ARMS, 0.0)  # largest FBG sclera force |F| read
        self._tip: NDArray[np.float64] | None = None

    def add(self, report: PairReport, obs: PairObservation) -> None:
        self.actions += 1
        for arm in ARMS:
            self.faults[arm] += int(report[arm].fault != 0)
            f = float(np.linalg.norm(obs.arms[arm].sclera_force))
            if math.isfinite(f):
                self.max_force_n[arm] = max(self.max_force_n[arm], f)
        tip = np.asarray(obs.arms["right"].tip_pose[:3, 3], dtype=float)
        if self._tip is not None and np.isfinite(tip).all():
            self.path_m += float(np.linalg.norm(tip - self._tip))
        self._tip = tip

    def summary(self) -> str:
        return (f"{self.actions} actions through the safety layer; ticks with a fault: right "
                f"{self.faults['right']}, left {self.faults['left']}; right tip path "
                f"{self.path_m * 1e3:.2f} mm; max sclera force right "
                f"{self.max_force_n['right'] * 1e3:.1f} mN, left "
                f"{self.max_force_n['left'] * 1e3:.1f} mN")


@dataclass(frozen=True)
class Settings:
    """What SherRobot reads of its lerobot config (both configs have these fields)."""

    safety: str
    observe_safety: bool

    def __post_init__(self) -> None:
        SafetyMode.parse(self.safety)


class SherRobot(Robot):  # type: ignore[misc]  # lerobot ships no type information
    """The SHER pair behind lerobot's Robot API; subclasses make the backend."""

    def __init__(self, config: Any) -> None:
        super().__init__(config)
        self.config = config
        self.settings = Settings(config.safety, config.observe_safety)
        self.backend: RobotBackend | None = None
        self.safety: SafetyLayer | None = None
        self.last_report: PairReport | None = None
        self.bus_id = config.id or self.name
        self.cameras: dict[str, Any] = {}  # lerobot's recorder asks; the microscope is not one yet
        self.stats = SessionStats()

    # -- what subclasses provide
    def make_backend(self) -> RobotBackend:
        raise NotImplementedError

    # -- lerobot's Robot API
    @property
    def observation_features(self) -> dict[str, type]:
        return dict.fromkeys(observation_names(self.settings.observe_safety), float)

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self.backend is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate: the SHER pair reports joint positions in SI units."""

    def configure(self) -> None:
        """Nothing to configure at run time."""

    def connect(self, calibrate: bool = True) -> None:
        if self.backend is not None:
            raise ConfigError(f"{self} is already connected")
        backend = self.make_backend()
        self.safety = SafetyLayer(self.settings.safety, backend.control_dt_s)
        self.backend = backend
        self.last_report = None
        self.stats = SessionStats()

    def _require(self) -> tuple[RobotBackend, SafetyLayer]:
        if self.backend is None or self.safety is None:
            raise RobotConnectionError(f"{self} is not connected: call connect() first")
        return self.backend, self.safety

    def sher_observation(self, obs: PairObservation | None = None) -> SherObs:
        """sherlearn's observation dict (the keys of sherlearn.features) of the latest readings."""
        backend, _ = self._require()
        obs = obs or backend.observe()
        task: dict[str, Any] = getattr(backend, "task", None) or {}
        target = np.asarray(task.get("target_rel_m", [math.nan] * 3), dtype=float)
        zero12, zero2 = np.zeros(12, dtype=F32), np.zeros(2, dtype=F32)
        return observation_dict(obs, target, float(task.get("is_pin", math.nan)),
                                float(task.get("progress", math.nan)), zero12, zero2)

    def get_observation(self) -> dict[str, float]:
        self._maybe_reset()
        obs = self.sher_observation()
        publish_observation(self.bus_id, obs)
        safety: dict[str, NDArray[np.float32]] | None = None
        if self.settings.observe_safety:
            # zeros before the first action (and for a feature the report does not fill)
            safety = {f.key: np.zeros(f.dim, dtype=F32) for f in SAFETY_FEATURES}
            if self.last_report is not None:
                safety.update(self.last_report.features())
        return flatten(obs, safety)

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """Nominal twist -> safety layer -> backend; returns the applied body twist."""
        backend, safety = self._require()
        nominal = action_vector(action)
        obs = backend.observe()
        command, report = safety.tick(nominal, obs.arms, obs.time_s)
        backend.apply(command)
        prev, self.last_report = self.last_report, report
        self.stats.add(report, obs)
        for arm in ARMS:
            fault = report[arm].fault
            if fault and (prev is None or prev[arm].fault != fault):
                log.warning("SHER %s arm: %s (%s)", arm, fault.name, report[arm].message)
        applied = np.concatenate([report.right.applied_twist, report.left.applied_twist])
        return {name: float(v) for name, v in zip(ACTION_NAMES, applied, strict=True)}

    def _maybe_reset(self) -> None:
        """Hook: the simulated pair starts a new trial when one has ended."""

    def disconnect(self) -> None:
        backend, self.backend, self.safety = self.backend, None, None
        forget_observation(self.bus_id)
        if backend is None:
            return
        # stderr, not logging: rospy takes the root logger over in sher_ros
        print(f"sherlearn {self.name}: {self.stats.summary()}", file=sys.stderr, flush=True)
        stop = getattr(backend, "stop", None)
        try:
            if callable(stop):
                stop()
        finally:
            backend.close()


class SherSimRobot(SherRobot):
    """The simulated pair: MuJoCo, one control tick (10 ms) of physics per ``send_action``
    (record at ``--fps=100`` for real time). A trial that has ended (returned to the
    intersection, or the tool left the eye) is followed by a new one when
    ``reset_on_trial_end``."""

    def make_backend(self) -> RobotBackend:
        return SimTrialPair(seed=self.config.seed)

    def _maybe_reset(self) -> None:
        backend = self.backend
        if not (self.config.reset_on_trial_end and isinstance(backend, SimTrialPair)):
            return
        st = backend.trial.state
        if st.returned or st.left_eye:
            backend.reset_episode()
            if self.safety is not None:
                self.safety.reset()
            self.last_report = None


class SherRosRobot(SherRobot):
    """The real pair over ROS 1 (or ``sherlearn standin``): sherlearn.robot.ros.backend.RosPair,
    with its watchdog (zero velocity on stale readings, on any error and on disconnect)."""

    def make_backend(self) -> RobotBackend:
        from sherlearn.env.factory import EnvConfig, make_backend

        ros = {"key_file": self.config.key_file} if self.config.key_file else None
        return make_backend(EnvConfig(robot="ros", master_uri=self.config.master_uri or None,
                                      ros=ros))
