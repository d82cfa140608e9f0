"""The ROS backend's parts that need no roscore: config, message mapping, watchdog, no bypass,
and an unreachable master failing fast."""

from __future__ import annotations

import ast
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sherlearn.errors import ConfigError, RobotConnectionError, SafetyBypassError
from sherlearn.ros.config import ArmTopics, RosPairConfig, default_topics
from sherlearn.ros.watchdog import Watchdog

ROOT = Path(__file__).resolve().parents[1]


def has_rospy() -> bool:
    try:
        import rospy  # noqa: F401
    except ImportError:
        return False
    return True


needs_rospy = pytest.mark.skipif(not has_rospy(), reason="rospy not installed "
                                 "(bash scripts/ros_setup.sh)")


def test_import_sherlearn_does_not_import_rospy() -> None:
    code = ("import sys, sherlearn, sherlearn.ros, sherlearn.ros.config, sherlearn.robot_factory,"
            " sherlearn.importers; print('rospy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "False"


def test_default_topics_are_the_jhu_names() -> None:
    t = default_topics()
    assert t["right"].pose == "/eye_robot/FrameEE"
    assert t["right"].linear_cmd == "/eyerobot2/desiredTipVelocities"
    assert t["right"].angular_cmd == "/eyerobot2/desiredTipVelocitiesAngular"
    assert t["left"].pose == "/SHER20/eye_robot/FrameEE"


def test_config_is_validated_at_construction() -> None:
    with pytest.raises(ConfigError, match="command_frame.*body, base"):
        ArmTopics(command_frame="tool")
    with pytest.raises(ConfigError, match="force_scale_n"):
        ArmTopics(force_scale_n=0.0)
    with pytest.raises(ConfigError, match="stale_after_s"):
        RosPairConfig(stale_after_s=0.005)
    with pytest.raises(ConfigError, match="master_uri"):
        RosPairConfig(master_uri="127.0.0.1:11311")


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_watchdog_trips_on_stale_readings_and_zeroes() -> None:
    clock, zeros = FakeClock(), []
    wd = Watchdog(["right/joints", "left/joints"], 0.1, 0.1, 0.5, lambda: zeros.append(clock.t),
                  clock=clock)
    wd.feed("right/joints", 0.0)
    wd.feed("left/joints", 0.0)
    wd.arm()
    clock.t = 0.09
    wd.commanded(0.09, nonzero=True)
    assert wd.check(clock.t) is None
    wd.feed("right/joints", 0.09)
    clock.t = 0.11
    wd.commanded(0.11, nonzero=True)
    reason = wd.check(clock.t)
    assert reason is not None and "left/joints" in reason and "100 ms" in reason
    assert zeros == [0.11] and wd.trip_s == 0.11
    assert wd.check(0.2) == reason  # latched
    wd.clear()
    assert wd.fault is None


def test_watchdog_gives_a_stalled_loop_grace_instead_of_tripping() -> None:
    clock, zeros = FakeClock(), []
    wd = Watchdog(["right/joints"], 0.1, 0.1, 0.5, lambda: zeros.append(clock.t), clock=clock)
    wd.feed("right/joints", 0.0)
    wd.arm()
    wd.commanded(0.0, nonzero=True)
    clock.t = 0.6  # the loop stalled (e.g. a dataset save); readings not processed either
    assert wd.check(clock.t) is None and zeros  # zeroed by the command timeout, no trip
    wd.commanded(0.6, nonzero=False)  # the loop resumes
    clock.t = 0.65
    assert wd.check(clock.t) is None  # grace from the resume
    wd.commanded(0.68, nonzero=False)
    clock.t = 0.71
    assert "right/joints" in (wd.check(clock.t) or "")  # still nothing: the robot is gone


def test_watchdog_zeroes_an_idle_command_without_tripping() -> None:
    clock, zeros = FakeClock(), []
    wd = Watchdog([], 0.1, 0.1, 0.5, lambda: zeros.append(clock.t), clock=clock)
    wd.commanded(0.0, nonzero=True)
    clock.t = 0.15
    assert wd.check(clock.t) is None and zeros == [0.15] and wd.fault is None
    assert wd.check(0.3) is None and zeros == [0.15]  # once


def test_watchdog_trips_on_a_silent_master() -> None:
    clock, zeros = FakeClock(), []
    wd = Watchdog([], 0.1, 0.1, 0.5, lambda: zeros.append(1), master_probe=lambda: None,
                  clock=clock)
    clock.t = 0.6
    assert "master" in (wd.check(clock.t) or "") and zeros


def test_client_publishes_commands_only_from_a_verified_command() -> None:
    """RosPair._publish (the only publisher of commands) is called only by apply (after
    verify) and _publish_zero."""
    tree = ast.parse((ROOT / "sherlearn/ros/backend.py").read_text())
    callers = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef):
            for node in ast.walk(fn):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                        and node.func.attr == "_publish"):
                    callers.add(fn.name)
    assert callers == {"apply", "_publish_zero"}
    from sherlearn.ros.backend import RosPair

    pair = RosPair.__new__(RosPair)
    zeros = []
    pair._publish_zero = lambda: zeros.append(1)  # type: ignore[method-assign]
    with pytest.raises(SafetyBypassError):
        RosPair.apply(pair, {"right": np.ones(5), "left": np.ones(5)})  # type: ignore[arg-type]
    assert zeros == [1]


@needs_rospy
def test_messages_round_trip_in_si() -> None:
    from sherlearn.ros import msgs

    rng = np.random.default_rng(0)
    for frame in ("body", "base"):
        t = ArmTopics(command_frame=frame)
        g = np.eye(4)
        g[:3, :3] = msgs.quat_to_rot(*rng.normal(size=4))
        g[:3, 3] = [0.01, -0.02, 0.03]
        np.testing.assert_allclose(msgs.read_pose(msgs.make_pose(g, t), t), g, atol=1e-12)
        f, depth = msgs.split_sclera(msgs.read_force(msgs.make_force(np.array([0.1, -0.2]), t,
                                                                     0.015), t), t)
        np.testing.assert_allclose(f, [0.1, -0.2])
        assert depth == pytest.approx(0.015)
        tw = rng.normal(size=6)
        cmd = msgs.make_command(msgs.body_to_command(tw, g[:3, :3], t), t)
        assert [topic for topic, _ in cmd] == [t.linear_cmd, t.angular_cmd]
        assert cmd[0][1].x == pytest.approx(msgs.body_to_command(tw, g[:3, :3], t)[0] * 1e3)
        back = msgs.command_to_body(msgs.read_command(cmd[0][1], cmd[1][1], t), g[:3, :3], t)
        np.testing.assert_allclose(back, tw, atol=1e-12)


@needs_rospy
def test_unreachable_master_is_a_clear_error_within_the_timeout() -> None:
    from sherlearn.ros.backend import RosPair
    from sherlearn.ros.node import free_port

    uri = f"http://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    with pytest.raises(RobotConnectionError, match=rf"no ROS master answered at {uri} within 1.0 s"):
        RosPair(master_uri=uri, connect_timeout_s=1.0)
    assert time.monotonic() - t0 < 3.0


@needs_rospy
def test_standin_without_master_exits_2_with_one_line(tmp_path: Path) -> None:
    from sherlearn.ros.node import free_port

    uri = f"http://127.0.0.1:{free_port()}"
    out = subprocess.run([sys.executable, "-m", "sherlearn", "standin", "--master-uri", uri],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("sherlearn standin: error: no ROS "
                                                          "master answered")
