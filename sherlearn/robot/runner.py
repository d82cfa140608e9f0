"""The one episode runner: ``record``, ``eval``, ``teleop``, ``study``, the demo and the
stress tools all run their episodes here.

    env.reset(seed) -> policy.reset() -> hooks.on_reset(obs, info)
    every tick:
        hooks.before_step(env) -> policy(obs) -> env.step (safety layer -> robot) -> frame
        -> hooks.on_frame(frame, info) -> hooks.pace_s (real time) -> end of the trial, or
        hooks.should_stop() -> the episode's :class:`EpisodeTrace`

Each tick makes a :data:`Frame`: the observation the action was chosen from, the nominal
action, and the safety layer's decision on it (the ``safety.*`` features). That is exactly one
row of a sherlearn LeRobot dataset.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.safety import PairReport

F32 = np.float32
Frame = dict[str, NDArray[np.float32]]
Observation = dict[str, NDArray[np.float32]]


class Policy(Protocol):
    """Anything that maps an observation dict to the nominal 12-D twist; ``reset`` optional."""

    def __call__(self, observation: dict[str, NDArray[np.float32]]) -> NDArray[np.floating]: ...


def make_frame(obs: dict[str, NDArray[np.float32]], action: NDArray[np.floating],
               report: PairReport) -> Frame:
    """A dataset row: observation keys, ``action`` (nominal) and ``safety.*`` (applied)."""
    frame: Frame = {k: np.asarray(v, dtype=F32) for k, v in obs.items()}
    frame["action"] = np.nan_to_num(np.asarray(action, dtype=F32), nan=0.0, posinf=0.0,
                                    neginf=0.0)
    frame.update(report.features())
    return frame


@dataclass
class EpisodeTrace:
    """Per-tick arrays of one episode, for metrics and figures (SI units)."""

    seed: int | None
    task: str
    vessel_order: tuple[str, ...]
    time_s: list[float] = field(default_factory=list)
    sclera_force: list[NDArray[np.float32]] = field(default_factory=list)  # (4,) FBG, N, = dataset rows
    true_sclera_force: list[NDArray[np.float64]] = field(default_factory=list)  # (4,) N
    desired_force: list[NDArray[np.float32]] = field(default_factory=list)  # (4,) N
    afc_active: list[NDArray[np.float32]] = field(default_factory=list)  # (4,)
    barrier_active: list[NDArray[np.float32]] = field(default_factory=list)  # (2,)
    fault: list[NDArray[np.float32]] = field(default_factory=list)  # (2,)
    correction: list[NDArray[np.float32]] = field(default_factory=list)  # (2,)
    tip_force_norm: list[float] = field(default_factory=list)  # right tool, N
    tracking_error_m: list[float] = field(default_factory=list)
    handle_wrench: list[NDArray[np.float32]] = field(default_factory=list)  # (12,)
    success: bool = False
    pins_touched: tuple[str, ...] = ()
    retina_contacts: int = 0
    completion_time_s: float = float("nan")
    steps: int = 0

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        out = {}
        for name in ("time_s", "sclera_force", "true_sclera_force", "desired_force",
                     "afc_active", "barrier_active", "fault", "correction", "tip_force_norm",
                     "tracking_error_m", "handle_wrench"):
            out[name] = np.asarray(getattr(self, name), dtype=float)
        return out


@dataclass
class EpisodeHooks:
    """What a caller hooks into one episode; every hook is optional.

    Attributes:
        on_reset: called with the reset's observation and info, after ``policy.reset()`` and
            before the first step (the recorder opens its episode here).
        before_step: called with the env before each step (operators that write the handle
            wrench or pedal into ``env.handle_wrench`` / ``env.pedal`` hook in here).
        on_frame: called with each frame and the step's info (the recorder hooks in here).
        on_step: called with each step's info, no frame built for it (lean per-tick tallies).
        should_stop: asked after each tick; True ends the episode there (keys, a closed
            viewer, a stream's budget of ticks).
        pace_s: wall-clock seconds per tick: tick ``n`` ends no sooner than ``n * pace_s``
            after the first step (real time for a person or the real pair); None: as fast
            as the robot allows.
        past_end: keep stepping after the trial ends or is truncated, until ``should_stop``
            (hostile streams); needs ``should_stop``.
        trace: keep the per-tick arrays in the returned trace (False: its outcome and step
            count only, and frames are built only for ``on_frame``).
    """

    on_reset: Callable[[Observation, dict[str, Any]], None] | None = None
    before_step: Callable[[Any], None] | None = None
    on_frame: Callable[[Frame, dict[str, Any]], None] | None = None
    on_step: Callable[[dict[str, Any]], None] | None = None
    should_stop: Callable[[], bool] | None = None
    pace_s: float | None = None
    past_end: bool = False
    trace: bool = True

    def __post_init__(self) -> None:
        if self.past_end and self.should_stop is None:
            raise ValueError("EpisodeHooks(past_end=True) needs should_stop to end the episode")


def run_episode(
    env: Any,
    policy: Policy | Callable[[Observation], NDArray[np.floating]],
    seed: int | None = None,
    on_frame: Callable[[Frame, dict[str, Any]], None] | None = None,
    before_step: Callable[[Any], None] | None = None,
    hooks: EpisodeHooks | None = None,
) -> EpisodeTrace:
    """Run one episode of ``env`` (a VesselFollowingEnv, unwrapped) with ``policy``.

    Args:
        on_frame, before_step: shorthands for the :class:`EpisodeHooks` of the same names
            (not together with ``hooks``).
        hooks: what the caller hooks into the episode.
    """
    if hooks is None:
        hooks = EpisodeHooks(on_frame=on_frame, before_step=before_step)
    elif on_frame is not None or before_step is not None:
        raise ValueError("run_episode: pass on_frame/before_step inside hooks, not beside it")
    obs, info = env.reset(seed=seed)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    if hooks.on_reset is not None:
        hooks.on_reset(obs, info)
    trace = EpisodeTrace(seed=seed, task=info["task"], vessel_order=tuple(info["vessel_order"]))
    wall0 = time.monotonic()
    for seen, action, info in iterate(env, policy, obs, hooks.before_step, hooks.past_end):
        if hooks.on_frame is not None or hooks.trace:
            frame = make_frame(seen, action, info["safety"])
            if hooks.on_frame is not None:
                hooks.on_frame(frame, info)
            if hooks.trace:
                _append(trace, frame, info)
        if hooks.on_step is not None:
            hooks.on_step(info)
        trace.steps += 1
        if hooks.pace_s is not None:
            _pace(wall0 + trace.steps * hooks.pace_s)
        if hooks.should_stop is not None and hooks.should_stop():
            break
    _close(trace, info)
    return trace


def _append(trace: EpisodeTrace, frame: Frame, info: dict[str, Any]) -> None:
    """One tick into the trace."""
    trace.time_s.append(float(info["time_s"]))
    trace.sclera_force.append(frame["observation.sclera_force"])
    tf = info["true_sclera_force"]
    trace.true_sclera_force.append(np.concatenate([tf["right"], tf["left"]]))
    trace.desired_force.append(frame["safety.desired_force"])
    trace.afc_active.append(frame["safety.afc_active"])
    trace.barrier_active.append(frame["safety.barrier_active"])
    trace.fault.append(frame["safety.fault"])
    trace.correction.append(frame["safety.correction"])
    trace.tip_force_norm.append(float(info["tip_force_norm"]))
    trace.tracking_error_m.append(float(info.get("tracking_error_m", np.nan)))
    trace.handle_wrench.append(frame["observation.handle_wrench"])


def _close(trace: EpisodeTrace, info: dict[str, Any]) -> None:
    """The trial's outcome, from the last step's info."""
    trace.success = bool(info["success"])
    trace.pins_touched = tuple(info["pins_touched"])
    trace.retina_contacts = int(info["retina_contacts"])
    trace.completion_time_s = float(info["time_s"])


def _pace(until: float) -> None:
    """Sleep until the monotonic clock reads ``until`` (no-op when it is past)."""
    lag = until - time.monotonic()
    if lag > 0:
        time.sleep(lag)


def iterate(
    env: Any, policy: Callable[[Observation], NDArray[np.floating]],
    obs: Observation, before_step: Callable[[Any], None] | None = None,
    past_end: bool = False,
) -> Iterator[tuple[Observation, NDArray[np.floating], dict[str, Any]]]:
    """Yield (observation, action, info) per tick until the episode ends (never, with
    ``past_end``: the caller stops).

    ``info["next_sclera_force"]`` holds the FBG reading after the step (4,).
    """
    while True:
        if before_step is not None:
            before_step(env)
            obs = {**obs, "observation.handle_wrench": env.handle_wrench.copy(),
                   "observation.pedal": env.pedal.copy()}
        action = np.asarray(policy(obs))
        nxt, _, term, trunc, info = env.step(action)
        info["next_sclera_force"] = nxt["observation.sclera_force"]
        yield obs, action, info
        obs = nxt
        if (term or trunc) and not past_end:
            return
