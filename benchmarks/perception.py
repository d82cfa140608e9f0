"""The microscope vision step's cost and accuracy on v1 expert episodes.

Per frame: the render (``backend.render("microscope", H, W)``), the detector (labels, the
current pin, the intersection) and the whole tracker update (detector included), in ms (median
and p90; wall time and this thread's CPU time, with the load average: on a shared 2-core box
the wall time measures the neighbours). Accuracy
against the simulator's truth (MuJoCo's segmentation render and the sites' projections through
the camera model): pin centres (unoccluded pins wholly inside the field), the intersection, the
vessel pixels' precision and recall; and the tracker's agreement with the privileged waypoint
(the direction of ``target_dx/dy/dz`` projected into the image, where it is > 3 px away).

    MUJOCO_GL=egl python benchmarks/perception.py --seeds 1 2 3
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from sherlearn.env.factory import make_env
from sherlearn.features import state_index
from sherlearn.perception.colour import COLOURS
from sherlearn.robot.sim.pair import VESSELS
from sherlearn.teleop.expert import ScriptedExpert

TIP = state_index("right_tip_px")
TARGET = state_index("target_dx")


def segmentation(env: Any) -> Any:
    import mujoco

    vs = env.vision
    seg = mujoco.Renderer(env.backend.model, vs.config.height, vs.config.width)
    seg.enable_segmentation_rendering()
    return seg


def truth_uv(env: Any, world: np.ndarray) -> np.ndarray:
    return np.asarray(env.vision.camera.project(env.backend.world_to_base("right", world)))


def pin_errors(env: Any, seg: Any, labels: np.ndarray) -> list[float]:
    """Detected minus true pin centre [px], per unoccluded pin inside the field."""
    import mujoco

    sim, det = env.backend, env.vision.tracker.detector
    seg.update_scene(sim.data, camera="microscope")
    ids = seg.render()
    out = []
    h, w = labels.shape
    for k, v in enumerate(VESSELS):
        site = int(sim.pin_sites[k])
        uv = truth_uv(env, sim.data.site_xpos[site])
        r_px = sim.model.site_size[site, 0] * env.vision.tracker.px_per_mm * 1e3
        if np.hypot(uv[0] - w / 2, uv[1] - h / 2) > min(h, w) / 2 - r_px - 1:
            continue
        mine = (ids[..., 0] == site) & (ids[..., 1] == int(mujoco.mjtObj.mjOBJ_SITE))
        if mine.sum() < 0.9 * np.pi * r_px**2:
            continue  # occluded
        blob = det.pin(labels, v)
        out.append(np.inf if blob is None else float(np.hypot(*(blob.uv - uv))))
    return out


def vessel_scores(env: Any, seg: Any, labels: np.ndarray) -> tuple[int, int, int]:
    """(true positives, detected, true) vessel+pin pixels over all colours."""
    m = env.backend.model
    ids = seg.render()
    tp = det = tru = 0
    for k, v in enumerate(COLOURS):
        rgba = m.site_rgba[m.site(f"pin_{v}").id]
        geoms = [g for g in range(m.ngeom) if np.allclose(m.geom_rgba[g], rgba)]
        true = np.isin(ids[..., 0], geoms) & (ids[..., 1] == 5)  # mjOBJ_GEOM
        true |= (ids[..., 0] == m.site(f"pin_{v}").id) & (ids[..., 1] == 6)  # mjOBJ_SITE
        mine = labels == k + 1
        tp, det, tru = tp + int((true & mine).sum()), det + int(mine.sum()), tru + int(true.sum())
    return tp, det, tru


def episode(seed: int, stats: dict[str, list[float]]) -> None:
    env = make_env(version="v1")
    vs, seg = env.vision, None
    obs, info = env.reset(seed=seed)
    seg = segmentation(env)
    pol = ScriptedExpert(control_dt_s=env.control_dt_s)
    pol.reset()
    det = vs.tracker.detector
    for t in range(1, 12001):
        obs, _, term, trunc, info = env.step(pol(obs))
        if t % vs.every:
            continue
        t0, c0 = time.perf_counter(), time.thread_time()
        frame = env.backend.render("microscope", vs.config.height, vs.config.width)
        t1, c1 = time.perf_counter(), time.thread_time()
        labels = det.labels(frame)
        det.intersection(labels, vs.tracker.state.intersection)
        det.pin(labels, vs.tracker.state.order[min(vs.tracker.state.vessel, 3)])
        t2, c2 = time.perf_counter(), time.thread_time()
        stats["render"].append((t1 - t0) * 1e3)
        stats["render_cpu"].append((c1 - c0) * 1e3)
        stats["detect"].append((t2 - t1) * 1e3)
        stats["detect_cpu"].append((c2 - c1) * 1e3)
        stats["track"].append(vs.tracker.last_update_ms)
        stats["track_cpu"].append(vs.tracker.last_update_cpu_ms)
        if t % (vs.every * 10) == 0:
            stats["pin_px"] += pin_errors(env, seg, labels)
            uv = truth_uv(env, env.backend.data.site_xpos[env.backend.intersection_site])
            got = det.intersection(labels)
            if got is not None:
                stats["inter_px"].append(float(np.hypot(*(got.uv - uv))))
            stats["vessel"].append(vessel_scores(env, seg, labels))  # type: ignore[arg-type]
        state = obs["observation.state"].astype(float)
        tip, ahead = state[TIP:TIP + 3], state[TARGET:TARGET + 3]
        a, b = vs.camera.project(np.stack([tip, tip + ahead]))
        want, got_v = b - a, obs["observation.vision"][:2].astype(float) * vs.config.width
        if np.hypot(*want) > 3.0:
            cos = float(want @ got_v) / (np.hypot(*want) * np.hypot(*got_v) + 1e-12)
            stats["agree"].append(float(cos > 0.5))
        if term or trunc:
            break
    stats["success"].append(float(info["success"]))
    stats["done"].append(float(obs["observation.vision"][9]))
    seg.close()
    env.close()


def report(stats: dict[str, list[float]], px_per_mm: float) -> None:
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (wall time suffers "
          "from the load; CPU time = this thread's)")
    for key in ("render", "detect", "track"):
        a, c = np.asarray(stats[key]), np.asarray(stats[key + "_cpu"])
        print(f"{key:7s} ms per frame: wall median {np.median(a):.2f} p90 "
              f"{np.percentile(a, 90):.2f}; CPU median {np.median(c):.2f} p90 "
              f"{np.percentile(c, 90):.2f}  (n={len(a)})")
    pins = np.asarray(stats["pin_px"])
    ok = pins[np.isfinite(pins)]
    print(f"pin centre error: median {np.median(ok):.2f} px ({np.median(ok) / px_per_mm:.3f} mm),"
          f" max {ok.max():.2f} px ({ok.max() / px_per_mm:.3f} mm); missed {np.sum(~np.isfinite(pins))}"
          f"/{len(pins)} unoccluded pins")
    inter = np.asarray(stats["inter_px"])
    print(f"intersection error: median {np.median(inter):.2f} px, p90 {np.percentile(inter, 90):.2f}"
          f" px ({np.percentile(inter, 90) / px_per_mm:.3f} mm)")
    tp, det, tru = np.asarray(stats["vessel"]).sum(axis=0)
    print(f"vessel pixels: precision {tp / det:.3f}, recall {tp / tru:.3f}")
    print(f"target direction agrees with the privileged waypoint's (cos > 0.5) on "
          f"{100 * np.mean(stats['agree']):.1f} % of frames; success {stats['success']}, "
          f"vessels_done at the end {stats['done']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args()
    keys = ("render", "detect", "track", "render_cpu", "detect_cpu", "track_cpu", "pin_px", "inter_px", "vessel", "agree", "success",
            "done")
    stats: dict[str, list[float]] = {k: [] for k in keys}
    for seed in args.seeds:
        episode(seed, stats)
    env = make_env(version="v1")
    report(stats, env.vision.tracker.px_per_mm)
    env.close()


if __name__ == "__main__":
    main()
