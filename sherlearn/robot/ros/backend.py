"""The real SHER pair over ROS 1: the :class:`~sherlearn.robot.RobotBackend` of ``--robot ros``.

One control tick, on absolute deadlines of ``control_dt_s`` (100 Hz)::

    subscribers (rospy threads): joints, FrameEE, sclera force, tip force per arm -> latest + stamp
    observe():  sleep to the next deadline -> PairObservation (stamps on this process's clock)
    SafetyLayer.tick (in ControlLoop, per arm, no registration between the robots)
    apply(SafeCommand): verify -> per arm V^b = J_SB(q) q_dot (the safety layer's joint
                        velocities as a body twist, Eq. 3) -> command axes -> readings older
                        than stale_after_s? trip, zero : sign (HMAC, auth.py) -> TwistStamped
                        on <linear_cmd>/signed -> the robot side (stand-in or gate.py) verifies
    Watchdog thread (10 ms): stale readings / silent master -> zero velocity, latched fault
    render("microscope", h, w): the newest camera frame (camera.py; not a watched reading)

What is sent: the body twist of the joint velocities the safety layer applied, exactly
``PairReport[arm].applied_twist``: the JHU robots take tip velocities and run their own
resolved-rate loop and joint servo. Because J_SB is 6x5 with full column rank, the robot side
recovers the same joint velocities (q_dot = J^+ V, what the stand-in does). Linear part in mm/s,
angular in rad/s, by default in {B} (``ArmTopics.command_frame``), signed with the key the
robot side shares (:mod:`sherlearn.robot.ros.auth`; zeros too, or the robot would ignore them): the
client never publishes on the robots' plain topics, which the robot side does not obey.

Ages: every reading the safety layer uses (joints, sclera force, and the pose and tip force when
their topics are configured) is stamped on arrival on this process's monotonic clock and watched
(``stale_after_s``); ``joint_stamp_s`` is the older of the joints' and the pose's stamps, which
the safety layer holds to its own 50 ms. The tip force has no stamp in ArmReading, so it is held
to the watchdog's 100 ms only. A stall does not restart any age.

Stop bound: no non-zero command leaves ``apply`` once a required reading is older than
``stale_after_s`` (100 ms; checked just before publishing), and the watchdog publishes zero on
both arms within one more watchdog period (``stop_bound_s``, 120 ms from the last reading); the
safety layer has already zeroed an arm whose force or joint reading is 50 ms old. A silent master stops the pair after ``master_timeout_s`` (0.5 s).
After a trip ``observe`` and ``apply`` raise :class:`~sherlearn.errors.RobotConnectionError`
and nothing but zero is ever published again, until :meth:`RosPair.reconnect` sees fresh
readings. Shutdown (:meth:`close`, atexit, SIGTERM) publishes zero too.
"""

from __future__ import annotations

import atexit
import json
import math
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import RobotConnectionError, SafetyBypassError
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, ROBOTS
from sherlearn.robot import PairObservation
from sherlearn.robot.readings import ArmReading
from sherlearn.robot.ros import auth, msgs, stats
from sherlearn.robot.ros import camera as camera_mod
from sherlearn.robot.ros.config import ArmTopics, RosPairConfig
from sherlearn.robot.ros.node import check_master, ensure_node, exit_on_sigterm, master_pid
from sherlearn.robot.ros.watchdog import Watchdog
from sherlearn.safety import SafeCommand, verify

REQUIRED = ("joints", "sclera_force")


class RosPair:
    """The SHER pair over ROS 1 topics (see the module docstring).

    Args:
        config: topics, rates and bounds; keyword arguments override its fields.

    Raises:
        RobotConnectionError: no master within ``connect_timeout_s``, or no readings on a
            required topic within it (the message names the topics).
    """

    def __init__(self, config: RosPairConfig | None = None, **overrides: Any) -> None:
        cfg = config or RosPairConfig()
        if overrides:
            cfg = replace(cfg, **overrides)
        self.config = cfg
        self.control_dt_s = cfg.control_dt_s
        self.camera_model = camera_mod.load_calibration(cfg.camera_calibration)  # None: scene's
        self.kin = {arm: SherKinematics.from_params(ROBOTS[arm]) for arm in ARMS}
        self._t0 = time.monotonic()
        self._latest: dict[str, dict[str, tuple[Any, ...]]] = {a: {} for a in ARMS}
        self._task: dict[str, Any] | None = None
        self._task_time = -math.inf
        self._obs: PairObservation | None = None
        self._next_s: float | None = None
        self._closed = False
        self.times = stats.CommandTimes(cfg.control_dt_s)
        self._key = key = auth.load_key(cfg.key_file or None)
        rospy = ensure_node(cfg.node_name, cfg.master_uri, cfg.connect_timeout_s)
        self._rospy = rospy
        self._pubs: dict[str, Any] = {}
        self._signers = {a: auth.Signer(key, auth.signed_topic(cfg.topics[a].linear_cmd))
                         for a in ARMS}
        self._subs: list[Any] = []
        self.watchdog = Watchdog(
            [f"{a}/{c}" for a in ARMS for c in self._channels(cfg.topics[a])], cfg.stale_after_s,
            cfg.command_timeout_s, cfg.master_timeout_s, self._publish_zero,
            master_probe=lambda: master_pid(cfg.master_uri, 0.25), clock=self._now)
        for arm in ARMS:
            self._connect_arm(arm, cfg.topics[arm])
        if cfg.task_topic:
            self._subs.append(rospy.Subscriber(cfg.task_topic, msgs.msg_class("std_msgs/String"),
                                               self._on_task, queue_size=1, tcp_nodelay=True))
        self._reset_pub = (rospy.Publisher(cfg.reset_topic, msgs.msg_class("std_msgs/String"),
                                           queue_size=1, latch=True) if cfg.reset_topic else None)
        self.camera = (camera_mod.CameraFeed(rospy, cfg.camera_topic, cfg.camera_stale_after_s,
                                             cfg.connect_timeout_s, on_lost=self._publish_zero)
                       if cfg.camera_topic else None)
        self.watchdog.start()
        atexit.register(self.close)
        exit_on_sigterm()  # SystemExit unwinds the loop, so close() publishes zero
        try:
            self.wait_ready(cfg.connect_timeout_s)
        except RobotConnectionError:
            self.close()
            raise

    # ------------------------------------------------------------------ plumbing
    def _now(self) -> float:
        return time.monotonic() - self._t0

    @staticmethod
    def _channels(t: ArmTopics) -> tuple[str, ...]:
        """The readings that must stay fresh: joints and sclera force, and the pose and the tip
        force where their topics are set (the safety layer's guards read both)."""
        return (*REQUIRED, *(ch for ch in ("pose", "tip_force") if getattr(t, ch)))

    def _connect_arm(self, arm: str, t: ArmTopics) -> None:
        rospy = self._rospy
        sub = []
        if t.pose:
            sub.append((t.pose, t.pose_type, self._on_pose))
        sub.append((t.joints, "sensor_msgs/JointState", self._on_joints))
        sub.append((t.sclera_force, t.force_type, self._on_sclera))
        if t.tip_force:
            sub.append((t.tip_force, t.force_type, self._on_tip))
        for topic, type_name, cb in sub:
            self._subs.append(rospy.Subscriber(topic, msgs.msg_class(type_name), cb,
                                               callback_args=arm, queue_size=1,
                                               tcp_nodelay=True))
        topic = self._signers[arm].topic
        self._pubs[arm] = rospy.Publisher(topic, msgs.msg_class(auth.SIGNED_TYPE),
                                          queue_size=10, tcp_nodelay=True)

    # rospy callbacks: store immutable tuples, stamped on this process's clock after parsing
    def _store(self, arm: str, channel: str, *values: Any) -> None:
        t = self._now()
        self._latest[arm][channel] = (t, *values)
        self.watchdog.feed(f"{arm}/{channel}", t)

    def _on_pose(self, msg: Any, arm: str) -> None:
        self._store(arm, "pose", msgs.read_pose(msg, self.config.topics[arm]))

    def _on_joints(self, msg: Any, arm: str) -> None:
        self._store(arm, "joints", *msgs.read_joints(msg, self.config.topics[arm]))

    def _on_sclera(self, msg: Any, arm: str) -> None:
        topics = self.config.topics[arm]
        self._store(arm, "sclera_force", *msgs.split_sclera(msgs.read_force(msg, topics), topics))

    def _on_tip(self, msg: Any, arm: str) -> None:
        topics = self.config.topics[arm]
        self._store(arm, "tip_force", msgs.split_tip(msgs.read_force(msg, topics), topics))

    def _on_task(self, msg: Any) -> None:
        try:
            self._task = json.loads(msg.data)
            self._task_time = self._now()
        except ValueError:
            pass

    def _publish(self, twists: dict[str, NDArray[np.float64]]) -> None:
        """Sign and publish (6,) twists [m/s, rad/s] in command axes, one message per arm."""
        cls = msgs.msg_class(auth.SIGNED_TYPE)
        for arm, tw in twists.items():
            t = self.config.topics[arm]
            units = np.concatenate([tw[:3] / t.length_scale_m, tw[3:] / t.angular_scale_radps])
            self._pubs[arm].publish(self._signers[arm].sign(units, cls()))

    def _publish_zero(self) -> None:
        """Zero velocity on every arm; never raises (called by the watchdog and on errors)."""
        try:
            self._publish({arm: np.zeros(6) for arm in ARMS})
        except Exception:  # noqa: BLE001 - a dead node cannot publish; nothing more to do
            pass

    # ------------------------------------------------------------------ readiness
    def missing(self, since_s: float = -math.inf) -> list[str]:
        """Required topics with no reading newer than ``since_s``."""
        out = []
        for arm in ARMS:
            t = self.config.topics[arm]
            for ch in self._channels(t):
                topic = getattr(t, ch)
                got = self._latest[arm].get(ch)
                if got is None or got[0] <= since_s:
                    out.append(topic)
        return out

    def wait_ready(self, timeout_s: float, since_s: float = -math.inf) -> None:
        """Wait for a reading on every required topic; RobotConnectionError naming the silent
        ones after ``timeout_s``."""
        deadline = self._now() + timeout_s
        while self.missing(since_s):
            if self._now() > deadline or self._rospy.is_shutdown():
                raise RobotConnectionError(
                    f"no readings within {timeout_s:.1f} s on {', '.join(self.missing(since_s))} "
                    f"(master {self.config.master_uri}); is the robot node (or `sherlearn "
                    "standin`) running, and do the topic names match?")
            time.sleep(0.005)
        self.watchdog.arm()

    def reconnect(self, timeout_s: float | None = None) -> None:
        """After a watchdog trip: wait for fresh readings and a live master, then clear it."""
        timeout_s = self.config.connect_timeout_s if timeout_s is None else timeout_s
        fault = self.watchdog.fault
        self.watchdog.disarm()
        try:
            check_master(self.config.master_uri, timeout_s)
            self.wait_ready(timeout_s, since_s=self._now())
        except RobotConnectionError as err:
            if fault is None:
                raise
            raise RobotConnectionError(f"{fault}; zero velocity was published; reconnecting "
                                       f"failed: {err}") from None
        self.watchdog.clear()
        self._next_s = None

    def reset_episode(self, seed: int | None = None, episode: int | None = None) -> None:
        """Between episodes: reconnect after a trip, tell the stand-in (if any) to reset its
        trial and wait for its acknowledgement on the task topic."""
        self._publish_zero()
        if self.watchdog.fault is not None:
            self.reconnect()
        if self._reset_pub is not None and self.config.task_topic:
            episode = int(time.time_ns() // 1000) if episode is None else episode
            sent_s = time.time()
            self._reset_pub.publish(msgs.msg_class("std_msgs/String")(auth.sign_json(
                self._key, self.config.reset_topic, {"episode": episode, "seed": seed})))
            deadline = self._now() + self.config.connect_timeout_s
            while (self._task or {}).get("episode") != episode:
                if self._now() > deadline:
                    raise RobotConnectionError(
                        f"the stand-in did not acknowledge the reset on {self.config.task_topic}"
                        f" within {self.config.connect_timeout_s:.1f} s")
                time.sleep(0.002)
            self.wait_ready(self.config.connect_timeout_s, since_s=self._task_time)
            if self.camera is not None:  # frames of the new trial only (the stand-in's clock)
                self.camera.since(float((self._task or {}).get("reset_wall_s", sent_s)))
        self._next_s = None

    @property
    def task(self) -> dict[str, Any] | None:
        """The latest task message (stand-in only): target, progress, success, truth."""
        return self._task

    # ------------------------------------------------------------------ RobotBackend
    def _raise_if_faulted(self) -> None:
        if self.watchdog.fault is not None:
            raise RobotConnectionError(f"{self.watchdog.fault}; zero velocity was published")
        if self._rospy.is_shutdown():
            self._publish_zero()
            raise RobotConnectionError("the ROS node shut down; zero velocity was published")

    def _pace(self) -> None:
        """Sleep to the next absolute deadline; never burst to catch up."""
        now = self._now()
        if self._next_s is None:
            self._next_s = now
            return
        self._next_s += self.control_dt_s
        delay = self._next_s - now
        if delay > 0:
            time.sleep(delay)
        elif delay < -self.control_dt_s:
            self.times.late_ticks += 1
            self._next_s = now

    def observe(self) -> PairObservation:
        self._raise_if_faulted()
        self._pace()
        now = self._now()
        arms = {arm: self._reading(arm) for arm in ARMS}
        self._obs = PairObservation(now, arms)
        return self._obs

    def _reading(self, arm: str) -> ArmReading:
        latest = self._latest[arm]
        nan5, nan3 = np.full(5, math.nan), np.full(3, math.nan)
        jt, q, qd = latest.get("joints", (-math.inf, nan5, nan5))
        ft, f, depth = latest.get("sclera_force", (-math.inf, np.full(2, math.nan), math.nan))
        if self.config.topics[arm].pose:
            pt, pose = latest.get("pose", (-math.inf, np.full((4, 4), math.nan)))
            jt = min(jt, pt)  # the pose is read with the joints: the older stamp stands for both
        elif np.all(np.isfinite(q)):
            pose = self.kin[arm].forward(q)  # no pose topic: forward kinematics, Eq. (1)
        else:
            pose = np.full((4, 4), math.nan)
        tt, tip = latest.get("tip_force", (-math.inf, nan3))
        return ArmReading(q, qd, pose, f, tip, depth, ft, jt, tt)

    def apply(self, command: SafeCommand) -> None:
        """Publish the safety layer's command as body twists (see the module docstring)."""
        try:
            cmd = verify(command)
        except SafetyBypassError:
            self._publish_zero()
            raise
        obs = self._obs
        if obs is None:
            self._publish_zero()
            raise RobotConnectionError("apply() before observe(): no joint state to map the "
                                       "joint velocities with")
        twists = {}
        for arm in ARMS:
            qd = np.asarray(cmd.joint_velocity[arm], dtype=float)
            reading = obs.arms[arm]
            tw: NDArray[np.float64] = np.zeros(6)
            if qd.shape == (5,) and np.all(np.isfinite(qd)) and np.all(np.isfinite(reading.q)):
                tw = self.kin[arm].body_jacobian(reading.q) @ qd  # V^b = J_SB q_dot, Eq. (3)
                rot = reading.tip_pose[:3, :3]
                if np.all(np.isfinite(rot)):
                    tw = msgs.body_to_command(tw, rot, self.config.topics[arm])
                elif self.config.topics[arm].command_frame != "body":
                    tw = np.zeros(6)
            twists[arm] = tw
        now = self._publish_checked(twists)
        if now is not None:
            self.times.sent(now, obs.time_s)
        self._raise_if_faulted()

    def _publish_checked(self, twists: dict[str, NDArray[np.float64]]) -> float | None:
        """Publish unless tripped or a required reading is older than the bound (then trip:
        zero). Returns the publish time, or None. Called by :meth:`apply` only."""
        wd = self.watchdog
        with wd._lock:  # a trip can't slip between the check and the publish
            old = wd.too_old(self._now()) if wd.armed else []
            if wd.fault is not None:
                return None
            if old:  # never command on readings older than the bound, whatever the loop did
                wd.trip(wd.stale_reason(old), self._now())
                return None
            try:
                self._publish(twists)
            except Exception as err:
                self._publish_zero()
                raise RobotConnectionError(f"publishing the command failed: {err}") from err
            now = self._now()
            wd.commanded(now, any(np.any(t != 0) for t in twists.values()))
            return now

    def render(self, camera: str, height: int, width: int) -> NDArray[np.uint8]:
        """The microscope's newest frame, (height, width, 3) uint8 (:func:`.camera.frame_of`)."""
        return camera_mod.frame_of(self.camera, camera, height, width)

    def stop(self) -> None:
        """Publish zero velocity now (errors, pauses)."""
        self._publish_zero()

    def close(self) -> None:
        """Zero velocity (a few times, for late subscribers), stop the watchdog, unregister."""
        if self._closed:
            return
        self._closed = True
        self.watchdog.disarm()
        for _ in range(3):
            self._publish_zero()
            time.sleep(0.01)
        self.watchdog.stop()
        for s in [*self._subs, *([self.camera] if self.camera else [])]:
            s.unregister()  # the camera prints its figures
        for p in [*self._pubs.values(), self._reset_pub]:
            if p is not None:
                p.unregister()
        atexit.unregister(self.close)
        if self.commands_sent:
            print(f"sherlearn ros: {self.summary()}", file=sys.stderr)

    # ------------------------------------------------------------------ figures
    @property
    def commands_sent(self) -> int:
        return self.times.commands_sent

    @property
    def late_ticks(self) -> int:
        return self.times.late_ticks

    def stats(self) -> dict[str, float]:
        """:meth:`CommandTimes.stats <sherlearn.robot.ros.stats.CommandTimes.stats>` of the
        commands sent, with the watchdog's worst wake-up lateness."""
        wd = getattr(self, "watchdog", None)
        return self.times.stats(wd.max_late_s if wd else math.nan)

    def summary(self) -> str:
        return stats.summary(self.stats())
