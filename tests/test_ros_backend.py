"""The ROS backend's parts that need no roscore: config, message mapping, watchdog, no bypass,
and an unreachable master failing fast."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sherlearn.errors import ConfigError, RobotConnectionError, SafetyBypassError
from sherlearn.robot.ros.config import ArmTopics, RosPairConfig, default_topics
from sherlearn.robot.ros.watchdog import Watchdog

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
    code = ("import sys, sherlearn, sherlearn.robot.ros, sherlearn.robot.ros.config, sherlearn.env.factory,"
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


def test_a_loop_stall_does_not_restart_the_readings_age() -> None:
    """The loop and the readings stall together (0.6 s); the loop resumes with nothing fresh.
    Ages are now - stamp: the first check after the resume trips (the old watchdog gave the
    resumed loop a fresh 100 ms, and passed joints 0.50-0.595 s old)."""
    clock, zeros = FakeClock(), []
    wd = Watchdog(["right/joints", "right/sclera_force"], 0.1, 0.1, 0.5,
                  lambda: zeros.append(clock.t), clock=clock)
    wd.feed("right/joints", 0.0)
    wd.feed("right/sclera_force", 0.0)
    wd.arm()
    wd.commanded(0.0, nonzero=True)
    clock.t = 0.55  # stalled: the command timeout zeroed the robots, no trip while silent
    assert wd.check(clock.t) is None and zeros == [0.55] and wd.fault is None
    assert [c for c, _ in wd.too_old(clock.t)] == ["right/joints", "right/sclera_force"]
    clock.t = 0.6
    wd.commanded(0.6, nonzero=False)  # the loop resumes; no reading came
    reason = wd.check(clock.t)
    assert reason is not None and "right/joints 600 ms" in reason and wd.trip_s == 0.6
    wd.clear()
    wd.feed("right/joints", 0.62)  # fresh joints, old force: still too old
    wd.commanded(0.63, nonzero=False)
    clock.t = 0.63
    assert "right/sclera_force 630 ms" in (wd.check(clock.t) or "")


def test_apply_publishes_nothing_but_zero_on_readings_older_than_the_bound() -> None:
    """Whatever the watchdog thread did, apply checks the ages just before publishing."""
    from sherlearn.robot.ros.backend import RosPair

    clock, published, zeros = FakeClock(), [], []
    pair = RosPair.__new__(RosPair)
    pair.watchdog = Watchdog(["right/joints"], 0.1, 0.1, 0.5, lambda: zeros.append(clock.t),
                             clock=clock)
    pair._now = clock  # type: ignore[method-assign]
    pair._publish = published.append  # type: ignore[method-assign, assignment]
    pair._publish_zero = lambda: zeros.append(clock.t)  # type: ignore[method-assign]
    pair.watchdog.feed("right/joints", 0.0)
    pair.watchdog.arm()
    clock.t = 0.101
    RosPair._publish_checked(pair, {"right": np.ones(6)})
    assert published == [] and zeros and "right/joints 101 ms" in (pair.watchdog.fault or "")
    pair.watchdog.clear()
    pair.watchdog.feed("right/joints", 0.1)
    RosPair._publish_checked(pair, {"right": np.ones(6)})
    assert len(published) == 1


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
    """RosPair._publish (the only publisher of commands, which signs them) is called only by
    _publish_checked, which apply alone calls after verify, and by _publish_zero."""
    tree = ast.parse((ROOT / "sherlearn/robot/ros/backend.py").read_text())

    def callers(name: str) -> set[str]:
        out = set()
        for fn in ast.walk(tree):
            if isinstance(fn, ast.FunctionDef):
                for node in ast.walk(fn):
                    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                            and node.func.attr == name):
                        out.add(fn.name)
        return out

    assert callers("_publish") == {"_publish_checked", "_publish_zero"}
    assert callers("_publish_checked") == {"apply"}
    assert callers("sign") == {"_publish"}
    from sherlearn.robot.ros.backend import RosPair

    pair = RosPair.__new__(RosPair)
    zeros = []
    pair._publish_zero = lambda: zeros.append(1)  # type: ignore[method-assign]
    with pytest.raises(SafetyBypassError):
        RosPair.apply(pair, {"right": np.ones(5), "left": np.ones(5)})  # type: ignore[arg-type]
    assert zeros == [1]


@needs_rospy
def test_messages_round_trip_in_si() -> None:
    from sherlearn.robot.ros import msgs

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
def test_unreachable_master_is_a_clear_error_within_the_timeout(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from sherlearn.robot.ros.backend import RosPair
    from sherlearn.robot.ros.node import free_port

    monkeypatch.setenv("SHERLEARN_ROS_KEY", "00" * 32)

    uri = f"http://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    with pytest.raises(RobotConnectionError, match=rf"no ROS master answered at {uri} within 1.0 s"):
        RosPair(master_uri=uri, connect_timeout_s=1.0)
    assert time.monotonic() - t0 < 3.0


@needs_rospy
def test_standin_without_master_exits_2_with_one_line(tmp_path: Path) -> None:
    from sherlearn.robot.ros.node import free_port

    uri = f"http://127.0.0.1:{free_port()}"
    out = subprocess.run([sys.executable, "-m", "sherlearn", "standin", "--master-uri", uri,
                          "--key-file", str(tmp_path / "key")],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("sherlearn standin: error: no ROS "
                                                          "master answered")
    assert not (tmp_path / "key").exists()  # the key is made only once the master answered


def test_every_reading_the_client_uses_has_an_age() -> None:
    """joint_stamp_s is the older of the joints' and the pose's stamps; the pose and the tip
    force are watched channels when their topics are configured, and left out (forward
    kinematics; NaN tip force) when not."""
    from dataclasses import replace

    from sherlearn.kinematics import SherKinematics
    from sherlearn.params import ARMS, ROBOTS
    from sherlearn.robot.ros.backend import RosPair

    pair = RosPair.__new__(RosPair)
    pair.config = RosPairConfig(master_uri="http://127.0.0.1:1")
    pair.kin = {a: SherKinematics.from_params(ROBOTS[a]) for a in ARMS}
    q = np.zeros(5)
    pair._latest = {"right": {"joints": (1.0, q, q), "sclera_force": (0.9, np.zeros(2), 0.01),
                              "pose": (0.7, np.eye(4))}, "left": {}}
    r = pair._reading("right")
    assert (r.joint_stamp_s, r.force_stamp_s) == (0.7, 0.9)
    assert RosPair._channels(pair.config.topics["right"]) == ("joints", "sclera_force", "pose",
                                                               "tip_force")
    assert pair._reading("left").joint_stamp_s == -np.inf  # nothing yet: stale
    no_pose = replace(pair.config.topics["right"], pose="", tip_force="")
    pair.config = replace(pair.config, topics={"right": no_pose, "left": no_pose})
    r = pair._reading("right")
    assert r.joint_stamp_s == 1.0
    np.testing.assert_allclose(r.tip_pose, pair.kin["right"].forward(q))
    assert RosPair._channels(no_pose) == ("joints", "sclera_force")


def test_ros_addresses_default_to_loopback() -> None:
    from sherlearn.robot.ros.node import node_address

    assert node_address("http://127.0.0.1:11311", {}) == "127.0.0.1"
    assert node_address("http://localhost:11311", {}) == "127.0.0.1"
    assert node_address("http://10.0.0.5:11311", {"ROS_IP": "10.0.0.7"}) == "10.0.0.7"
    assert node_address("http://127.0.0.1:11311", {"ROS_HOSTNAME": "localhost"}) == "127.0.0.1"
    with pytest.raises(ConfigError, match="ROS_IP=127.0.0.1 is loopback but the ROS master "
                       "http://10.0.0.5:11311 is on another machine"):
        node_address("http://10.0.0.5:11311", {"ROS_IP": "127.0.0.1"})
    with pytest.raises(ConfigError, match="ROS_HOSTNAME=no-such-host.invalid does not resolve"):
        node_address("http://10.0.0.5:11311", {"ROS_HOSTNAME": "no-such-host.invalid"})
    with pytest.raises(ConfigError, match="ROS_IPV6=on is not supported"):
        node_address("http://127.0.0.1:11311", {"ROS_IPV6": "on"})


def test_a_remote_master_binds_the_interface_that_routes_to_it() -> None:
    """No ROS_IP named and a master elsewhere: this machine's own address on the master's
    route, never 0.0.0.0 (every interface) nor loopback."""
    import socket

    from sherlearn.robot.ros.node import node_address

    addr = node_address("http://192.0.2.200:11311", {})  # TEST-NET-1: routed, never answered
    assert addr not in ("0.0.0.0", "") and not addr.startswith("127.")
    with socket.socket() as s:
        s.bind((addr, 0))  # an address of this machine


@needs_rospy
def test_rospy_binds_only_the_chosen_address() -> None:
    """rospy binds 0.0.0.0 for any non-loopback ROS_IP; ensure_node makes it bind one address."""
    code = ("import rosgraph.network as n; from sherlearn.robot.ros.node import _bind_only; "
            "print(n.get_bind_address()); _bind_only('10.1.2.3'); print(n.get_bind_address())")
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_IP", "ROS_HOSTNAME")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True, env={**env, "ROS_IP": "10.1.2.3"})
    assert out.stdout.split() == ["0.0.0.0", "10.1.2.3"]
