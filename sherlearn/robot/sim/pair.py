"""The simulated SHER pair and eye: MuJoCo physics, ports, retina and pins, FBG tools.

Data flow of one control tick (``SimPair.step``)::

    joint velocities (from the safety layer only) -> velocity servos (ctrl)
      -> mj_step x substeps (port springs and the eye's orbit are native MuJoCo elements)
      -> true tool state -> FBG model (bias, noise, 200 Hz updates) -> SimReading

The port: a sleeve rides on each shaft (free insertion slide, two lateral spring slides in
{B}) and is held to a port site on the eye by a connect equality (see assets/sher.xml). The
force the tool applies to the sclera, in {B}, is the lateral slides' passive force. Because both
ports sit on one eye hinged in the orbit, pushing with one tool turns the eye and changes the
other tool's sclera force: the coupling of the paper, with no registration between the robots.

The surgical plant (``AllParams.surgical()``, ``PortParams.model == "surgical"``) replaces the
lateral springs by :func:`sherlearn.robot.sim.kernel.port_forces` (stiffening with the offset,
stiffer with depth, a viscoelastic branch), applied in ``qfrc_applied`` before each physics step
(the substeps then run one ``mj_step`` at a time), keeps MuJoCo's damping on the slides and adds
friction on the insertion slide (a plateau reached over a presliding length, a breakaway
peak on slow starts: kernel.port_forces). The sclera force is then the slides'
passive (damping) plus applied force: the total lateral force, as the FBG reads it.

The retina (a sphere of radius ``EyeParams.retina_radius_m``) and the pins are analytic contacts:
a penetration spring whose force is applied to the tool and, opposite, to the eye, held over a
control tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from sherlearn.params import ARMS, ROBOTS, AllParams
from sherlearn.robot.readings import ArmReading, PairObservation
from sherlearn.robot.sim import kernel, substeps
from sherlearn.safety.command import SafeCommand, verify

Array = NDArray[np.float64]
VESSELS: tuple[str, ...] = ("red", "green", "blue", "yellow")
HOME_Q = np.zeros(5)
_NO_NOISE = np.zeros(11)  # kernel.sensors' noise argument between FBG updates (not read)


def scene_path() -> Path:
    return Path(str(resources.files("sherlearn") / "assets" / "scene.xml"))


@dataclass(frozen=True)
class Truth:
    """Ground truth for tasks and metrics, not seen by policies (world frame, SI)."""

    sclera_force: dict[str, Array]
    tip_world: dict[str, Array]
    retina_penetration: float
    pin_penetration: Array
    eye_rotation_rad: float


class _Arm:
    """Cached MuJoCo addresses of one arm."""

    def __init__(self, m: mujoco.MjModel, arm: str) -> None:
        names = ("x", "y", "z", "yaw", "pitch")
        jids = [m.joint(f"{arm}/{n}").id for n in names]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.act = np.array([m.actuator(f"{arm}/{n}").id for n in names])
        self.act_ff = np.array([m.actuator(f"{arm}/{n}_ff").id for n in names])
        self.q0 = int(self.qadr[0])
        self.d0 = int(self.dadr[0])
        ins, px, py = (m.joint(f"{arm}/{n}").id for n in ("insertion", "port_x", "port_y"))
        self.ins_q = int(m.jnt_qposadr[ins])
        self.ins_d = int(m.jnt_dofadr[ins])
        self.port_q = int(m.jnt_qposadr[px])
        self.port_d = int(m.jnt_dofadr[px])
        assert m.jnt_qposadr[py] == self.port_q + 1
        self.tip_site = m.site(f"{arm}/tip").id
        self.port_site = m.site(f"port_{arm}").id
        self.tool_body = m.body(f"{arm}/tool").id
        base = m.body(f"{arm}/base").id
        self.base_pos = np.zeros(3)
        self.base_rot = np.eye(3)
        self.base_rot_t = np.eye(3)
        self._base_id = base

    def cache_base(self, d: mujoco.MjData) -> None:
        self.base_pos = d.xpos[self._base_id].copy()
        self.base_rot = d.xmat[self._base_id].reshape(3, 3).copy()
        self.base_rot_t = self.base_rot.T.copy()


class SimPair:
    """The MuJoCo pair. The only writer of joint velocities is :meth:`step`.

    :meth:`apply` takes only a :class:`~sherlearn.safety.SafeCommand`, which only
    :class:`sherlearn.safety.SafetyLayer` can make (a test pins this).
    """

    def __init__(self, params: AllParams | None = None, xml_path: Path | None = None) -> None:
        self.params = params or AllParams()
        self.model = mujoco.MjModel.from_xml_path(str(xml_path or scene_path()))
        self.model.opt.timestep = self.params.sim.physics_dt_s
        self._apply_params()
        self.data = mujoco.MjData(self.model)
        self.arms = {a: _Arm(self.model, a) for a in ARMS}
        m = self.model
        self.eye_body = m.body("eye").id
        self.eye_qadr = m.jnt_qposadr[m.joint("eye_rx").id]
        self.pin_sites = np.array([m.site(f"pin_{v}").id for v in VESSELS])
        self.vessel_sites = {
            v: np.array([m.site(f"vessel_{v}_{k}").id for k in range(7)]) for v in VESSELS
        }
        self.intersection_site = m.site("intersection").id
        self.rng = np.random.default_rng(0)
        self._tip_force = np.zeros((len(ARMS), 3))  # world frame, row per arm in ARMS order
        self._tip_sites = np.array([self.arms[a].tip_site for a in ARMS])
        self._tool_bodies = np.array([self.arms[a].tool_body for a in ARMS])
        self._pin_pen = np.zeros(len(VESSELS))
        self._retina_pen = 0.0
        self._reading: dict[str, ArmReading] = {}
        self._truth: Truth | None = None
        self._stamp = 0.0
        self.time_s = 0.0
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}  # one per frame size
        self._surgical = self.params.port.model == "surgical"
        arms = [self.arms[a] for a in ARMS]
        self._port_qs = np.array([a.port_q for a in arms], dtype=np.intp)
        self._port_ds = np.array([a.port_d for a in arms], dtype=np.intp)
        self._ins_qs = np.array([a.ins_q for a in arms], dtype=np.intp)
        self._ins_ds = np.array([a.ins_d for a in arms], dtype=np.intp)
        self._port_state = np.zeros((len(ARMS), 6))  # see kernel.port_forces
        self._port_force = np.zeros((len(ARMS), 3))
        p = self.params.port
        self._port_k = np.array([p.stiffness_base_npm, p.stiffness_per_depth_npm_per_m,
                                 p.stiffening_length_m, p.relax_ratio,
                                 math.exp(-self.model.opt.timestep / p.relax_tau_s),
                                 p.shaft_friction_n, p.presliding_m, p.static_friction_n,
                                 p.stribeck_velocity_mps, self.model.opt.timestep])
        self._sclera = np.zeros(2 * len(ARMS))  # surgical: lateral force per arm, ARMS order
        # kernel.sensors' per-arm addresses and constants (base frame, FBG bias: set at reset)
        self._sense_idx = np.array([[*a.qadr, *a.dadr, a.tip_site, a.ins_q, a.port_d]
                                    for a in arms], dtype=np.intp)
        self._sense_k = np.zeros((len(ARMS), 17))
        sp = self.params.sensors
        self._fbg_k = np.array([sp.raw_noise_n / math.sqrt(sp.samples_per_update),
                                sp.resolution_n, sp.depth_noise_m])
        self._ctrl_idx = np.concatenate([np.r_[a.act, a.act_ff] for a in arms])
        self.reset()

    def _apply_params(self) -> None:
        m, eye = self.model, self.params.eye
        for arm in ARMS:
            rp = ROBOTS[arm]
            for j, name in enumerate(("x", "y", "z", "yaw", "pitch")):
                for suffix in ("", "_ff"):
                    a = m.actuator(f"{arm}/{name}{suffix}").id
                    m.actuator_ctrlrange[a] = (-rp.qd_max[j], rp.qd_max[j])
            port = self.params.port
            surgical = port.model == "surgical"
            for name in ("port_x", "port_y"):
                j = m.joint(f"{arm}/{name}").id
                m.jnt_stiffness[j] = 0.0 if surgical else eye.port_stiffness_npm
                m.dof_damping[m.jnt_dofadr[j]] = (port.damping_nspm if surgical
                                                  else eye.port_damping_nspm)
        for name in ("eye_rx", "eye_ry", "eye_rz"):
            j = m.joint(name).id
            m.jnt_stiffness[j] = eye.orbital_stiffness_nm_per_rad
            m.dof_damping[m.jnt_dofadr[j]] = eye.orbital_damping_nms_per_rad

    # ------------------------------------------------------------------ reset / step
    def reset(
        self,
        q: dict[str, Array] | None = None,
        seed: int | None = None,
    ) -> None:
        """Put both robots at ``q`` (home by default) with each shaft through its port."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for arm, a in self.arms.items():
            d.qpos[a.qadr] = HOME_Q if q is None else q[arm]
            d.act[m.actuator_actadr[a.act]] = d.qpos[a.qadr]  # servo set-points = positions
        mujoco.mj_forward(m, d)
        for i, a in enumerate(self.arms.values()):
            a.cache_base(d)
            self._sense_k[i, :12] = np.r_[a.base_pos, a.base_rot_t.reshape(-1)]
            tip, rot = d.site_xpos[a.tip_site], d.site_xmat[a.tip_site].reshape(3, 3)
            port_b = rot.T @ (d.site_xpos[a.port_site] - tip)
            d.qpos[a.ins_q] = -port_b[2]
            d.qpos[a.port_q : a.port_q + 2] = port_b[:2]
        mujoco.mj_forward(m, d)
        if self._surgical:
            self._port_state[:] = [[d.qpos[a.port_q], d.qpos[a.port_q + 1], 0.0, 0.0,
                                    d.qpos[a.ins_q], 0.0] for a in self.arms.values()]
            self._port_step()
        sp = self.params.sensors
        for i in range(len(ARMS)):  # each tool's FBG bias for this trial
            self._sense_k[i, 12:] = self.rng.normal(0.0, sp.bias_sd_n, 5)
        self._tip_force[:] = 0.0
        self.time_s = 0.0
        self._stamp = -1.0
        self._noise_buf: Array = np.empty((0, 11))
        self._noise_i = 0
        self._reading = {}
        self._contacts()
        self._read_sensors()

    def apply(self, command: SafeCommand) -> None:
        """Advance one control tick under a command minted by the safety layer."""
        self._drive(verify(command).joint_velocity)

    def _drive(self, qd: dict[str, Array]) -> None:
        """Servo joint velocities for one tick. Private: only :meth:`apply` calls it."""
        m, d = self.model, self.data
        v = [qd[arm] for arm in ARMS]  # each arm's servo and feed-forward actuators
        d.ctrl[self._ctrl_idx] = np.concatenate([v[0], v[0], v[1], v[1]])
        if self._surgical:
            args, fused = self._port_args(), substeps.fused_substeps()
            if fused is not None:
                fused(m._address, d._address, self.params.sim.substeps, *args)
            else:
                for _ in range(self.params.sim.substeps):
                    kernel.port_forces(*args)
                    mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(m, d, nstep=self.params.sim.substeps)
        self.time_s += self.params.sim.control_dt_s
        self._contacts()
        self._read_sensors()

    def _port_args(self) -> tuple[Any, ...]:
        """Surgical port: the arguments of kernel.port_forces (views of mjData, no copies)."""
        d = self.data
        return (d.qpos, d.qfrc_applied, self._port_qs, self._port_ds, self._ins_qs,
                self._ins_ds, self._port_k, self._port_state, self._port_force)

    def _port_step(self) -> None:
        """Surgical port: lateral and shaft-friction forces for the next physics step."""
        kernel.port_forces(*self._port_args())

    # ------------------------------------------------------------------ contact model
    def _contacts(self) -> None:
        """Retina and pin penetration springs, applied to tool and eye for the next tick
        (:func:`sherlearn.robot.sim.kernel.contacts`: only the right tool can touch the pins)."""
        d, eye = self.data, self.params.eye
        self._retina_pen = kernel.contacts(
            d.site_xpos, d.xipos, d.xfrc_applied, self._tip_sites, self._tool_bodies,
            self.pin_sites, self.eye_body, eye.retina_stiffness_npm, eye.tip_radius_m,
            eye.retina_radius_m, eye.pin_radius_m, self._tip_force, self._pin_pen)
        self._truth = None

    # ------------------------------------------------------------------ sensors
    def true_sclera_force(self, arm: str) -> Array:
        """(2,) force the tool applies to the sclera, in {B} [N] (no sensor model)."""
        if self._surgical:
            i = 2 * ARMS.index(arm)
            return np.array(self._sclera[i : i + 2], dtype=float)
        a = self.arms[arm]
        return np.array(self.data.qfrc_passive[a.port_d : a.port_d + 2], dtype=float)

    def _noise(self) -> Array:
        """(11,) standard normals for one FBG update of both tools (drawn 1024 at a time)."""
        if self._noise_i >= self._noise_buf.shape[0]:
            self._noise_buf = self.rng.standard_normal((1024, 11))
            self._noise_i = 0
        row: Array = self._noise_buf[self._noise_i]
        self._noise_i += 1
        return row

    def _read_sensors(self) -> None:
        """Both arms' readings (:func:`kernel.sensors`; on the surgical plant it first takes the
        last step's total lateral force, damping + applied, as the true sclera force)."""
        d, period = self.data, 1.0 / self.params.sensors.update_rate_hz
        stamp = math.floor(self.time_s / period + 1e-9) * period
        fresh = stamp > self._stamp or not self._reading
        z = self._noise() if fresh else _NO_NOISE
        out = np.empty((len(ARMS), kernel.READING_COLUMNS))
        kernel.sensors(d.site_xpos, d.site_xmat, d.qpos, d.qvel, d.qfrc_passive,
                       self._sense_idx, self._sense_k, self._port_force, self._sclera,
                       self._surgical, self._tip_force, z, self._fbg_k, fresh, out)
        for arm, row in zip(ARMS, out, strict=True):
            q, qd = row[kernel.R_Q : kernel.R_QD], row[kernel.R_QD : kernel.R_POSE]
            pose = row[kernel.R_POSE : kernel.R_SCLERA].reshape(4, 4)
            if fresh:
                self._reading[arm] = ArmReading(
                    q, qd, pose, row[kernel.R_SCLERA : kernel.R_TIP],
                    row[kernel.R_TIP : kernel.R_DEPTH], float(row[kernel.R_DEPTH]), stamp,
                    self.time_s, stamp)
            else:
                old = self._reading[arm]
                self._reading[arm] = ArmReading(q, qd, pose, old.sclera_force, old.tip_force,
                                                old.insertion_depth, old.force_stamp_s,
                                                self.time_s, old.tip_stamp_s)
        self._stamp = max(self._stamp, stamp)

    def tip_force_world(self, arm: str) -> Array:
        """(3,) contact force on the tool tip, world frame [N] (no sensor model)."""
        return np.array(self._tip_force[ARMS.index(arm)], dtype=float)

    def reading(self, arm: str) -> ArmReading:
        return self._reading[arm]

    @property
    def control_dt_s(self) -> float:
        return self.params.sim.control_dt_s

    def observe(self) -> PairObservation:
        """The robot-backend protocol (sherlearn.robot): both arms' latest readings."""
        return PairObservation(self.time_s, dict(self._reading))

    def reset_episode(self, seed: int | None = None) -> None:
        """The robot-backend protocol: a new trial (home pose, fresh sensor bias and noise)."""
        self.reset(seed=seed)

    def stop(self) -> None:
        """The robot-backend protocol: the servos follow the next command only; nothing to do."""

    def render(self, camera: str, height: int, width: int) -> NDArray[np.uint8]:
        """The robot-backend protocol: an image from one of the scene's cameras."""
        key = (height, width)
        renderer = self._renderers.get(key)
        if renderer is None:  # a size of its own (the vision step's, a recorder's, a policy's)
            renderer = self._renderers[key] = mujoco.Renderer(self.model, height, width)
        renderer.update_scene(self.data, camera=camera)
        frame: NDArray[np.uint8] = renderer.render()
        return frame

    def close(self) -> None:
        """Release the offscreen renderers, if any were made."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def truth(self) -> Truth:
        """Ground truth after the last tick (cached until the next one)."""
        if self._truth is not None:
            return self._truth
        d, sclera = self.data, self._sclera
        qe = d.qpos[self.eye_qadr : self.eye_qadr + 3]
        if self._surgical:
            force = {a: sclera[2 * i : 2 * i + 2].copy() for i, a in enumerate(ARMS)}
        else:
            force = {a: d.qfrc_passive[p : p + 2].copy() for a, p in zip(ARMS, self._port_ds,
                                                                         strict=True)}
        self._truth = Truth(
            sclera_force=force,
            tip_world={a: d.site_xpos[self.arms[a].tip_site].copy() for a in ARMS},
            retina_penetration=self._retina_pen,
            pin_penetration=self._pin_pen.copy(),
            eye_rotation_rad=math.sqrt(float(qe.dot(qe))),  # np.linalg.norm's own arithmetic
        )
        return self._truth

    def world_to_base(self, arm: str, p_world: Array) -> Array:
        a = self.arms[arm]
        return a.base_rot.T @ (p_world - a.base_pos)

    def vessel_world(self, vessel: str) -> Array:
        """(7, 3) polyline of a vessel on the retina, world frame."""
        return np.array(self.data.site_xpos[self.vessel_sites[vessel]], dtype=float)

    def intersection_world(self) -> Array:
        return np.array(self.data.site_xpos[self.intersection_site], dtype=float)
