"""sherlearn/VesselFollowing-v1: what its layouts demand, and who can do it.

1. Layouts over ``--seeds`` seeds (env.reset(seed) draws one): per trial the eye rotation its
   farthest pin needs (the least rotation that brings it into the microscope's view), the other
   pins', and the right tool's insertion depth at the intersection and at each pin.
2. The scripted surgeon (sherlearn.teleop.scripted, which never turns the eye) on ``--trials``
   seeds: it must fail, for the view (targets reached out of view, pins touched out of view).
3. :class:`EyeTurner`, a privileged simple strategy (it reads the task's
   ``view_rotation_needed`` and the sim's port positions): both tools rotate rigidly with the
   eye towards that rotation while the right tip follows the waypoints; it must succeed.

    python benchmarks/task_v1.py --seeds 20 --trials 3 --safety barrier
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.env.factory import make_env
from sherlearn.env.layout import VESSELS, depth_from, hover_radius, pin_depths, right_port_eye
from sherlearn.params import ARMS
from sherlearn.teleop.scripted import ScriptedSurgeon

Array = NDArray[np.float64]


class EyeTurner:
    """Privileged simple strategy: command the eye rotation the task says the current vessel
    needs; both tools follow that rotation rigidly about the eye centre (so their ports push the
    eye together), the right tip also moves towards the current waypoint, pivoting at its port."""

    def __init__(self, env: Any, speed_mps: float = 0.002, rot_gain: float = 1.5,
                 max_rate_radps: float = 0.15, force_gain: float = 0.02) -> None:
        self.env, self.speed, self.k = env, speed_mps, rot_gain
        self.max_rate, self.force_gain = max_rate_radps, force_gain

    def reset(self) -> None:
        pass

    def _arm(self, arm: str, omega: Array, v_track_w: Array, force_b: Array, depth: float
             ) -> Array:
        sim = self.env.unwrapped.sim
        a = sim.arms[arm]
        rot = np.asarray(sim.data.site_xmat[a.tip_site], dtype=float).reshape(3, 3)
        tip = np.asarray(sim.data.site_xpos[a.tip_site], dtype=float)
        v_b = rot.T @ (np.cross(omega, tip) + v_track_w)
        w_b = rot.T @ omega
        track_b = rot.T @ v_track_w
        v_port = -self.force_gain * force_b  # relieve the pivot error the tracking leaves
        d = max(depth, 0.003)
        w_b[1] += (track_b[0] - v_port[0]) / d
        w_b[0] += (v_port[1] - track_b[1]) / d
        w_b[2] = 0.0  # no roll on a SHER
        return np.concatenate([v_b, w_b])

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        task = self.env.unwrapped.task
        err = task.view_rotation_needed() - task.trial.eye_rotation_vector()
        omega = self.k * err
        n = float(np.linalg.norm(omega))
        if n > self.max_rate:
            omega *= self.max_rate / n
        sim = self.env.unwrapped.sim
        target = task.trial.target_world()
        off = target - np.asarray(sim.data.site_xpos[sim.arms["right"].tip_site], dtype=float)
        dist = float(np.linalg.norm(off))
        v_track = off / dist * min(self.speed, 4.0 * dist) if dist > 1e-9 else np.zeros(3)
        force = obs["observation.sclera_force"].astype(float)
        state_depth = {a: sim.reading(a).insertion_depth for a in ARMS}
        right = self._arm("right", omega, v_track, force[:2], state_depth["right"])
        left = self._arm("left", omega, np.zeros(3), np.zeros(2), state_depth["left"])
        return np.concatenate([right, left]).astype(np.float32)


def layout_figures(seeds: int) -> list[dict[str, float]]:
    env = make_env(version="v1", safety="off")
    eye = env.sim.params.eye
    port, hov = right_port_eye(eye), hover_radius(eye)
    rows = []
    for seed in range(seeds):
        env.reset(seed=seed)
        layout = env.task.layout
        need = layout.pin_rotation_needed()
        depths = pin_depths(layout, eye, hov)
        d_int = depth_from(port, layout.intersection * hov / layout.radius_m)
        rows.append({"far_deg": math.degrees(max(need.values())),
                     "others_deg": sorted(math.degrees(need[v]) for v in VESSELS)[:3],
                     "depth_min_mm": 1e3 * min(min(depths.values()), d_int),
                     "depth_max_mm": 1e3 * max(max(depths.values()), d_int)})
    env.close()
    return rows


def run(policy_name: str, seeds: list[int], safety: str) -> list[dict[str, Any]]:
    env = make_env(version="v1", safety=safety)
    out = []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy: Any = ScriptedSurgeon() if policy_name == "scripted" else EyeTurner(env)
        t0, done, peak = time.perf_counter(), False, {a: 0.0 for a in ARMS}
        depths: list[float] = []
        while not done:
            obs, _, term, trunc, info = env.step(policy(obs))
            done = term or trunc
            for a in ARMS:
                peak[a] = max(peak[a], float(np.linalg.norm(info["true_sclera_force"][a])))
            if env.task.trial.state.index > 0:  # after the first waypoint (the intersection)
                depths.append(env.sim.reading("right").insertion_depth)
        rep = env.task.report()
        out.append({"seed": seed, "success": info["success"], "time_s": info["time_s"],
                    "progress": rep["progress"], "pins": rep["pins_touched"],
                    "pins_out_of_view": rep["pins_out_of_view"],
                    "view_blocked_ticks": rep["view_blocked_ticks"],
                    "retina_contacts": rep["retina_contacts"],
                    "max_eye_rot_deg": math.degrees(rep["max_eye_rotation_rad"]),
                    "peak_mN": {a: round(1e3 * peak[a]) for a in ARMS},
                    "depth_mm": (round(1e3 * min(depths), 1), round(1e3 * max(depths), 1))
                    if depths else None,
                    "wall_s": time.perf_counter() - t0})
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--safety", default="barrier")
    ap.add_argument("--skip", choices=("none", "scripted", "turner"), default="none")
    args = ap.parse_args()
    rows = layout_figures(args.seeds)
    far = np.array([r["far_deg"] for r in rows])
    span = np.array([r["depth_max_mm"] - r["depth_min_mm"] for r in rows])
    print(f"layouts ({args.seeds} seeds): farthest pin needs {far.min():.1f}-{far.max():.1f} deg "
          f"(mean {far.mean():.1f}, p50 {np.median(far):.1f}); right-tool depth "
          f"{min(r['depth_min_mm'] for r in rows):.1f}-{max(r['depth_max_mm'] for r in rows):.1f}"
          f" mm, span per trial {span.min():.1f}-{span.max():.1f} mm (mean {span.mean():.1f})")
    for r in rows:
        print(f"  far {r['far_deg']:5.1f} deg, others "
              + ", ".join(f"{x:4.1f}" for x in r["others_deg"])
              + f"; depth {r['depth_min_mm']:.1f}-{r['depth_max_mm']:.1f} mm")
    seeds = list(range(args.trials))
    for name in ("scripted", "turner"):
        if args.skip == name:
            continue
        for res in run(name, seeds, args.safety):
            print(name, res)


if __name__ == "__main__":
    main()
