"""The robot side's gate: signed commands only, then the robot's own limits.

One :class:`CommandGate` per arm, used by the stand-in (which is the robot) and by
:class:`GateNode`, a relay a lab runs beside the real controller::

    <linear_cmd>/signed (TwistStamped, from RosPair.apply)
      -> Verifier (auth.py): MAC, fresh, newer than the last; anything else is dropped
      -> hold the latest accepted command for command_timeout_s (0.1 s), then zero
      -> RobotLimits on the robot's own readings (joints, sclera force, insertion depth):
           speed:  q_dot = J_SB(q)^+ V^b, scaled down as a whole until every joint is within
                   its speed limit (direction kept; params.SherParams.qd_max)
           sclera: |F_s| > sclera_limit_n (120 mN) and the shaft's lateral velocity at the port
                   pushes along F_s (F_s . P_d V^b > 0, the barrier's force model, qp.py): stop
                   the arm; a command that eases the force still runs. Unknown depth: stop.
           no fresh readings (older than stale_after_s): stop
      -> stand-in: the servo;  GateNode: the robot's plain command topics (ArmTopics)

These limits are the robot's last line, not a second safety layer: the client's barrier keeps
|F_s| under 110 mN, so a healthy client never meets them. The force limit acts on the reading,
so the force ends above 120 mN by what one tick of motion and the servo's stop add: peaks of
130.0-132.5 mN for a 12 mm/s sideways push on the simulated eye (tests/test_ros_gate.py), where
the same push without the limit reaches 2.3-2.8 N. The relay computes J_SB from sherlearn's
kinematic model (params.py, partly estimated), not from the controller's own.

The relay is only as good as the controller's isolation. ROS 1 cannot keep a rogue node off the
controller's plain topics; the relay watches the master and says once per node when anyone else
publishes there, but it cannot stop them. Run the controller, the master and the relay on one
host with ROS_IP=127.0.0.1 (:func:`sherlearn.robot.ros.node.ensure_node` binds loopback for a
loopback master) so that only local processes reach it, or change the controller to verify
signatures itself (this module is what it would run). ``python -m sherlearn.robot.ros.gate --help``.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, ROBOTS, SCLERA_LIMIT_N
from sherlearn.robot.ros import msgs
from sherlearn.robot.ros.auth import MAX_AGE_S, SIGNED_TYPE, Verdict, Verifier, signed_topic
from sherlearn.robot.ros.config import ArmTopics, RosPairConfig

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RobotLimits:
    """The robot side's own limits for one arm. Validated when built.

    Attributes:
        qd_max: (5,) joint speed limits [m/s, m/s, m/s, rad/s, rad/s].
        sclera_limit_n: above this sclera force [N] a command that pushes further stops the arm.
        command_timeout_s: an accepted command is held this long, then taken as zero.
        stale_after_s: readings older than this stop the arm (relay only; the stand-in's are
            its own simulation's).
    """

    qd_max: Array = field(default_factory=lambda: ROBOTS["right"].qd_max)
    sclera_limit_n: float = SCLERA_LIMIT_N
    command_timeout_s: float = 0.1
    stale_after_s: float = 0.1

    def __post_init__(self) -> None:
        qd = np.asarray(self.qd_max, dtype=float)
        if qd.shape != (5,) or not np.all(qd > 0):
            raise ConfigError("RobotLimits.qd_max must be 5 positive joint speeds")
        for name in ("sclera_limit_n", "command_timeout_s", "stale_after_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"RobotLimits.{name} must be > 0")

    @classmethod
    def for_arm(cls, arm: str, **kw: Any) -> RobotLimits:
        return cls(qd_max=ROBOTS[arm].qd_max, **kw)


class Limited(NamedTuple):
    """What the robot side runs for one arm."""

    qd: Array  # (5,) joint velocities [m/s, rad/s]
    twist_b: Array  # (6,) the body twist they make, J_SB q_dot
    scale: float  # 1: as commanded; < 1: slowed to the speed limits; 0: stopped
    reason: str  # "" | "speed" | "sclera force" | "readings" | "no command"


def port_velocity(twist_b: Array, depth_m: float) -> Array:
    """Lateral velocity of the shaft point at the port, P_d V^b (sherlearn.safety.qp.port_map)."""
    v, w = twist_b[:3], twist_b[3:]
    return np.array([v[0] - depth_m * w[1], v[1] + depth_m * w[0]])


def apply_limits(jac: Array, twist_b: Array, force_n: Array, depth_m: float,
                 limits: RobotLimits) -> Limited:
    """The robot's own limits on one commanded body twist (see the module docstring).

    Args:
        jac: (6, 5) body Jacobian J_SB(q) at the robot's own joint reading.
        twist_b: (6,) commanded body twist [m/s, rad/s].
        force_n: (2,) the robot's own sclera-force reading [N] in {B}.
        depth_m: insertion depth [m] (NaN: unknown).
    """
    zero5, zero6 = np.zeros(5), np.zeros(6)
    if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(force_n))):
        return Limited(zero5, zero6, 0.0, "readings")
    if not np.any(twist_b):
        return Limited(zero5, zero6, 1.0, "")
    qd, *_ = np.linalg.lstsq(jac, twist_b, rcond=None)  # resolved rate, q_dot = J^+ V
    over = float(np.max(np.abs(qd) / limits.qd_max))
    scale = 1.0 if over <= 1.0 else 1.0 / over
    qd = qd * scale
    run = jac @ qd
    mag = math.hypot(float(force_n[0]), float(force_n[1]))
    if mag > limits.sclera_limit_n and (not math.isfinite(depth_m)
                                        or float(force_n @ port_velocity(run, depth_m)) > 0.0):
        return Limited(zero5, zero6, 0.0, "sclera force")
    return Limited(np.asarray(qd, dtype=float), run, scale, "speed" if scale < 1.0 else "")


class CommandGate:
    """One arm's robot-side gate: verify, hold, limit (thread-safe for rospy's callbacks).

    Args:
        arm: "right" or "left".
        topics: the arm's topics and units (the signed topic is beside ``linear_cmd``).
        key: the shared command key.
        limits: the robot's own limits (default: this arm's speeds, 120 mN).
        max_age_s: the signature's freshness window.
        clock: monotonic seconds, for the hold.
    """

    def __init__(self, arm: str, topics: ArmTopics, key: bytes,
                 limits: RobotLimits | None = None, max_age_s: float = MAX_AGE_S,
                 clock: Any = time.monotonic) -> None:
        self.arm, self.topics = arm, topics
        self.limits = limits or RobotLimits.for_arm(arm)
        self.topic = signed_topic(topics.linear_cmd)
        self.verifier = Verifier(key, self.topic, max_age_s)
        self._clock = clock
        self._latest: tuple[float, Array] | None = None  # (receive time, SI twist, command axes)
        self._lock = threading.Lock()
        self.unsigned_from: dict[str, int] = {}
        self.limited = 0
        self.stopped_by_force = 0

    def receive(self, msg: Any) -> Verdict:
        """A message on the signed topic; accepted ones replace the held command."""
        with self._lock:
            verdict = self.verifier.check(msg)
            if verdict.ok:
                t = self.topics
                tw = np.concatenate([verdict.twist[:3] * t.length_scale_m,
                                     verdict.twist[3:] * t.angular_scale_radps])
                self._latest = (self._clock(), tw)
            return verdict

    def unsigned(self, callerid: str) -> bool:
        """A message on a plain command topic (ignored); True the first time from ``callerid``
        (the name is the sender's claim, for the log only)."""
        first = callerid not in self.unsigned_from
        self.unsigned_from[callerid] = self.unsigned_from.get(callerid, 0) + 1
        return first

    def clear(self) -> None:
        with self._lock:
            self._latest = None

    def held(self, now: float) -> Array | None:
        """The accepted command in command axes [m/s, rad/s], or None (none, or too old)."""
        got = self._latest
        if got is None or now - got[0] > self.limits.command_timeout_s:
            return None
        return got[1]

    def command(self, now: float, jac: Array, rot_sb: Array, force_n: Array,
                depth_m: float) -> Limited:
        """What to run now, from the held command and the robot's own readings."""
        tw_c = self.held(now)
        if tw_c is None or not np.all(np.isfinite(tw_c)):
            return Limited(np.zeros(5), np.zeros(6), 0.0, "no command")
        if self.topics.command_frame != "body" and not np.all(np.isfinite(rot_sb)):
            return Limited(np.zeros(5), np.zeros(6), 0.0, "readings")
        out = apply_limits(jac, msgs.command_to_body(tw_c, rot_sb, self.topics), force_n,
                           depth_m, self.limits)
        self.limited += out.reason == "speed"
        self.stopped_by_force += out.reason == "sclera force"
        return out

    def summary(self) -> str:
        s = self.verifier.stats
        rogue = ", ".join(f"{k} x{v}" for k, v in sorted(self.unsigned_from.items()))
        return (f"{self.arm}: {s.accepted} accepted; dropped {s.unsigned} unsigned, {s.bad_mac} "
                f"bad MAC, {s.stale} stale, {s.replay} replayed on {self.topic}"
                + (f"; ignored plain commands from {rogue}" if rogue else "")
                + f"; {self.limited} slowed to the speed limits, {self.stopped_by_force} "
                "stopped by the sclera-force limit")


def subscribe_plain(rospy: Any, gate: CommandGate, log: Any) -> list[Any]:
    """Subscribe to the arm's plain command topics only to say who publishes there unsigned."""
    def on_plain(msg: Any, topic: str) -> None:
        caller = str(getattr(msg, "_connection_header", {}).get("callerid", "?"))
        if gate.unsigned(caller):
            log(f"ignoring unsigned commands on {topic} from {caller} (a claimed name)")

    return [rospy.Subscriber(topic, msgs.msg_class(type_name), on_plain, callback_args=topic,
                             queue_size=1)
            for topic, type_name in msgs.command_types(gate.topics).items()]


# ------------------------------------------------------------------ the relay node
class GateNode:
    """Relay beside a real controller: signed commands in, limited plain commands out.

    It reads the robot's own joints and sclera force from the controller's topics, runs the
    gates at ``control_dt_s`` and publishes every tick on the controller's command topics
    (zero when no accepted command is held or the readings are stale).
    """

    def __init__(self, config: RosPairConfig, key: bytes | None = None, log: Any = print) -> None:
        from sherlearn.robot.ros.auth import load_key
        from sherlearn.robot.ros.node import ensure_node

        self.config = cfg = config
        self._log = log
        self._rospy = rospy = ensure_node("sherlearn_gate", cfg.master_uri, cfg.connect_timeout_s)
        # after the master answered: a relay that cannot start leaves no key file behind
        key = key if key is not None else load_key(cfg.key_file or None, create=True)
        lim = {a: RobotLimits.for_arm(a, stale_after_s=cfg.stale_after_s) for a in ARMS}
        self.gates = {a: CommandGate(a, cfg.topics[a], key, lim[a]) for a in ARMS}
        self.kin = {a: SherKinematics.from_params(ROBOTS[a]) for a in ARMS}
        self._read: dict[str, dict[str, tuple[float, Any]]] = {a: {} for a in ARMS}
        self._pubs: dict[str, Any] = {}
        self._warned: set[tuple[str, str]] = set()
        for arm in ARMS:
            t, gate = cfg.topics[arm], self.gates[arm]
            rospy.Subscriber(gate.topic, msgs.msg_class(SIGNED_TYPE),
                             lambda m, g=gate: g.receive(m), queue_size=10, tcp_nodelay=True)
            rospy.Subscriber(t.joints, msgs.msg_class("sensor_msgs/JointState"), self._on_joints,
                             callback_args=arm, queue_size=1, tcp_nodelay=True)
            rospy.Subscriber(t.sclera_force, msgs.msg_class(t.force_type), self._on_force,
                             callback_args=arm, queue_size=1, tcp_nodelay=True)
            for topic, type_name in msgs.command_types(t).items():
                self._pubs[topic] = rospy.Publisher(topic, msgs.msg_class(type_name),
                                                    queue_size=2, tcp_nodelay=True)

    def _on_joints(self, msg: Any, arm: str) -> None:
        self._read[arm]["joints"] = (time.monotonic(), msgs.read_joints(msg, self.config.topics[arm])[0])

    def _on_force(self, msg: Any, arm: str) -> None:
        t = self.config.topics[arm]
        self._read[arm]["force"] = (time.monotonic(), msgs.split_sclera(msgs.read_force(msg, t), t))

    def step(self) -> dict[str, Limited]:
        """One tick: per arm, the gate's command on the robot's own readings -> publish."""
        now = time.monotonic()
        out = {}
        for arm in ARMS:
            gate, got, t, kin = self.gates[arm], self._read[arm], self.config.topics[arm], self.kin[arm]
            joints, force = got.get("joints"), got.get("force")
            rot = np.eye(3)
            if joints is None or force is None or now - min(joints[0], force[0]) > gate.limits.stale_after_s:
                res = Limited(np.zeros(5), np.zeros(6), 0.0, "readings")
            else:
                q, (f, depth) = joints[1], force[1]
                rot = kin.forward(q)[:3, :3]  # forward kinematics, Eq. (1)
                res = gate.command(now, kin.body_jacobian(q), rot, f, depth)
            for topic, m in msgs.make_command(msgs.body_to_command(res.twist_b, rot, t), t):
                self._pubs[topic].publish(m)
            out[arm] = res
        return out

    def watch_publishers(self) -> None:
        """Say once per node when another node publishes on the controller's command topics."""
        from sherlearn.robot.ros.node import system_publishers

        me = self._rospy.get_name()
        for topic, nodes in system_publishers(self.config.master_uri, list(self._pubs)).items():
            for node in nodes:
                if node != me and (topic, node) not in self._warned:
                    self._warned.add((topic, node))
                    self._log(f"warning: {node} also publishes on {topic}, bypassing the gate")

    def spin(self, duration_s: float | None = None) -> int:
        dt = self.config.control_dt_s
        start = next_s = last_watch = time.monotonic()
        ticks = 0
        while not self._rospy.is_shutdown():
            now = time.monotonic()
            if duration_s is not None and now - start >= duration_s:
                break
            self.step()
            ticks += 1
            if now - last_watch > 1.0:
                last_watch = now
                try:
                    self.watch_publishers()
                except OSError:
                    pass
            next_s += dt
            delay = next_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -dt:
                next_s = time.monotonic()
        return ticks


def main(argv: list[str] | None = None) -> int:
    """``python -m sherlearn.robot.ros.gate``: the relay, until interrupted."""
    import argparse
    import signal

    from sherlearn.errors import SherlearnError
    from sherlearn.robot.ros.auth import KEY_FILE_ENV

    ap = argparse.ArgumentParser(
        prog="python -m sherlearn.robot.ros.gate",
        description="Forward signed sherlearn commands to a real SHER controller's topics, "
        "within the robot's own speed and sclera-force limits.")
    ap.add_argument("--master-uri", default=None,
                    help="ROS master (default $ROS_MASTER_URI or http://127.0.0.1:11311)")
    ap.add_argument("--key-file", default=None,
                    help=f"the shared command key (default ${KEY_FILE_ENV} or "
                    "~/.config/sherlearn/ros_command.key; made when missing)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    args = ap.parse_args(argv)
    prog = ap.prog
    try:
        cfg = RosPairConfig(**({"master_uri": args.master_uri} if args.master_uri else {}),
                            key_file=args.key_file or "")
        node = GateNode(cfg, log=lambda s: print(f"{prog}: {s}", flush=True))
    except SherlearnError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    print(f"{prog}: relaying signed commands on {cfg.master_uri}", flush=True)
    try:
        node.spin(args.duration)
    finally:
        for gate in node.gates.values():
            print(f"{prog}: {gate.summary()}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
