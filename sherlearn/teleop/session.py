"""An interactive teleoperation session: operator -> env.step (safety layer) -> viewer.

::

    devices / simulated operator -> nominal twist (12,) -> env.step -> safety layer -> sim
      -> viewer (teleop.viewer: microscope view, side view, keys, live sclera forces)
         or a status line on the terminal

The loop keeps real time when a person drives (``realtime=True``); a simulated operator runs as
fast as the simulation allows.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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

    ``viewer``: a ``teleop.viewer.TeleopViewer`` (``is_running()``, ``show(labels, values)``).
    """
    out = sys.stdout if out is None else out
    res = SessionResult()
    dt = env.control_dt_s
    for k in range(trials):
        obs, info = env.reset(seed=seed + k)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset()
        print(f"trial {k + 1}/{trials} (seed {seed + k}): {info['task']}", file=out)
        next_print, wall0 = 0.0, time.monotonic()
        while viewer is None or viewer.is_running():
            if before_step is not None:
                before_step(env)
                obs = {**obs, "observation.handle_wrench": env.handle_wrench.copy(),
                       "observation.pedal": env.pedal.copy()}
            obs, _, term, trunc, info = env.step(np.asarray(policy(obs)))
            res.steps += 1
            st = status() if status else None
            if viewer is not None:
                viewer.show(*status_text(info, st))
            if info["time_s"] >= next_print:
                next_print += print_every_s
                left, right = status_text(info, st)
                line = "  ".join(f"{a}: {b}" for a, b in zip(left.split("\n"),
                                                             right.split("\n"), strict=True))
                print(line, file=out, flush=True)
            if realtime:
                lag = wall0 + res.steps * dt - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            if term or trunc or info["time_s"] >= duration_s:
                break
        row = {"seed": seed + k, "success": bool(info["success"]), "time_s": info["time_s"],
               "pins": list(info["pins_touched"]), "retina_contacts": info["retina_contacts"]}
        res.trials.append(row)
        print(f"trial {k + 1}: {'completed' if row['success'] else 'not completed'} in "
              f"{row['time_s']:.1f} s; pins {row['pins']}", file=out, flush=True)
        if viewer is not None and not viewer.is_running():
            break
    return res
