"""One episode in the environment, shared by ``record``, ``eval``, ``study`` and the demo.

    policy/operator (obs -> nominal twist) -> env.step (safety layer -> robot) -> frame

Each tick yields a :data:`Frame`: the observation the action was chosen from, the nominal
action, and the safety layer's decision on it (the ``safety.*`` features). That is exactly one
row of a sherlearn LeRobot dataset.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.safety import PairReport

F32 = np.float32
Frame = dict[str, NDArray[np.float32]]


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


def run_episode(
    env: Any,
    policy: Policy | Callable[[dict[str, NDArray[np.float32]]], NDArray[np.floating]],
    seed: int | None = None,
    on_frame: Callable[[Frame, dict[str, Any]], None] | None = None,
    before_step: Callable[[Any], None] | None = None,
) -> EpisodeTrace:
    """Run one episode of ``env`` (a VesselFollowingEnv, unwrapped) with ``policy``.

    Args:
        on_frame: called with each frame and the step's info (the recorder hooks in here).
        before_step: called with the env before each step (operators that write the handle
            wrench or pedal into ``env.handle_wrench`` / ``env.pedal`` hook in here).
    """
    obs, info = env.reset(seed=seed)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    trace = EpisodeTrace(seed=seed, task=info["task"], vessel_order=tuple(info["vessel_order"]))
    for seen, action, info in iterate(env, policy, obs, before_step):
        report: PairReport = info["safety"]
        frame = make_frame(seen, action, report)
        if on_frame is not None:
            on_frame(frame, info)
        feats = frame
        trace.time_s.append(float(info["time_s"]))
        trace.sclera_force.append(frame["observation.sclera_force"])
        tf = info["true_sclera_force"]
        trace.true_sclera_force.append(np.concatenate([tf["right"], tf["left"]]))
        trace.desired_force.append(feats["safety.desired_force"])
        trace.afc_active.append(feats["safety.afc_active"])
        trace.barrier_active.append(feats["safety.barrier_active"])
        trace.fault.append(feats["safety.fault"])
        trace.correction.append(feats["safety.correction"])
        trace.tip_force_norm.append(float(info["tip_force_norm"]))
        trace.tracking_error_m.append(float(info.get("tracking_error_m", np.nan)))
        trace.handle_wrench.append(frame["observation.handle_wrench"])
        trace.steps += 1
    trace.success = bool(info["success"])
    trace.pins_touched = tuple(info["pins_touched"])
    trace.retina_contacts = int(info["retina_contacts"])
    trace.completion_time_s = float(info["time_s"])
    return trace


def iterate(
    env: Any, policy: Callable[[dict[str, NDArray[np.float32]]], NDArray[np.floating]],
    obs: dict[str, NDArray[np.float32]], before_step: Callable[[Any], None] | None = None,
) -> Iterator[tuple[dict[str, NDArray[np.float32]], NDArray[np.floating], dict[str, Any]]]:
    """Yield (observation, action, info) per tick until the episode ends.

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
        if term or trunc:
            return
