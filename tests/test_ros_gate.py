"""The robot side's own limits (sherlearn.robot.ros.gate): speed and sclera force, on the gate's
arithmetic and on the simulated pair driven through the gate as the stand-in drives it."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from sherlearn.kinematics import SherKinematics
from sherlearn.params import ROBOTS
from sherlearn.robot.ros import auth
from sherlearn.robot.ros.config import default_topics
from sherlearn.robot.ros.gate import CommandGate, RobotLimits, apply_limits, port_velocity

KEY = bytes(range(32))
KIN = SherKinematics.from_params(ROBOTS["right"])
LIM = RobotLimits.for_arm("right")


def msg() -> NS:
    v3 = lambda: NS(x=0.0, y=0.0, z=0.0)  # noqa: E731
    return NS(header=NS(seq=0, stamp=NS(secs=0, nsecs=0), frame_id=""),
              twist=NS(linear=v3(), angular=v3()))


def test_port_velocity_is_the_barriers_port_map() -> None:
    from sherlearn.safety.qp import port_map

    rng = np.random.default_rng(0)
    for _ in range(20):
        tw, d = rng.normal(size=6), float(rng.uniform(0, 0.02))
        np.testing.assert_allclose(port_velocity(tw, d), port_map(d) @ tw, atol=1e-15)


def test_an_over_fast_command_is_slowed_to_the_speed_limits_direction_kept() -> None:
    rng = np.random.default_rng(1)
    q = np.zeros(5)
    jac = KIN.body_jacobian(q)
    for _ in range(200):
        qd_wish = rng.normal(size=5) * LIM.qd_max * rng.uniform(0.2, 8.0)
        tw = jac @ qd_wish  # a twist the robot can make
        out = apply_limits(jac, tw, np.zeros(2), 0.01, LIM)
        assert np.all(np.abs(out.qd) <= LIM.qd_max * (1 + 1e-9))
        over = float(np.max(np.abs(qd_wish) / LIM.qd_max))
        assert out.scale == pytest.approx(min(1.0, 1.0 / over))
        np.testing.assert_allclose(out.twist_b, tw * out.scale, atol=1e-12)  # same direction
        assert out.reason == ("speed" if over > 1 else "")


def test_above_the_sclera_limit_a_push_stops_and_easing_runs() -> None:
    jac = KIN.body_jacobian(np.zeros(5))
    push = np.array([0.004, 0, 0, 0, 0, 0])  # 4 mm/s along {B} x
    f_hi = np.array([0.13, 0.0])  # 130 mN along x
    stop = apply_limits(jac, push, f_hi, 0.01, LIM)
    assert stop.reason == "sclera force" and not np.any(stop.qd)
    ease = apply_limits(jac, -push, f_hi, 0.01, LIM)
    assert ease.reason == "" and np.any(ease.qd)
    below = apply_limits(jac, push, np.array([0.11, 0.0]), 0.01, LIM)
    assert below.reason == "" and np.any(below.qd)
    unknown = apply_limits(jac, -push, f_hi, math.nan, LIM)
    assert unknown.reason == "sclera force"  # depth unknown: no way to tell easing, stop
    bad = apply_limits(jac, push, np.array([math.nan, 0.0]), 0.01, LIM)
    assert bad.reason == "readings" and not np.any(bad.qd)


def test_the_gate_runs_only_fresh_signed_commands() -> None:
    t = default_topics()["right"]
    now = [100.0]
    gate = CommandGate("right", t, KEY, clock=lambda: now[0])
    jac = KIN.body_jacobian(np.zeros(5))
    forged = auth.Signer(b"x" * 32, gate.topic).sign(np.array([12.0, 0, 0, 0, 0, 0]), msg())
    assert not gate.receive(forged).ok
    assert gate.command(now[0], jac, np.eye(3), np.zeros(2), 0.01).reason == "no command"
    ok = auth.Signer(KEY, gate.topic).sign(np.array([50.0, 0, 0, 0, 0, 0]), msg())  # 50 mm/s
    assert gate.receive(ok).ok
    out = gate.command(now[0], jac, np.eye(3), np.zeros(2), 0.01)
    assert out.reason == "speed" and np.max(np.abs(out.qd) / LIM.qd_max) == pytest.approx(1.0)
    now[0] += 0.11  # held no longer than command_timeout_s
    assert gate.command(now[0], jac, np.eye(3), np.zeros(2), 0.01).reason == "no command"


def drive(sim: object, gate: CommandGate, twist_mm: list[float], ticks: int) -> list[float]:
    """Push the right arm with freshly signed commands through the gate, as the stand-in does."""
    from sherlearn.params import ARMS

    signer = auth.Signer(KEY, gate.topic)
    forces = []
    for _ in range(ticks):
        gate.receive(signer.sign(np.array(twist_mm), msg()))
        r = sim.reading("right")  # type: ignore[attr-defined]
        lim = gate.command(gate._clock(), KIN.body_jacobian(r.q), r.tip_pose[:3, :3],
                           r.sclera_force, r.insertion_depth)
        sim._drive({a: lim.qd if a == "right" else np.zeros(5) for a in ARMS})  # type: ignore[attr-defined]
        forces.append(float(np.hypot(*sim.reading("right").sclera_force)))  # type: ignore[attr-defined]
    return forces


@pytest.mark.parametrize("direction", [(1, 0), (0, 1), (-1, 0), (0, -1)])
def test_a_signed_push_on_the_simulated_eye_stops_at_the_sclera_limit(
        direction: tuple[int, int]) -> None:
    """12 mm/s sideways (the speed limit), signed with the client's key, for 3 s: without the
    robot-side limit the sclera force passes 0.5 N (2.5 N measured); with it the arm stops once
    its reading passes 120 mN. The limit acts on the reading, so the force ends above it by what
    one tick at full speed and the servo's stop add: 12 mN measured, 15 mN allowed."""
    from sherlearn.robot.sim.pair import SimPair

    t = default_topics()["right"]
    push = [12.0 * direction[0], 12.0 * direction[1], 0.0, 0.0, 0.0, 0.0]
    peaks = {}
    for name, limit_n in (("gate", LIM.sclera_limit_n), ("no force limit", 1e9)):
        sim = SimPair()
        sim.reset(seed=0)
        gate = CommandGate("right", t, KEY, RobotLimits.for_arm("right", sclera_limit_n=limit_n))
        peaks[name] = max(drive(sim, gate, push, 300))
    assert peaks["no force limit"] > 0.5, peaks
    print(f"\npush {direction}: peak sclera force {peaks['gate'] * 1e3:.1f} mN through the gate, "
          f"{peaks['no force limit'] * 1e3:.0f} mN without its force limit")
    assert LIM.sclera_limit_n < peaks["gate"] < LIM.sclera_limit_n + 0.015, peaks
