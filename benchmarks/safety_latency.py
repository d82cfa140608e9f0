"""Safety-layer latency per tick for both arms (p50, p99), beside its peers on equal work.

Inputs are the states and nominal commands of a real closed-loop trial (the scripted surgeon,
barrier mode), replayed through a fresh SafetyLayer. Peers, measured in the same run:
  - the same QPs (built once, the barrier rows included) solved through qpsolvers.solve_qp by
    each installed backend, one arm: the solve alone;
  - mink's solve_ik for one 5-DoF SHER arm (the same MJCF, sleeve removed) with configuration
    and velocity limits and one frame task: a QP-based differential-IK step, one arm.
Target (DESIGN.md section 6): p99 <= 100 us for both arms. Two p99s are printed: over every
timed tick (what this machine gave, its interruptions included), and over the per-tick median of
the replays (the replay is deterministic, so a tick slow in one replay only was slowed by the
host; the script also says whether any tick was slow in every replay).

    .venv/bin/python benchmarks/safety_latency.py
"""

from __future__ import annotations

import gc
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import line, machine, pct  # noqa: E402

from sherlearn.params import CONTROL_DT_S  # noqa: E402


@dataclass(frozen=True)
class Reading:
    q: np.ndarray
    sclera_force: np.ndarray
    insertion_depth: float
    force_stamp_s: float
    joint_stamp_s: float
    tip_pose: np.ndarray
    tip_force: np.ndarray
    tip_stamp_s: float


def record_inputs(seed: int = 0) -> list[tuple[np.ndarray, dict[str, Reading], float]]:
    from sherlearn.env.factory import make_env
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env()
    pol = ScriptedSurgeon()
    obs, _ = env.reset(seed=seed)
    out = []
    while True:
        r = {a: env.sim.reading(a) for a in ("right", "left")}
        readings = {a: Reading(x.q.copy(), x.sclera_force.copy(), x.insertion_depth,
                               x.force_stamp_s, x.joint_stamp_s, x.tip_pose.copy(),
                               x.tip_force.copy(), x.tip_stamp_s) for a, x in r.items()}
        act = pol(obs)
        out.append((act.astype(float), readings, env.sim.time_s))
        obs, _, term, trunc, _ = env.step(act)
        if term or trunc:
            return out


def time_layer(inputs, repeats: int = 3) -> np.ndarray:
    from sherlearn.safety import SafetyLayer

    samples = []
    for _ in range(repeats):
        layer = SafetyLayer("barrier", CONTROL_DT_S)
        gc.disable()
        for nominal, readings, t in inputs:
            t0 = time.perf_counter()
            layer.tick(nominal, readings, t)
            samples.append(time.perf_counter() - t0)
        gc.enable()
    return np.array(samples)


def build_qps(inputs):
    """The right arm's QPs, exactly as the layer builds them (barrier mode), copied from its
    buffers when it solves them."""
    from sherlearn.safety import SafetyLayer
    from sherlearn.safety.qp import JointQP

    layer = SafetyLayer("barrier", CONTROL_DT_S)
    arm = layer.arms["right"]
    built = []
    solve = arm._solve

    def spy(rows: int):
        b = arm._buf
        built.append(JointQP(b.P.copy(), b.c.copy(), b.G[:rows].copy(),
                             b.upper[5 : 5 + rows].copy(), b.lower[:5].copy(),
                             b.upper[:5].copy()))
        return solve(rows)

    arm._solve = spy
    for nominal, readings, t in inputs:
        layer.tick(nominal, readings, t)
    return built


def time_solvers(qps) -> dict[str, np.ndarray]:
    import qpsolvers

    from sherlearn.safety.qp import NO_LOWER, solve_daqp, solve_joint_qp

    res = {"daqp (direct, ours)": []}
    for p in qps:  # the layer's call: bounds and rows in one vector, from its buffers
        m = p.h.shape[0]
        upper, lower = np.concatenate((p.ub, p.h)), np.concatenate((p.lb, np.full(m, NO_LOWER)))
        sense = np.zeros(5 + m, dtype=np.intc)
        t0 = time.perf_counter()
        solve_daqp(p.P, p.q, p.G, upper, lower, sense)
        res["daqp (direct, ours)"].append(time.perf_counter() - t0)
    for name in qpsolvers.available_solvers:
        key = f"qpsolvers:{name}"
        res[key] = []
        for p in qps:
            t0 = time.perf_counter()
            solve_joint_qp(p, key)
            res[key].append(time.perf_counter() - t0)
    return {k: np.array(v) for k, v in res.items()}


def time_mink(n: int = 2000) -> np.ndarray | None:
    try:
        import mink
        import mujoco
    except ImportError:
        return None
    from sherlearn.robot.sim.pair import scene_path

    spec = mujoco.MjSpec.from_file(str(scene_path().parent / "sher.xml"))
    spec.delete(spec.body("sleeve_ins"))
    for j in spec.joints:
        j.limited = True
    model = spec.compile()
    conf = mink.Configuration(model)
    task = mink.FrameTask("tip", "site", position_cost=1.0, orientation_cost=0.1)
    limits = [mink.ConfigurationLimit(model),
              mink.VelocityLimit(model, {n_: v for n_, v in zip(
                  ["x", "y", "z", "yaw", "pitch"], [0.012] * 3 + [0.5236] * 2, strict=True)})]
    rng = np.random.default_rng(0)
    samples = []
    for _ in range(n):
        conf.update(rng.uniform(-0.2, 0.2, 5) * np.array([0.05, 0.05, 0.05, 0.5, 0.5]))
        target = conf.get_transform_frame_to_world("tip", "site")
        task.set_target(target)
        t0 = time.perf_counter()
        mink.solve_ik(conf, [task], CONTROL_DT_S, "daqp", limits=limits)
        samples.append(time.perf_counter() - t0)
    return np.array(samples)


def main() -> int:
    print(f"machine: {machine()}")
    inputs = record_inputs()
    repeats = 5
    lat = time_layer(inputs, repeats=repeats)
    p50, p99 = pct(lat, 50), pct(lat, 99)
    print(f"safety layer, both arms, {len(lat)} ticks: p50 {p50:.1f} us, p99 {p99:.1f} us "
          f"(target p99 <= 100 us)")
    # The replay is deterministic: tick i runs the same code with the same data in every
    # replay, so the median of its replays drops what the host did to one of them (timer
    # interrupts, other processes, the VM), and what is left is the code's own tail.
    per_tick = np.median(lat.reshape(repeats, len(inputs)), axis=0)
    print(f"per-tick median over {repeats} replays: p99 {pct(per_tick, 99):.1f} us, max "
          f"{per_tick.max() * 1e6:.0f} us; raw ticks over 100 us: {(lat > 1e-4).sum()} of "
          f"{len(lat)}, none of them slow in every replay: "
          f"{not np.any((lat.reshape(repeats, -1) > 1e-4).all(axis=0))}")
    solves = time_solvers(build_qps(inputs))
    ours = solves.pop("daqp (direct, ours)")
    for name, s in solves.items():
        print(line(f"QP solve p50, one arm, vs {name}", pct(ours, 50), pct(s, 50), "us", name))
    mink_s = time_mink()
    if mink_s is None:
        print("mink not installed: pip install mink for the IK peer")
    else:
        print(line("one-arm step p50 (our layer per arm vs mink.solve_ik)", p50 / 2,
                   pct(mink_s, 50), "us", "mink.solve_ik, 5-DoF, config+velocity limits"))
        print(line("one-arm step p99 (our layer per arm vs mink.solve_ik)", p99 / 2,
                   pct(mink_s, 99), "us", "mink.solve_ik"))
        print(line("both-arm tick p50 vs two mink.solve_ik calls", p50, 2 * pct(mink_s, 50), "us",
                   "mink.solve_ik x 2 arms"))
    print(line("both-arm tick p99 vs target", p99, 100.0, "us", "DESIGN.md target 100 us"))
    print(line(f"both-arm tick p99, per-tick median of {repeats} replays, vs target",
               pct(per_tick, 99), 100.0, "us", "DESIGN.md target 100 us"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
