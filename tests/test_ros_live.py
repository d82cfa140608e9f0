"""The whole real path against a real ``roscore`` and the stand-in node (no robot needed).

Each test starts its own roscore on a free port (ROS_HOME in a temporary folder) and the
stand-in; the sherlearn client runs in a subprocess as a user would run it. Skipped where ROS 1
is not installed (``bash scripts/ros_setup.sh``).
"""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(
    shutil.which("roscore") is None
    or subprocess.run([sys.executable, "-c", "import rospy"], capture_output=True).returncode,
    reason="ROS 1 not installed (bash scripts/ros_setup.sh)")

EPISODE_S = 1.0
MASTER_S = 1.0
"""The master-silence bound in these tests (default 0.5 s): the master's answers to getPid
queue behind the other engineers' work on this shared 2-core machine."""
MASTER_SLACK_S = 0.4
"""Allowance over the master bound (probe period and timeout are in the bound already)."""
TICK_S = 0.01
JITTER_S = 0.02
"""Slack over a stated stop bound: one control tick (the command in flight when the bound
passes) plus 20 ms of scheduling jitter. Measured on this shared 2-core machine on 2026-12-15
(a 10 ms sleeper beside the stand-in, 30 s each): wake-up lateness p99.9 / max 2.8 / 7.8 ms at
load 0.2, 11.0 / 23.3 ms at load 4.3, 9.2 / 24.7 ms at load 4.7. A stale-reading trip comes at
most one watchdog period plus one such lateness after the bound: 100 + 10 + 25 = 135 ms at
worst, inside the promise (``RosPairConfig().stop_bound_s``, 120 ms, which already allows one
period of lateness) plus this 30 ms."""

PROBE = textwrap.dedent("""
    import sys, time, rospy
    from geometry_msgs.msg import TwistStamped
    out = open(sys.argv[1], "w", buffering=1)
    rospy.init_node("probe", anonymous=True, disable_signals=True)
    def cb(m, topic):
        t, s = m.twist.linear, m.header.stamp
        nz = int(abs(t.x) + abs(t.y) + abs(t.z) + abs(m.twist.angular.x) + abs(m.twist.angular.y)
                 + abs(m.twist.angular.z) > 0)
        out.write(f"{time.time():.6f} {topic} {nz} {s.secs + s.nsecs * 1e-9:.6f}\\n")
    for t in sys.argv[2:]:
        rospy.Subscriber(t, TwistStamped, cb, callback_args=t, tcp_nodelay=True)
    out.write("ready\\n")
    while True:
        time.sleep(0.1)
""")

RECORD_FALLBACK = textwrap.dedent("""
    # `sherlearn record --robot ros`, until record has the flag: record_session on make_env("ros")
    import sys
    from pathlib import Path
    from sherlearn.errors import SherlearnError
    from sherlearn.record.session import RecordConfig, record_session
    from sherlearn.env.factory import make_env
    from sherlearn.teleop.scripted import ScriptedSurgeon
    root, episodes, seconds, uri = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    try:
        env = make_env(robot="ros", time_limit_s=seconds, master_uri=uri)
        try:
            cfg = RecordConfig(root=root, episodes=episodes, episode_time_s=seconds, log=False,
                               keyboard=False, progress=False)
            res = record_session(cfg, ScriptedSurgeon(), env=env)
        finally:
            env.close()
        print(f"{len(res.saved)} episode(s) saved", flush=True)
    except SherlearnError as err:
        print(f"sherlearn record: error: {err}", file=sys.stderr)
        sys.exit(2)
""")

EVAL_FALLBACK = textwrap.dedent("""
    # `sherlearn eval --robot ros`, until eval has the flag: the eval engine on make_env("ros")
    import json, sys
    from sherlearn import evaluate
    from sherlearn.env.factory import make_env
    out, episodes, seconds, uri = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    env = make_env(robot="ros", safety="barrier", time_limit_s=seconds, master_uri=uri)
    try:
        jobs = evaluate.make_jobs(evaluate.resolve_agent("scripted"), episodes,
                                  time_limit_s=seconds)
        res = evaluate.run_jobs(jobs, progress=False, env=env)
        doc = evaluate.metrics_document(res, {"robot": "ros"})
    finally:
        env.close()
    json.dump(doc, open(out, "w"), default=float)
""")


def _cli_has(command: str, flag: str) -> bool:
    out = subprocess.run([sys.executable, "-m", "sherlearn", command, "--help"],
                         capture_output=True, text=True, timeout=120)
    return flag in out.stdout


class World:
    """roscore + stand-in (+ an optional command probe), each its own process."""

    def __init__(self, tmp: Path) -> None:
        from sherlearn.robot.ros.auth import new_key_file
        from sherlearn.robot.ros.node import RosCore

        self.tmp = tmp
        self.key_file = new_key_file(tmp / "command.key")
        self.core = RosCore().start()
        self.env = {**self.core.env, "HF_HUB_OFFLINE": "1", "PYTHONUNBUFFERED": "1",
                    "SHERLEARN_ROS_KEY_FILE": str(self.key_file),
                    "SHERLEARN_ROS_MASTER_TIMEOUT_S": str(MASTER_S)}
        for name in ("SHERLEARN_ROS_STALE_AFTER_S", "SHERLEARN_ROS_KEY"):
            self.env.pop(name, None)  # the default stale bound, the key file above
        self.procs: list[subprocess.Popen[str]] = []
        self.standin = self.spawn([sys.executable, "-m", "sherlearn", "standin", "--master-uri",
                                   self.core.uri], "standin.log")
        self.probe_log = tmp / "probe.txt"

    def spawn(self, argv: list[str], log: str | None = None, **kw: object) -> subprocess.Popen[str]:
        out = open(self.tmp / log, "w") if log else subprocess.PIPE  # noqa: SIM115
        kw.setdefault("env", self.env)
        p = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT if log
                             else subprocess.PIPE, text=True, cwd=self.tmp, **kw)
        self.procs.append(p)
        return p

    def start_probe(self) -> None:
        from sherlearn.robot.ros.auth import signed_topic
        from sherlearn.robot.ros.config import default_topics

        topics = [signed_topic(a.linear_cmd) for a in default_topics().values()]
        self.spawn([sys.executable, "-c", PROBE, str(self.probe_log), *topics], "probe.out")
        deadline = time.monotonic() + 60
        while not (self.probe_log.exists() and "ready" in self.probe_log.read_text()):
            assert time.monotonic() < deadline, "the probe node did not start"
            time.sleep(0.1)

    def probe_events(self) -> list[tuple[float, int, float]]:
        """(receive time, non-zero, send stamp) of every signed command, wall clock."""
        rows = [ln.split() for ln in self.probe_log.read_text().splitlines()[1:]]
        return [(float(r[0]), int(r[2]), float(r[3])) for r in rows if len(r) == 4]

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        self.core.kill()


@pytest.fixture
def world(tmp_path: Path) -> Iterator[World]:
    w = World(tmp_path)
    try:
        yield w
    finally:
        w.close()


def _lines(stream: object) -> queue.Queue[str]:
    q: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        for line in stream:  # type: ignore[attr-defined]
            q.put(line)

    threading.Thread(target=pump, daemon=True).start()
    return q


def _record_argv(w: World, root: Path, episodes: int) -> list[str]:
    if _cli_has("record", "--robot"):
        return [sys.executable, "-m", "sherlearn", "record", "--robot", "ros", "--master-uri",
                w.core.uri, "--episodes", str(episodes), "--root", str(root),
                "--episode-time-s", str(EPISODE_S), "--no-log", "--no-keyboard", "--no-progress"]
    return [sys.executable, "-c", RECORD_FALLBACK, str(root), str(episodes), str(EPISODE_S),
            w.core.uri]


def _figures(stderr: str) -> str:
    m = re.search(r"sherlearn ros: (.*)", stderr)
    assert m, f"no rate/latency summary in:\n{stderr}"
    return m.group(1)


def test_record_two_episodes_through_ros(world: World) -> None:
    from sherlearn.record.dataset import load_dataset, read_conditions

    root = world.tmp / "demos"
    p = world.spawn(_record_argv(world, root, 2))
    out, err = p.communicate(timeout=150)
    assert p.returncode == 0, err
    ds = load_dataset(root)
    assert ds.meta.total_episodes == 2
    assert ds.meta.total_frames == 2 * round(EPISODE_S * 100)
    assert len(read_conditions(root)) == 2
    figures = _figures(err)
    print(f"\nrecord --robot ros: {figures}")
    rate = float(re.search(r"at ([\d.]+) Hz", figures).group(1))  # type: ignore[union-attr]
    assert 60.0 < rate < 110.0  # absolute deadlines; a loaded 2-core CI box drops ticks


def test_eval_through_ros_with_the_safety_layer(world: World) -> None:
    import json

    out_dir = world.tmp / "eval"
    if _cli_has("eval", "--robot"):
        argv = [sys.executable, "-m", "sherlearn", "eval", "--robot", "ros", "--master-uri",
                world.core.uri, "--policy", "scripted", "--episodes", "1", "--output",
                str(out_dir), "--time-limit-s", str(EPISODE_S), "--no-figures", "--workers", "1"]
        metrics = out_dir / "metrics.json"
    else:
        out_dir.mkdir()
        metrics = out_dir / "metrics.json"
        argv = [sys.executable, "-c", EVAL_FALLBACK, str(metrics), "1", str(EPISODE_S),
                world.core.uri]
    p = world.spawn(argv)
    _, err = p.communicate(timeout=150)
    assert p.returncode == 0, err
    doc = json.loads(metrics.read_text())
    assert doc["episodes"] == 1
    right = doc["arms"]["right"]
    assert 0.0 <= right["sclera_force_max_mN"]["max"] < 120.0  # barrier mode held
    print(f"\neval --robot ros: {_figures(err)}")


@pytest.mark.parametrize("victim", ["standin", "master", "client"])
def test_killing_the_robot_side_stops_commanding_and_keeps_saved_episodes(
        world: World, victim: str) -> None:
    from sherlearn.record.dataset import load_dataset
    from sherlearn.robot.ros.config import RosPairConfig

    world.start_probe()
    root = world.tmp / "demos"
    p = world.spawn(_record_argv(world, root, 5))
    lines = _lines(p.stdout)
    deadline = time.monotonic() + 120
    while True:  # wait for the first saved episode
        assert time.monotonic() < deadline and p.poll() is None, p.stderr.read()  # type: ignore[union-attr]
        try:
            if re.search(r"episode 0.*saved|saved.*episode 0", lines.get(timeout=1.0)):
                break
        except queue.Empty:
            pass
    t_saved = time.time()
    while not any(t > t_saved + 0.3 and nz for t, nz, _ in world.probe_events()):
        assert time.monotonic() < deadline and p.poll() is None, (
            f"episode 1 never started (exit {p.poll()}): {p.stderr.read() if p.poll() else ''}")  # type: ignore[union-attr]
        time.sleep(0.05)  # until episode 1 has been commanding for a while
    t_kill = time.time()
    if victim == "standin":
        world.standin.kill()
    elif victim == "master":
        world.core.kill()
    else:
        p.terminate()  # SIGTERM: the client shuts down
    rc = p.wait(timeout=60)
    err = p.stderr.read()  # type: ignore[union-attr]
    assert rc != 0
    expected = {"standin": "robot readings went stale", "master": "master stopped answering",
                "client": "episode(s) are saved"}[victim]
    assert expected in err, err
    cfg = RosPairConfig(master_timeout_s=MASTER_S)
    assert cfg.stale_after_s == 0.1 and cfg.stop_bound_s == pytest.approx(0.12)  # the promise
    bound, slack = {"standin": (cfg.stop_bound_s, TICK_S + JITTER_S),
                    "master": (cfg.master_timeout_s + 0.35, MASTER_SLACK_S),
                    "client": (cfg.command_timeout_s, TICK_S + JITTER_S)}[victim]
    events = world.probe_events()
    after = [(t, nz) for t, nz, _ in events if t > t_kill]
    nonzero = [stamp for _, nz, stamp in events if nz]  # when each was signed and sent
    assert after and after[-1][1] == 0, "the last command after the kill must be zero"
    stop_s = max(0.0, max(nonzero) - t_kill) if nonzero else 0.0
    trip = ""
    if victim == "standin":  # the watchdog's own figure: the readings' age when it zeroed
        ages = [int(a) for a in re.findall(r"/\w+ (\d+) ms", err.split("went stale")[-1])]
        assert ages, err
        trip = f"; zeroed with readings {max(ages)} ms old"
        assert max(ages) * 1e-3 <= bound + slack
    print(f"\nkill {victim}: last non-zero command sent {stop_s * 1e3:.0f} ms after the kill"
          f"{trip} (stated bound {bound * 1e3:.0f} ms, slack {slack * 1e3:.0f} ms); exit code "
          f"{rc}; message: {err.strip().splitlines()[-1]}")
    assert stop_s <= bound + slack
    ds = load_dataset(root)
    assert ds.meta.total_episodes >= 1  # the saved episodes survive


RECONNECT = textwrap.dedent("""
    import sys
    import numpy as np
    from sherlearn.errors import RobotConnectionError
    from sherlearn.env.factory import make_env
    env = make_env(robot="ros", time_limit_s=600.0, master_uri=sys.argv[1], ros={"connect_timeout_s": 90.0})
    env.reset(seed=0)
    print("running", flush=True)
    try:
        while True:
            env.step(np.zeros(12))
    except RobotConnectionError as err:
        print("lost:", err, flush=True)
    env.reset(seed=1)  # waits for the robot to come back, then clears the watchdog
    for _ in range(50):
        obs, *_ = env.step(np.zeros(12))
    assert np.all(np.isfinite(obs["observation.sclera_force"]))
    print("reconnected", flush=True)
    env.close()
""")


def test_reconnects_when_the_robot_node_comes_back(world: World) -> None:
    p = world.spawn([sys.executable, "-c", RECONNECT, world.core.uri])
    lines = _lines(p.stdout)

    def wait_for(word: str) -> str:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=1.0)
            except queue.Empty:
                assert p.poll() is None, p.stderr.read()  # type: ignore[union-attr]
                continue
            if line.startswith(word):
                return line
        raise AssertionError(f"no {word!r} from the client")

    wait_for("running")
    world.standin.kill()
    assert "robot readings went stale" in wait_for("lost")
    world.standin = world.spawn([sys.executable, "-m", "sherlearn", "standin", "--master-uri",
                                 world.core.uri], "standin2.log")
    wait_for("reconnected")
    assert p.wait(timeout=60) == 0


def test_record_command_rate_summary_format() -> None:
    """The summary line the backend prints on close (parsed by the tests above)."""
    from sherlearn.params import CONTROL_DT_S
    from sherlearn.robot.ros.backend import RosPair
    from sherlearn.robot.ros.stats import CommandTimes

    pair = RosPair.__new__(RosPair)
    pair.control_dt_s = CONTROL_DT_S
    pair.times = CommandTimes(CONTROL_DT_S)
    for k in range(101):
        pair.times.sent(CONTROL_DT_S * k, CONTROL_DT_S * k - 0.001)
    assert pair.commands_sent == 101 and pair.late_ticks == 0
    assert re.match(r"101 commands at 100.00 Hz", pair.summary())




ROGUE = textwrap.dedent("""
    # A second node on the right robot's command topics; phases: [mode, twist (mm/s, rad/s), s].
    # plain: Vector3 on the JHU topics; forged: signed with a key of its own; signed: with the
    # shared key (the registered client's); idle: nothing. Measures the robot's readings.
    import json, os, sys, time
    import numpy as np, rospy
    from geometry_msgs.msg import TwistStamped, Vector3
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    from sherlearn.robot.ros import auth
    rospy.init_node("rogue", disable_signals=True)
    lin, ang = "/eyerobot2/desiredTipVelocities", "/eyerobot2/desiredTipVelocitiesAngular"
    plain = [rospy.Publisher(t, Vector3, queue_size=1, tcp_nodelay=True) for t in (lin, ang)]
    signed = rospy.Publisher(auth.signed_topic(lin), TwistStamped, queue_size=1, tcp_nodelay=True)
    force, qd = [], []
    rospy.Subscriber("/eye_robot/ScleraForces", Float64MultiArray,
                     lambda m: force.append(float(np.hypot(m.data[0], m.data[1]))))
    rospy.Subscriber("/eye_robot/JointState", JointState, lambda m: qd.append(list(m.velocity)))
    episodes = []
    rospy.Subscriber("/sherlearn/task", String, lambda m: episodes.append(json.loads(m.data)["episode"]))
    reset = rospy.Publisher("/sherlearn/reset", String, queue_size=1, latch=True)
    deadline = time.monotonic() + 60
    while min(p.get_num_connections() for p in (*plain, signed)) < 1 or not force or not qd:
        assert time.monotonic() < deadline, "the rogue did not connect"
        time.sleep(0.05)
    keys = {"forged": os.urandom(32), "signed": auth.load_key()}
    out = []
    for mode, tw, seconds in json.loads(sys.argv[1]):
        f0, q0, e0 = len(force), len(qd), len(episodes)
        signer = auth.Signer(keys[mode], auth.signed_topic(lin)) if mode in keys else None
        end = time.monotonic() + seconds
        if mode == "reset":  # a reset of the trial, unsigned (latched: delivered on connect)
            reset.publish(String(json.dumps({"episode": 999, "seed": 5})))
        while time.monotonic() < end:
            if mode == "plain":
                plain[0].publish(Vector3(*tw[:3]))
                plain[1].publish(Vector3(*tw[3:]))
            elif signer is not None:
                signed.publish(signer.sign(np.array(tw, dtype=float), TwistStamped()))
            time.sleep(0.01)
        time.sleep(0.2)  # what the last command did
        f, q = np.array(force[f0:]), np.abs(np.array(qd[q0:]))  # mN (the JHU unit)
        out.append({"mode": mode, "force_first_mN": f[0], "force_max_mN": f.max(),
                    "force_min_mN": f.min(), "qd_max": q.max(axis=0).tolist(),
                    "qd_max_settled": q[10:].max(axis=0).tolist(),  # past the servo's step
                    "episodes": sorted(set(episodes[e0:]))})
    print(json.dumps(out), flush=True)
""")


def test_a_rogue_publisher_is_ignored_and_the_robot_keeps_its_own_limits(world: World) -> None:
    """A second node publishes 12 mm/s sideways on the right robot's command topic for 3 s,
    unsigned (the JHU Vector3 topic) and then with a forged signature (signed topic): the
    stand-in's sclera force does not move. Then, signed with the client's key: a 50 mm/s
    command runs at the robot's speed limit, and the 12 mm/s push stops at its sclera limit.
    An unsigned reset of the trial is dropped too.
    (On main, before the gate, the unsigned push drove the force to 2,261 mN.)"""
    import json

    from sherlearn.params import ROBOTS, SCLERA_LIMIT_N

    push = [12.0, 0, 0, 0, 0, 0]
    phases = [["idle", push, 1.0], ["reset", push, 1.0], ["plain", push, 3.0], ["forged", push, 3.0],
              ["signed", [0, 0, -50.0, 0, 0, 0], 0.25], ["idle", push, 0.3],
              ["signed", push, 3.0]]
    p = world.spawn([sys.executable, "-c", ROGUE, json.dumps(phases)])
    out, err = p.communicate(timeout=150)
    assert p.returncode == 0, err
    idle, reset, plain, forged, fast, _, signed = json.loads(out.strip().splitlines()[-1])
    assert reset["episodes"] == [0], reset  # the trial was not reset
    base = idle["force_max_mN"]
    for ph in (plain, forged):
        print(f"\nrogue {ph['mode']}: right sclera force {ph['force_min_mN']:.1f}-"
              f"{ph['force_max_mN']:.1f} mN (idle before: {idle['force_min_mN']:.1f}-{base:.1f})")
        assert ph["force_max_mN"] < base + 2.0 and max(ph["qd_max"][:3]) < 1e-4, ph
    ratio = max(np.array(fast["qd_max"]) / ROBOTS["right"].qd_max)
    settled = max(np.array(fast["qd_max_settled"]) / ROBOTS["right"].qd_max)
    print(f"signed 50 mm/s: fastest joint at {settled:.3f} of its speed limit ({ratio:.3f} in "
          f"the servo's first tick); signed 12 mm/s push: force {signed['force_first_mN']:.1f} "
          f"-> {signed['force_max_mN']:.1f} mN")
    # The gate commands the limit exactly (test_ros_gate.py); the simulated servo's step from
    # rest overshoots it by 5.0 % in its first tick (SimPair alone, the same command), then
    # settles within 0.5 % in four ticks.
    assert 0.9 < settled <= 1.005 and ratio <= 1.06, fast
    assert SCLERA_LIMIT_N * 1e3 - 20 < signed["force_max_mN"] < SCLERA_LIMIT_N * 1e3 + 15, signed
    log = (world.tmp / "standin.log").read_text()
    # logged once per sending node: whichever of the rogue's two command topics arrives first
    assert re.search(r"ignoring unsigned commands on /eyerobot2/desiredTipVelocities(Angular)? "
                     r"from /rogue", log), log
    assert "from /rogue (a claimed name): bad mac" in log, log
    assert "dropping resets on /sherlearn/reset from /rogue" in log, log


RELAY_DRIVER = textwrap.dedent("""
    # Beside the relay (sherlearn.robot.ros.gate): send forged, then signed commands on the signed
    # topic, advertise a plain publisher too (a rogue), and record what the relay forwards.
    import json, os, sys, time
    import numpy as np, rospy
    from geometry_msgs.msg import TwistStamped, Vector3
    from sherlearn.robot.ros import auth
    rospy.init_node("rogue", disable_signals=True)
    lin = "/eyerobot2/desiredTipVelocities"
    fwd = []
    rospy.Subscriber(lin, Vector3, lambda m, c: fwd.append(
        (time.monotonic(), m.x, m.y, m.z, m._connection_header["callerid"])), callback_args=0)
    rogue = rospy.Publisher(lin, Vector3, queue_size=1)
    signed = rospy.Publisher(auth.signed_topic(lin), TwistStamped, queue_size=1, tcp_nodelay=True)
    deadline = time.monotonic() + 60
    while signed.get_num_connections() < 1 or not fwd:
        assert time.monotonic() < deadline, "the relay did not connect"
        time.sleep(0.05)
    out = []
    for mode, tw, seconds in json.loads(sys.argv[1]):
        key = auth.load_key() if mode == "signed" else os.urandom(32)
        signer, t0 = auth.Signer(key, auth.signed_topic(lin)), time.monotonic()
        while time.monotonic() < t0 + seconds:
            signed.publish(signer.sign(np.array(tw, dtype=float), TwistStamped()))
            time.sleep(0.01)
        got = [r for r in fwd if t0 + 0.2 < r[0] < time.monotonic() and r[4] != "/rogue"]
        out.append({"mode": mode, "n": len(got), "vx_max": max(abs(r[1]) for r in got),
                    "callers": sorted({r[4] for r in got})})
    print(json.dumps(out), flush=True)
""")


def test_the_relay_forwards_only_signed_commands_within_the_robots_limits(world: World) -> None:
    """The relay a lab runs beside a real controller (here the stand-in's topics play the
    controller's readings): forged commands come out as zero, a signed 50 mm/s command comes
    out at the speed limit, and a second publisher on the controller's topic is reported."""
    import json

    from sherlearn.robot.ros.auth import new_key_file

    key = new_key_file(world.tmp / "relay.key")  # not the stand-in's: it must not move
    relay = world.spawn([sys.executable, "-m", "sherlearn.robot.ros.gate", "--master-uri",
                         world.core.uri, "--duration", "60", "--key-file", str(key)], "relay.log")
    phases = [["forged", [12.0, 0, 0, 0, 0, 0], 1.0], ["signed", [50.0, 0, 0, 0, 0, 0], 1.0]]
    p = world.spawn([sys.executable, "-c", RELAY_DRIVER, json.dumps(phases)],
                    env={**world.env, "SHERLEARN_ROS_KEY_FILE": str(key)})
    out, err = p.communicate(timeout=150)
    assert p.returncode == 0, err
    forged, signed = json.loads(out.strip().splitlines()[-1])
    print(f"\nrelay: forged 12 mm/s -> {forged['vx_max']:.2f} mm/s forwarded ({forged['n']} "
          f"messages); signed 50 mm/s -> {signed['vx_max']:.2f} mm/s")
    assert forged["n"] > 20 and forged["vx_max"] == 0.0, forged
    assert signed["callers"] == [n for n in signed["callers"] if n.startswith("/sherlearn_gate")]
    # slowed until the fastest joint runs at its limit (exactly: test_ros_gate.py); at this pose
    # a tip speed along {B} x of 12.4 mm/s has a prismatic joint at 12 mm/s
    assert 10.0 < signed["vx_max"] < 15.0, signed
    time.sleep(1.5)  # the relay looks at the master's publisher list once a second
    relay.terminate()
    relay.wait(timeout=30)
    log = (world.tmp / "relay.log").read_text()
    assert "warning: /rogue also publishes on /eyerobot2/desiredTipVelocities" in log, log
    assert re.search(r"right: \d+ accepted; dropped 0 unsigned, [1-9]\d* bad MAC", log), log
