"""The stand-in for the robots: a ROS node that runs the MuJoCo pair and speaks the real topics.

It plays the physical SHER pair *and* its Galil joint servo, so the whole real path (rospy, a
real ``roscore``, the topics and units of :mod:`sherlearn.ros.config`, the watchdog) runs in CI::

    client (RosPair): SafetyLayer -> SafeCommand -> body twist -> Vector3 topics
    ----------------------------------- the robot-side boundary -----------------------------------
    stand-in: latest twist per arm (zero if older than command_timeout_s, as a servo drive would)
      -> q_dot = J_SB(q)^+ V^b (the robot's resolved-rate step) -> clip to the joint speed limits
      -> SimPair._drive(q_dot) (the servo) -> MuJoCo -> FBG model -> publish joints, FrameEE,
         sclera and tip force; and the trial's state on the task topic (sim truth, for eval)

Why ``SimPair._drive`` and not ``SimPair.apply``: ``apply`` takes a :class:`SafeCommand`, the
currency of sherlearn's side. Across the ROS boundary the robot receives plain twists, as a real
SHER does, and its servo moves; the stand-in is that robot. Every twist it receives was made by
the client's safety layer: ``RosPair.apply`` is the client's only publisher of commands and it
takes only a verified SafeCommand (tests pin both). The stand-in never runs a safety layer of its
own: the robot does not filter a second time.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.env.sim import SimPair
from sherlearn.env.task import VesselTrial, vessel_order_text
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, ROBOTS, AllParams, SimParams
from sherlearn.ros import msgs
from sherlearn.ros.config import ArmTopics, RosPairConfig
from sherlearn.ros.node import ensure_node


class StandIn:
    """The MuJoCo pair behind the real topics.

    Args:
        config: the same topics and rates the client uses.
        command_timeout_s: a twist older than this is taken as zero (the servo's own timeout).
        seed: seed of the first trial; later ones come with each reset message.
    """

    def __init__(self, config: RosPairConfig | None = None, command_timeout_s: float = 0.1,
                 seed: int = 0) -> None:
        self.config = cfg = config or RosPairConfig()
        self.command_timeout_s = command_timeout_s
        rospy = ensure_node("sherlearn_standin", cfg.master_uri, cfg.connect_timeout_s)
        self._rospy = rospy
        self.sim = SimPair(AllParams(sim=SimParams(control_dt_s=cfg.control_dt_s)))
        self.trial = VesselTrial(self.sim, self.sim.params.eye)
        self.kin = {arm: SherKinematics.from_params(ROBOTS[arm]) for arm in ARMS}
        self._cmd: dict[str, dict[str, tuple[float, Any]]] = {a: {} for a in ARMS}
        self._pending_reset: dict[str, Any] | None = None
        self.episode: int = 0
        self.seed: int | None = seed
        self.commands_received = 0
        self._pubs: dict[str, dict[str, Any]] = {}
        string = msgs.msg_class("std_msgs/String")
        for arm in ARMS:
            t = cfg.topics[arm]
            pubs = {"joints": rospy.Publisher(t.joints, msgs.msg_class("sensor_msgs/JointState"),
                                              queue_size=2),
                    "sclera_force": rospy.Publisher(t.sclera_force, msgs.msg_class(t.force_type),
                                                    queue_size=2)}
            if t.pose:
                pubs["pose"] = rospy.Publisher(t.pose, msgs.msg_class(t.pose_type), queue_size=2)
            if t.tip_force:
                pubs["tip_force"] = rospy.Publisher(t.tip_force, msgs.msg_class(t.force_type),
                                                    queue_size=2)
            self._pubs[arm] = pubs
            for topic, type_name in msgs.command_types(t).items():
                rospy.Subscriber(topic, msgs.msg_class(type_name), self._on_command,
                                 callback_args=(arm, topic), queue_size=1, tcp_nodelay=True)
        self._task_pub = (rospy.Publisher(cfg.task_topic, string, queue_size=2)
                          if cfg.task_topic else None)
        if cfg.reset_topic:
            rospy.Subscriber(cfg.reset_topic, string, self._on_reset, queue_size=5)
        self._reset(seed, 0)

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: Any, args: tuple[str, str]) -> None:
        arm, topic = args
        self._cmd[arm][topic] = (time.monotonic(), msg)
        self.commands_received += 1

    def _on_reset(self, msg: Any) -> None:
        try:
            req = json.loads(msg.data)
        except ValueError:
            return
        if req.get("episode") != self.episode:
            self._pending_reset = req

    def _reset(self, seed: int | None, episode: int) -> None:
        self.sim.reset(seed=seed)
        self.trial.reset(np.random.default_rng(seed))
        self.seed, self.episode = seed, episode
        for arm in ARMS:
            self._cmd[arm].clear()

    # ------------------------------------------------------------------ the robot
    def twist(self, arm: str, now: float) -> NDArray[np.float64]:
        """The arm's latest commanded twist in {B} [m/s, rad/s]; zero when stale or missing."""
        t: ArmTopics = self.config.topics[arm]
        got = self._cmd[arm]
        if t.command_type == "vector3_pair":
            lin, ang = got.get(t.linear_cmd), got.get(t.angular_cmd)
            if lin is None or ang is None:
                return np.zeros(6)
            stamp = min(lin[0], ang[0])
            tw = msgs.read_command(lin[1], ang[1], t)
        else:
            one = got.get(t.linear_cmd)
            if one is None:
                return np.zeros(6)
            stamp, tw = one[0], msgs.read_command(one[1], None, t)
        if now - stamp > self.command_timeout_s or not np.all(np.isfinite(tw)):
            return np.zeros(6)
        rot = self.sim.reading(arm).tip_pose[:3, :3]
        return msgs.command_to_body(tw, rot, t)

    def servo(self, arm: str, twist_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Resolved rate: q_dot = J_SB(q)^+ V^b, clipped to the joint speed limits."""
        q = self.sim.reading(arm).q
        qd, *_ = np.linalg.lstsq(self.kin[arm].body_jacobian(q), twist_b, rcond=None)
        lim = ROBOTS[arm].qd_max
        return np.asarray(np.clip(qd, -lim, lim), dtype=float)

    def step(self) -> None:
        """One servo tick: commands -> joint velocities -> physics -> published readings."""
        if self._pending_reset is not None:
            req, self._pending_reset = self._pending_reset, None
            seed = req.get("seed")
            self._reset(None if seed is None else int(seed), int(req.get("episode", 0)))
        now = time.monotonic()
        qd = {arm: self.servo(arm, self.twist(arm, now)) for arm in ARMS}
        self.sim._drive(qd)  # the robot-side boundary: see the module docstring
        truth = self.sim.truth()
        self.trial.update(truth, self.sim.reading("right").insertion_depth)
        self.publish(truth)

    def publish(self, truth: Any) -> None:
        for arm in ARMS:
            r, t, pubs = self.sim.reading(arm), self.config.topics[arm], self._pubs[arm]
            pubs["joints"].publish(msgs.make_joints(r.q, r.qd, t))
            pubs["sclera_force"].publish(msgs.make_force(r.sclera_force, t, r.insertion_depth))
            if "pose" in pubs:
                pubs["pose"].publish(msgs.make_pose(r.tip_pose, t))
            if "tip_force" in pubs:
                pubs["tip_force"].publish(msgs.make_force(r.tip_force, t))
        if self._task_pub is not None:
            self._task_pub.publish(msgs.msg_class("std_msgs/String")(json.dumps(self.task(truth))))

    def task(self, truth: Any) -> dict[str, Any]:
        """The trial's state: what VesselFollowingEnv puts in its observation and info."""
        st, r = self.trial.state, self.sim.reading("right")
        target_rel = self.sim.world_to_base("right", self.trial.target_world()) - r.tip_pose[:3, 3]
        wp = self.trial.current()
        return {
            "episode": self.episode, "seed": self.seed, "time_s": self.sim.time_s,
            "order": list(st.order), "task": vessel_order_text(st.order),
            "target_rel_m": [float(v) for v in target_rel], "is_pin": float(wp.is_pin),
            "progress": st.done_fraction, "success": st.success, "returned": st.returned,
            "left_eye": st.left_eye, "pins_touched": list(st.pins_touched),
            "retina_contacts": st.retina_contacts,
            "tracking_error_m": st.tracking_error_m[-1] if st.tracking_error_m else None,
            "true_sclera_force": [float(v) for a in ARMS for v in truth.sclera_force[a]],
            "tip_force_norm": float(np.linalg.norm(self.sim.tip_force_world("right"))),
        }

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

