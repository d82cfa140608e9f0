"""The stand-in for the robots: a ROS node that runs the MuJoCo pair and speaks the real topics.

It plays the physical SHER pair *and* its Galil joint servo, so the whole real path (rospy, a
real ``roscore``, the topics and units of :mod:`sherlearn.robot.ros.config`, the watchdog) runs in CI::

    client (RosPair): SafetyLayer -> SafeCommand -> body twist -> signed TwistStamped
    ----------------------------------- the robot-side boundary -----------------------------------
    stand-in: CommandGate per arm (gate.py): signature, freshness, order (auth.py) -> latest
      accepted twist (zero if older than command_timeout_s, as a servo drive would)
      -> the robot's own limits on its own readings: q_dot = J_SB(q)^+ V^b scaled to the joint
         speed limits; stop when |F_s| > params.SCLERA_LIMIT_N and the command pushes further
      -> SimPair._drive(q_dot) (the servo) -> MuJoCo -> FBG model -> publish joints, FrameEE,
         sclera and tip force; and the trial's state on the task topic (sim truth, for eval)
      -> every ``camera_every`` ticks (and right after a reset), while the camera topic has a
         subscriber: the microscope camera's scene captured after the readings went out, stamped with the wall clock then, and
         rendered offscreen (MUJOCO_GL=egl) on a thread of its own (standin_camera.py: the loop
         never waits for it; a frame due while one renders is dropped), published as
         sensor_msgs/Image rgb8 on ``RosPairConfig.camera_topic``
    the plain command topics (Vector3): listened to only to log who sends unsigned commands

Why ``SimPair._drive`` and not ``SimPair.apply``: ``apply`` takes a :class:`SafeCommand`, the
currency of sherlearn's side. Across the ROS boundary the robot receives plain twists, as a real
SHER does, and its servo moves; the stand-in is that robot. It trusts no publisher: only a
command signed with the shared key (which ``RosPair.apply`` alone uses, after verifying a
SafeCommand) moves it, and then only within its own limits, which a healthy client never meets.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from sherlearn.env.factory import EnvConfig, make_backend
from sherlearn.env.standin_camera import CameraThread
from sherlearn.env.task import SimTask, VesselTrial
from sherlearn.errors import ConfigError
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, CONTROL_RATE_HZ, ROBOTS
from sherlearn.robot.ros import msgs
from sherlearn.robot.ros.auth import MAX_AGE_S, SIGNED_TYPE, load_key, verify_json
from sherlearn.robot.ros.config import RosPairConfig
from sherlearn.robot.ros.gate import CommandGate, Limited, RobotLimits, subscribe_plain
from sherlearn.robot.ros.node import ensure_node
from sherlearn.robot.sim.pair import SimPair

PUBLISHED = ("time_s", "order", "task", "target_rel_m", "is_pin", "progress", "success",
             "returned", "left_eye", "pins_touched", "retina_contacts", "tracking_error_m",
             "true_sclera_force", "tip_force_norm")
"""The keys of :meth:`SimTask.report` on the task topic, after ``episode`` and ``seed``."""
PUBLISHED_V1 = ("version", "target_in_view", "pins_out_of_view", "view_blocked_ticks",
                "max_eye_rotation_rad")
"""v1's further keys (:meth:`sherlearn.env.task_v1.SimTaskV1.report`)."""
CAMERA_HZ = 25.0
"""The stand-in's default camera rate: every 4th control tick at 100 Hz (a microscope camera's
25-30 fps; the environment's vision step reads the newest frame)."""
CAMERA_SIZE = (128, 128)
"""(height, width) of the published frames by default; ``RosPair.render`` resizes to what the
vision step asks."""


def json_safe(value: Any) -> Any:
    """Arrays and tuples as lists, numpy scalars as Python numbers: what ``json.dumps`` takes."""
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


class StandIn:
    """The MuJoCo pair behind the real topics.

    Args:
        config: the same topics and rates the client uses.
        command_timeout_s: a twist older than this is taken as zero (the servo's own timeout).
        seed: seed of the first trial; later ones come with each reset message.
        key: the shared command key (default: :func:`sherlearn.robot.ros.auth.load_key` of
            ``config.key_file``, made when missing).
        max_age_s: freshness window of a signed command.
        log: where the node's one-line notes go.
        version: the simulated task, ``"v0"`` or ``"v1"`` (its plant and generated layouts).
        camera_hz: microscope frames per second (a whole number of control ticks apart,
            rounded; 0: no camera); published on ``config.camera_topic`` (empty: none).
        camera_size: (height, width) of the frames [px].
    """

    def __init__(self, config: RosPairConfig | None = None, command_timeout_s: float = 0.1,
                 seed: int = 0, key: bytes | None = None, max_age_s: float = MAX_AGE_S,
                 log: Any = None, version: str = "v0", camera_hz: float = CAMERA_HZ,
                 camera_size: tuple[int, int] = CAMERA_SIZE) -> None:
        self.config = cfg = config or RosPairConfig()
        self.command_timeout_s = command_timeout_s
        self._log = log or (lambda s: print(f"sherlearn standin: {s}", flush=True))
        rospy = ensure_node("sherlearn_standin", cfg.master_uri, cfg.connect_timeout_s)
        self._rospy = rospy
        # after the master answered: a stand-in that cannot start leaves no key file behind
        key = key if key is not None else load_key(cfg.key_file or None, create=True)
        self.gates = {arm: CommandGate(arm, cfg.topics[arm], key,
                                       RobotLimits.for_arm(arm, command_timeout_s=command_timeout_s),
                                       max_age_s)
                      for arm in ARMS}
        self.last: dict[str, Limited] = {}
        self._dropped: set[tuple[str, str]] = set()
        self._key, self._reset_stamp = key, -1
        sim = make_backend(EnvConfig(robot="sim", control_dt_s=cfg.control_dt_s, version=version))
        if not isinstance(sim, SimPair):
            raise TypeError(f"robot='sim' gave a {type(sim).__name__}, not a SimPair")
        self.sim, self.version = sim, version
        self.sim_task = self._make_task(sim, version)
        self._camera_pub: Any = None
        self.camera = self._make_camera(camera_hz, camera_size)
        self._reset_wall_s, self._frame_due, self.ticks = 0.0, False, 0
        self.kin = {arm: SherKinematics.from_params(ROBOTS[arm]) for arm in ARMS}
        self._pending_reset: dict[str, Any] | None = None
        self.episode: int = 0
        self.seed: int | None = seed
        self.commands_received = 0
        self._pubs = {arm: self._connect_arm(arm) for arm in ARMS}
        string = msgs.msg_class("std_msgs/String")
        self._task_pub = (rospy.Publisher(cfg.task_topic, string, queue_size=2)
                          if cfg.task_topic else None)
        if cfg.reset_topic:
            rospy.Subscriber(cfg.reset_topic, string, self._on_reset, queue_size=5)
        self._reset(seed, 0)

    @staticmethod
    def _make_task(sim: SimPair, version: str) -> SimTask:
        if version == "v1":
            from sherlearn.env.task_v1 import SimTaskV1

            return SimTaskV1(sim)
        return SimTask(sim)

    def _make_camera(self, hz: float, size: tuple[int, int]) -> CameraThread | None:
        """The camera (None without one); ``camera_every`` ticks between frames."""
        if not hz >= 0 or min(size) < 1:
            raise ConfigError(f"stand-in camera at {hz} Hz, {size[0]}x{size[1]} px: the rate "
                              "must be >= 0 (0: no camera) and the size at least 1x1")
        self.camera_size = (int(size[0]), int(size[1]))
        self.camera_every = max(1, round(CONTROL_RATE_HZ / hz)) if hz > 0 else 0
        if not (hz > 0 and self.config.camera_topic):
            return None
        pub = self._rospy.Publisher(self.config.camera_topic,
                                    msgs.msg_class("sensor_msgs/Image"), queue_size=1)
        self._camera_pub = pub
        try:
            return CameraThread(self.sim.model, self.camera_size,
                                lambda frame, stamp: pub.publish(msgs.make_image(frame, stamp)))
        except ConfigError as err:  # the robots still run; a client asking for frames is told
            self._log(f"{err}; running without a camera")
            return None

    def _connect_arm(self, arm: str) -> dict[str, Any]:
        """The arm's reading publishers; its signed command topic and plain ones subscribed."""
        rospy, t = self._rospy, self.config.topics[arm]
        pubs = {"joints": rospy.Publisher(t.joints, msgs.msg_class("sensor_msgs/JointState"),
                                          queue_size=2),
                "sclera_force": rospy.Publisher(t.sclera_force, msgs.msg_class(t.force_type),
                                                queue_size=2)}
        if t.pose:
            pubs["pose"] = rospy.Publisher(t.pose, msgs.msg_class(t.pose_type), queue_size=2)
        if t.tip_force:
            pubs["tip_force"] = rospy.Publisher(t.tip_force, msgs.msg_class(t.force_type),
                                                queue_size=2)
        rospy.Subscriber(self.gates[arm].topic, msgs.msg_class(SIGNED_TYPE), self._on_command,
                         callback_args=arm, queue_size=10, tcp_nodelay=True)
        subscribe_plain(rospy, self.gates[arm], self._log)
        return pubs

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: Any, arm: str) -> None:
        gate = self.gates[arm]
        verdict = gate.receive(msg)
        self.commands_received += verdict.ok
        if not verdict.ok:
            caller = str(getattr(msg, "_connection_header", {}).get("callerid", "?"))
            if (verdict.reason, caller) not in self._dropped:
                self._dropped.add((verdict.reason, caller))
                self._log(f"dropping commands on {gate.topic} from {caller} (a claimed name): "
                          f"{verdict.reason.replace('_', ' ')}")

    def _on_reset(self, msg: Any) -> None:
        """A reset signed with the key (auth.sign_json), newer than the last; others dropped.
        Latched, it may reach a stand-in that joins late: accepted for connect_timeout_s."""
        req = verify_json(self._key, self.config.reset_topic, str(msg.data), self._reset_stamp,
                          max_age_s=self.config.connect_timeout_s)
        if req is None:
            caller = str(getattr(msg, "_connection_header", {}).get("callerid", "?"))
            if ("reset", caller) not in self._dropped:
                self._dropped.add(("reset", caller))
                self._log(f"dropping resets on {self.config.reset_topic} from {caller} (a "
                          "claimed name): not signed with the key, or old")
            return
        self._reset_stamp = int(req["stamp_ns"])
        if req.get("episode") != self.episode:
            self._pending_reset = req

    def _reset(self, seed: int | None, episode: int) -> None:
        self.sim.reset(seed=seed)
        self.sim_task.reset(np.random.default_rng(seed))
        self.seed, self.episode = seed, episode
        self._reset_wall_s, self._frame_due = time.time(), True  # the new trial's first frame
        for gate in self.gates.values():
            gate.clear()

    # ------------------------------------------------------------------ the robot
    def command(self, arm: str, now: float) -> Limited:
        """The arm's joint velocities now: its gate on the latest accepted command and the
        robot's own readings (the FBG sclera force and depth, the joint encoders)."""
        r = self.sim.reading(arm)
        return self.gates[arm].command(now, self.kin[arm].body_jacobian(r.q), r.tip_pose[:3, :3],
                                       r.sclera_force, r.insertion_depth)

    def step(self) -> None:
        """One servo tick: commands -> joint velocities -> physics -> published readings."""
        if self._pending_reset is not None:
            req, self._pending_reset = self._pending_reset, None
            seed = req.get("seed")
            self._reset(None if seed is None else int(seed), int(req.get("episode", 0)))
        now = time.monotonic()
        self.last = {arm: self.command(arm, now) for arm in ARMS}
        self.sim._drive({arm: lim.qd for arm, lim in self.last.items()})  # the robot-side boundary: see the module docstring
        self.sim_task.update()
        self.publish()
        self.ticks += 1
        if self._frame_due or (self.camera_every and self.ticks % self.camera_every == 0):
            self.publish_frame()

    def publish_frame(self) -> bool:
        """Hand the microscope camera this state (stamped now) for a frame; False when nobody
        subscribes (nothing rendered) or it is still busy with the last one (a reset's frame is
        then offered again next tick)."""
        if self.camera is None or not self._camera_pub.get_num_connections():
            return False
        sent = self.camera.offer(self.sim.data, self._rospy.Time.now())
        self._frame_due = self._frame_due and not sent
        return sent

    def close(self) -> None:
        """Stop the camera thread (the node itself ends with its process)."""
        if self.camera is not None:
            self.camera.close()

    @property
    def trial(self) -> VesselTrial:
        return self.sim_task.trial

    def publish(self) -> None:
        for arm in ARMS:
            r, t, pubs = self.sim.reading(arm), self.config.topics[arm], self._pubs[arm]
            pubs["joints"].publish(msgs.make_joints(r.q, r.qd, t))
            pubs["sclera_force"].publish(msgs.make_force(r.sclera_force, t, r.insertion_depth))
            if "pose" in pubs:
                pubs["pose"].publish(msgs.make_pose(r.tip_pose, t))
            if "tip_force" in pubs:
                pubs["tip_force"].publish(msgs.make_force(r.tip_force, t))
        if self._task_pub is not None:
            self._task_pub.publish(msgs.msg_class("std_msgs/String")(json.dumps(self.task())))

    def task(self) -> dict[str, Any]:
        """The trial's state (:meth:`SimTask.report`, JSON-safe): what VesselFollowingEnv puts
        in its observation and info."""
        report = self.sim_task.report()
        keys = PUBLISHED + (PUBLISHED_V1 if self.version == "v1" else ())
        return {"episode": self.episode, "seed": self.seed, "reset_wall_s": self._reset_wall_s,
                **{k: json_safe(report[k]) for k in keys}}

    def spin(self, duration_s: float | None = None) -> int:
        """Run in real time on absolute deadlines until shutdown (or ``duration_s``).
        Returns the number of ticks run."""
        dt = self.config.control_dt_s
        start = next_s = time.monotonic()
        ticks = 0
        while not self._rospy.is_shutdown():
            if duration_s is not None and time.monotonic() - start >= duration_s:
                break
            self.step()
            ticks += 1
            next_s += dt
            delay = next_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -dt:
                next_s = time.monotonic()  # fell behind: drop ticks, never burst
        return ticks

