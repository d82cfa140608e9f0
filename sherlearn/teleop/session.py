"""An interactive teleoperation session: operator -> env.step (safety layer) -> viewer.

::

    devices / simulated operator -> nominal twist (12,) -> env.step -> safety layer -> sim
      -> viewer (teleop.viewer: microscope view, side view, keys, live sclera forces)
         or a status line on the terminal

Each trial is one episode of the shared runner (sherlearn.robot.runner.run_episode, hooks for the
overlay, the status line and the end). It keeps real time when a person drives
(``realtime=True``); a simulated operator runs as fast as the simulation allows.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sherlearn.robot.runner import EpisodeHooks, run_episode
from sherlearn.teleop.devices.base import DeviceError


@dataclass
class SessionResult:
    trials: list[dict[str, Any]] = field(default_factory=list)
    steps: int = 0


def require_display() -> None:
    """Raise DeviceError when the MuJoCo viewer cannot open a window here."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise DeviceError("the MuJoCo viewer needs a display and none is set (DISPLAY and "
                          "WAYLAND_DISPLAY are empty): run it in a desktop session or with "
                          "ssh -X, or pass --headless to print the forces instead")


def status_text(info: dict[str, Any], status: dict[str, str] | None = None) -> tuple[str, str]:
    """Two columns for the viewer overlay: labels and live values (forces in mN)."""
    f = info["true_sclera_force"]
    rep = info.get("safety")
    labels, values = [], []
    for arm in ("right", "left"):
        mag = float(np.hypot(*f[arm])) * 1e3
        afc = ""
        if rep is not None:
            ar = rep[arm]
            afc = " AFC" if any(ar.afc_active) else ""
            afc += " barrier" if ar.barrier_active else ""
            afc += f" fault:{ar.fault.name.lower()}" if ar.fault else ""
        labels.append(f"{arm} sclera force")
        values.append(f"{mag:6.1f} mN{afc}")
        if status and status.get(arm):
            labels.append(f"{arm} holds")
            values.append(status[arm])
    labels += ["time", "pins"]
    values += [f"{info['time_s']:.1f} s", ", ".join(info["pins_touched"]) or "-"]
    return "\n".join(labels), "\n".join(values)


def run_session(env: Any, policy: Callable[[Any], Any], *, before_step: Callable[[Any], None]
                | None = None, viewer: Any = None, realtime: bool = False, seed: int = 0,
                trials: int = 1, duration_s: float = float("inf"),
                status: Callable[[], dict[str, str]] | None = None,
                print_every_s: float = 1.0, out: Any = None) -> SessionResult:
    """Run trials until ``trials`` end, ``duration_s`` of sim time pass, or the viewer closes.

    Each trial is one episode of the shared runner (:func:`sherlearn.robot.runner.run_episode`).
    ``viewer``: a ``teleop.viewer.TeleopViewer`` (``is_running()``, ``show(labels, values)``).
    """
    out = sys.stdout if out is None else out
    res = SessionResult()
    for k in range(trials):
        trial = _Trial(k, trials, seed + k, viewer, status, print_every_s, duration_s, out)
        hooks = trial.hooks(before_step, env.control_dt_s if realtime else None)
        trace = run_episode(env, policy, seed=seed + k, hooks=hooks)
        res.steps += trace.steps
        row = {"seed": seed + k, "success": trace.success, "time_s": trial.info["time_s"],
               "pins": list(trace.pins_touched), "retina_contacts": trace.retina_contacts}
        res.trials.append(row)
        print(f"trial {k + 1}: {'completed' if row['success'] else 'not completed'} in "
              f"{row['time_s']:.1f} s; pins {row['pins']}", file=out, flush=True)
        if viewer is not None and not viewer.is_running():
            break
    return res


class _Trial:
    """One trial's hooks: the start line, the viewer overlay, the status line every
    ``print_every_s`` of sim time, and the end (the viewer closed, ``duration_s`` passed)."""

    def __init__(self, k: int, trials: int, seed: int, viewer: Any,
                 status: Callable[[], dict[str, str]] | None, print_every_s: float,
                 duration_s: float, out: Any) -> None:
        self.k, self.trials, self.seed, self.out = k, trials, seed, out
        self.viewer, self.status = viewer, status
        self.print_every_s, self.duration_s = print_every_s, duration_s
        self.next_print = 0.0
        self.info: dict[str, Any] = {}

    def hooks(self, before_step: Callable[[Any], None] | None,
              pace_s: float | None) -> EpisodeHooks:
        return EpisodeHooks(on_reset=self.on_reset, before_step=before_step,
                            on_frame=self.on_frame, should_stop=self.should_stop, pace_s=pace_s)

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.info = info
        print(f"trial {self.k + 1}/{self.trials} (seed {self.seed}): {info['task']}",
              file=self.out)

    def on_frame(self, frame: Any, info: dict[str, Any]) -> None:
        self.info = info
        st = self.status() if self.status else None
        if self.viewer is not None:
            self.viewer.show(*status_text(info, st))
        if info["time_s"] >= self.next_print:
            self.next_print += self.print_every_s
            left, right = status_text(info, st)
            line = "  ".join(f"{a}: {b}" for a, b in zip(left.split("\n"), right.split("\n"),
                                                         strict=True))
            print(line, file=self.out, flush=True)

    def should_stop(self) -> bool:
        return (self.viewer is not None and not self.viewer.is_running()) \
            or self.info["time_s"] >= self.duration_s
