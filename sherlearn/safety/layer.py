"""The safety layer: the one way from a nominal twist to a robot's joint velocities.

Per arm, each control tick (the arms are independent: no registration between the robots)::

    nominal body twist (6,) --validate--> [fault: stop the arm]
      force reading --fresh?--> [stale/missing: stop the arm]
      1. AFC + switching policy (Alg. 1) + hybrid law (Eq. 10)    modes paper, barrier
      2. guard rows, robust over a plant set (safety/guards.py):    mode barrier
         sclera force, retina, tip force, insertion range
      3. QP: joint speed and position limits (+ guards)            all modes
      --> joint velocities (5,) + ArmReport

:class:`SafetyLayer` runs both arms and mints the :class:`~sherlearn.safety.command.SafeCommand`
that a backend's ``apply`` requires.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, ROBOTS, SherParams
from sherlearn.safety import kernel
from sherlearn.safety.afc import AfcAxis, AfcConfig, hybrid_twist
from sherlearn.safety.command import SafeCommand, mint
from sherlearn.safety.guards import GUARD_NAMES, PORT_ACCEL, GuardConfig
from sherlearn.safety.qp import JointQP, QPResult, solve_daqp, solve_joint_qp

Array = NDArray[np.float64]
SOFT = 8
"""daqp's sense flag of a soft constraint."""
_ZERO2 = np.zeros(2)
_ZERO2.flags.writeable = False  # shared by reports: nobody may write into it
_UNKNOWN3 = np.full(3, math.nan)
_UNKNOWN3.flags.writeable = False


class SafetyMode(enum.StrEnum):
    PAPER = "paper"  # AFC + hybrid law + QP joint limits: exactly the paper
    BARRIER = "barrier"  # paper + sclera-force barrier (default)
    OFF = "off"  # QP joint limits only, for studies

    @classmethod
    def parse(cls, value: str | SafetyMode) -> SafetyMode:
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(m.value for m in cls)
            raise ConfigError(f"unknown safety mode {value!r}; choose one of: {valid}") from None


class Fault(enum.IntEnum):
    OK = 0
    BAD_COMMAND = 1
    STALE_FORCE = 2
    SOLVER_FAILURE = 3
    INFEASIBLE = 4
    GUARDS_RELAXED = 5
    """No motion certifies the next tick (the guard rows are infeasible together with the joint
    limits): the arm takes the motion that violates them least (soft rows, joint limits hard)
    instead of stopping, since a stopped arm is pushed further by the eye and the other arm."""


class ArmInput(Protocol):
    """What the safety layer reads of one arm (``sherlearn.robot.sim.pair.ArmReading`` fits)."""

    @property
    def q(self) -> Array: ...
    @property
    def sclera_force(self) -> Array: ...
    @property
    def insertion_depth(self) -> float: ...
    @property
    def tip_pose(self) -> Array: ...
    @property
    def tip_force(self) -> Array: ...
    @property
    def force_stamp_s(self) -> float: ...
    @property
    def joint_stamp_s(self) -> float: ...
    @property
    def tip_stamp_s(self) -> float: ...


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of one arm's safety layer. Validated when built."""

    mode: SafetyMode = SafetyMode.BARRIER
    afc: AfcConfig = field(default_factory=AfcConfig)
    scaling: tuple[float, ...] = (1.0,) * 6
    """K = diag(kappa_1..kappa_6), Eq. (10). Identity when the source already scaled."""
    guards: GuardConfig = field(default_factory=GuardConfig)
    """Barrier mode's guards and the plant set they hold for (sherlearn.safety.guards)."""
    on_infeasible: str = "relax"
    """When no motion satisfies the guards and the joint limits: ``"relax"`` (default) takes
    the least-violating motion (Fault.GUARDS_RELAXED); ``"stop"`` stops the arm
    (Fault.INFEASIBLE). Measured on 6 randomised plants x 10^4 hostile ticks: stopping 203 mN
    and 958 ticks over 120 mN, relaxing 107 mN and none (the eye and the other arm push a
    stopped arm)."""
    max_command: tuple[float, float] = (1.0, 10.0)
    """|linear| [m/s] and |angular| [rad/s] components above these (80x and 19x the robots'
    speeds) are not a command but a fault (BAD_COMMAND)."""
    stale_after_s: float = 0.05
    """A force or joint reading older than this (10 FBG updates at 200 Hz) stops the arm."""
    twist_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 0.02, 0.02, 0.002)
    """W of the QP: linear [1], angular [m] (1 rad/s counts as 20 mm/s), roll about the shaft
    weighted low because SHER has no roll joint."""
    damping: float = 1e-8
    solver: str = "daqp"
    """qpsolvers backend; daqp was the fastest measured (benchmarks/safety_latency.py)."""

    def __post_init__(self) -> None:
        if len(self.scaling) != 6 or len(self.twist_weights) != 6:
            raise ConfigError("SafetyConfig.scaling and twist_weights need 6 values each")
        if self.on_infeasible not in ("relax", "stop"):
            raise ConfigError(f"SafetyConfig.on_infeasible must be 'relax' or 'stop', got "
                              f"{self.on_infeasible!r}")
        if not self.stale_after_s > 0:
            raise ConfigError("SafetyConfig.stale_after_s must be > 0")
        if not (len(self.max_command) == 2 and all(x > 0 for x in self.max_command)):
            raise ConfigError("SafetyConfig.max_command needs (linear m/s, angular rad/s) > 0")


def _fields_equal(a: tuple[object, ...], b: object) -> bool:
    if type(a) is not type(b):
        return False
    assert isinstance(b, tuple)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


class ArmReport(NamedTuple):
    """What one arm's safety layer decided at one tick."""

    fault: Fault
    message: str
    afc_active: tuple[bool, bool]
    desired_force_n: Array  # (2,)
    compliance_m_per_n: Array  # (2,)
    barrier_active: bool
    """The sclera-force guard bound the command (bit 0 of ``guards``)."""
    correction: float
    """|W J (q_dot - q_dot_free)| [m/s]: how far the applied motion is from the nominal one's
    unconstrained least-squares tracking (angular rows weighted as in the QP). Zero when AFC,
    barrier and limits all leave the command alone; the roll SHER cannot make does not count."""
    qp_status: str
    joint_velocity: Array  # (5,) what was sent
    applied_twist: Array  # (6,) J q_dot
    desired_twist: Array  # (6,) after Eq. (10)
    guards: int = 0
    """Bit i set: guard GUARD_NAMES[i] (sclera, retina, tip_force, near_retina_speed, depth)
    bound the command this tick."""
    retracting: bool = False
    """The operator's retract command was on (the minimum insertion lifted)."""

    def __eq__(self, other: object) -> bool:
        return _fields_equal(self, other)


    @property
    def intervened(self) -> bool:
        return bool(self.fault or any(self.afc_active) or self.guards
                    or self.correction > 1e-4)

    @property
    def guard_names(self) -> tuple[str, ...]:
        """The guards that bound the command this tick, by name."""
        return tuple(n for i, n in enumerate(GUARD_NAMES) if self.guards >> i & 1)


class ArmSafety:
    """The safety layer of one arm."""

    def __init__(self, robot: SherParams, config: SafetyConfig, dt_s: float) -> None:
        if dt_s <= 0:
            raise ConfigError("dt_s must be > 0")
        self.robot = robot
        self.config = config
        self.dt = dt_s
        self.kin = SherKinematics.from_params(robot)
        self._scaling = np.asarray(config.scaling, dtype=float)
        self._weights = np.asarray(config.twist_weights, dtype=float)
        self._q_min, self._q_max = robot.q_soft_min, robot.q_soft_max
        self._qd_max, self._qdd_max = robot.qd_max, robot.qdd_max
        self.axes = (AfcAxis(config.afc), AfcAxis(config.afc))
        self._buf = kernel.Buffers()
        self._buf.limits[:] = (self._q_min, self._q_max, self._qd_max, self._qdd_max)
        sc = self._buf.scalars
        sc[kernel.S_DT], sc[kernel.S_DAMPING] = dt_s, config.damping
        sc[kernel.S_LENGTH], sc[kernel.S_PITCH_OFFSET] = self.kin.tool_length, self.kin.pitch_offset
        self._buf.set_guards(config.guards, dt_s, config.mode is SafetyMode.BARRIER)
        self._max_lin, self._max_ang = config.max_command
        self.retracting = False
        self.reset()

    def _solve(self, rows: int, soft: bool = False) -> QPResult:
        """The QP that :func:`kernel.prepare` left in the buffers (the same matrices
        :func:`~sherlearn.safety.qp.build_joint_qp` builds, tests/test_safety_kernel.py).
        ``soft``: the guard rows as daqp soft constraints (slack weight 1e6), the joint limits
        hard."""
        b, n = self._buf, 5 + rows
        if soft:  # every guard soft but the port's acceleration box
            sense = b.sense[:n].copy()
            sense[5:] = np.where(b.groups[:rows] == PORT_ACCEL, 0, SOFT)
            return solve_daqp(b.P, b.c, b.G[:rows], b.upper[:n], b.lower[:n], sense)
        if self.config.solver == "daqp":  # crossed bounds were caught by kernel.prepare
            return solve_daqp(b.P, b.c, b.G[:rows], b.upper[:n], b.lower[:n], b.sense[:n])
        qp = JointQP(b.P.copy(), b.c.copy(), b.G[:rows].copy(), b.upper[5:n].copy(),
                     b.lower[:5].copy(), b.upper[:5].copy())
        return solve_joint_qp(qp, self.config.solver)

    def reset(self) -> None:
        for ax in self.axes:
            ax.reset()
        self._prev_force: tuple[float, float, float] | None = None  # fx, fy, stamp
        self._step_n: tuple[float, float] = (0.0, 0.0)
        self._rates: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # v_k-1, v_k-2

    def _stop(self, fault: Fault, message: str, twist: Array) -> tuple[Array, ArmReport]:
        zero = np.zeros(5)
        self._rates = (0.0, 0.0) + self._rates[:2]
        return zero, ArmReport(
            fault, message, (False, False), np.zeros(2),
            np.array([a.alpha for a in self.axes]), False,
            float(np.linalg.norm(np.nan_to_num(twist))), fault.name.lower(), zero, np.zeros(6),
            np.zeros(6), 0, self.retracting,
        )

    def step(self, nominal: Array, reading: ArmInput | None, t_s: float) -> tuple[Array, ArmReport]:
        """One tick: nominal body twist (6,) [m/s, rad/s] -> joint velocities (5,)."""
        cfg = self.config
        nominal = np.asarray(nominal, dtype=float)
        bad = self._bad_command(nominal)
        if bad:
            if cfg.mode is not SafetyMode.BARRIER:
                return self._stop(Fault.BAD_COMMAND, bad, np.zeros(6))
            # barrier mode brakes through the guards: a stop is a velocity step too, which a
            # damped port turns into a force jump
            nominal = np.zeros(6)
        stale = self._stale(reading, t_s)
        if stale:  # no guards without readings: stop (a bad command is said first)
            fault = Fault.BAD_COMMAND if bad else Fault.STALE_FORCE
            return self._stop(fault, f"{bad}; {stale}" if bad else stale, nominal)
        assert reading is not None
        force = np.asarray(reading.sclera_force, dtype=float)
        q = np.asarray(reading.q, dtype=float)
        fx, fy = float(force[0]), float(force[1])

        active = (False, False)
        f_d: Array = _ZERO2
        desired: Array
        if bad:
            desired = nominal
        elif cfg.mode is not SafetyMode.OFF:
            ox = self.axes[0].step(fx, t_s, self.dt)
            oy = self.axes[1].step(fy, t_s, self.dt)
            active = (ox.active, oy.active)
            f_d = np.array([ox.desired_force_n, oy.desired_force_n])
            desired = hybrid_twist(nominal, self._scaling, active,
                                   (ox.velocity_mps, oy.velocity_mps))
        else:
            desired = self._scaling * nominal
        alpha = np.array([self.axes[0].alpha, self.axes[1].alpha])
        depth = float(reading.insertion_depth)
        if not math.isfinite(depth):
            depth = 0.0
        b = self._buf
        sc = b.scalars
        sc[kernel.S_DEPTH] = depth
        sc[kernel.S_RETRACT] = float(self.retracting)
        if sc[kernel.S_GUARDS]:
            self._guard_state(fx, fy, float(reading.force_stamp_s), reading, t_s)
        rows = kernel.prepare(q, force, desired, self._weights, b.limits, sc, b.state, b.jac,
                              b.P, b.c, b.G, b.upper, b.lower, b.groups)
        res = self._solve(rows) if rows >= 0 else QPResult(None, "infeasible")
        fault, message = (Fault.BAD_COMMAND, bad + "; braking") if bad else (Fault.OK, "")
        if (res.qd is None and res.status == "infeasible" and rows > 0
                and cfg.on_infeasible == "relax"):
            res = self._solve(rows, soft=True)
            relaxed = f"guards relaxed ({rows} rows infeasible)"
            fault, message = ((fault, f"{message}, {relaxed}") if bad
                              else (Fault.GUARDS_RELAXED, relaxed))
        if res.qd is None:
            fault = Fault.INFEASIBLE if res.status == "infeasible" else Fault.SOLVER_FAILURE
            why = f"{rows} guard rows" if rows >= 0 else "joint bounds crossed: a joint is past its limit"
            return self._stop(fault, f"QP {res.status} ({why})", nominal)
        qd, applied, rate_x, rate_y, guards, correction = kernel.finish(
            res.qd, b.jac, b.P, b.G, b.upper, b.lower, rows, b.groups, self._weights,
            self._scaling * nominal, depth, active[0] or active[1])
        self._rates = (rate_x, rate_y) + self._rates[:2]
        report = ArmReport(fault, message, active, f_d, alpha, bool(guards & 1), correction,
                           res.status, qd, applied, desired, guards, self.retracting)
        return qd, report

    def _stale(self, reading: ArmInput | None, t_s: float) -> str:
        """Why the readings cannot be used, or "" when they can."""
        if reading is None:
            return "no force reading"
        force = np.asarray(reading.sclera_force, dtype=float)
        q = np.asarray(reading.q, dtype=float)
        if (force.shape != (2,) or q.shape != (5,) or not kernel.all_finite(force)
                or not kernel.all_finite(q)):
            return "force or joint reading missing or non-finite"
        bound = self.config.stale_after_s
        for what, stamp in (("force", reading.force_stamp_s), ("joint", reading.joint_stamp_s)):
            age = t_s - stamp
            if not age <= bound:  # NaN or missing stamps count as stale
                return f"{what} reading {age * 1e3:.0f} ms old (bound {bound * 1e3:.0f} ms)"
        return ""

    def _bad_command(self, nominal: Array) -> str:
        """Why ``nominal`` is not a command, or "" when it is one (checked compiled)."""
        if nominal.shape == (6,):
            code = kernel.command_check(nominal, self._max_lin, self._max_ang)
            if code == 0:
                return ""
            if code == 2:
                lin, ang = float(np.abs(nominal[:3]).max()), float(np.abs(nominal[3:]).max())
                return (f"nominal twist out of range: |v| {lin:.3g} m/s, |w| {ang:.3g} rad/s "
                        f"(bounds {self._max_lin:g} m/s, {self._max_ang:g} rad/s)")
        return (f"nominal twist must be 6 finite floats (m/s, rad/s), got shape "
                f"{nominal.shape}" + ("" if nominal.shape != (6,) else " with non-finite values"))

    def _guard_state(self, fx: float, fy: float, stamp: float, reading: ArmInput,
                     t_s: float) -> None:
        """The guards' inputs (sherlearn.safety.guards.GuardInput) into the state vector: the
        force's measured change per tick (from the last two readings' stamps; a reading
        without a new stamp keeps the last change), the last two port rates, the tip."""
        prev = self._prev_force
        if prev is not None and stamp > prev[2]:
            scale = self.dt / (stamp - prev[2])
            self._step_n = ((fx - prev[0]) * scale, (fy - prev[1]) * scale)
        elif prev is None:
            self._step_n = (0.0, 0.0)
        if prev is None or stamp > prev[2]:
            self._prev_force = (fx, fy, stamp)
        tip = np.asarray(reading.tip_force, dtype=float)
        if not t_s - reading.tip_stamp_s <= self.config.stale_after_s:
            tip = _UNKNOWN3  # an old tip force is no tip force: the speed cap holds everywhere
        r = self._rates
        kernel.fill_state(self._buf.state, self._step_n[0], self._step_n[1], r[0], r[1], r[2],
                          r[3], np.asarray(reading.tip_pose, dtype=float), tip)


@dataclass(frozen=True)
class PairReport:
    right: ArmReport
    left: ArmReport

    def __getitem__(self, arm: str) -> ArmReport:
        return self.right if arm == "right" else self.left

    def features(self) -> dict[str, NDArray[np.float32]]:
        """The ``safety.*`` features of sherlearn.features, as float32 arrays."""
        r, lf = self.right, self.left
        f32 = np.float32
        return {
            "safety.applied_joint_velocity": np.concatenate([r.joint_velocity, lf.joint_velocity]).astype(f32),
            "safety.applied_twist": np.concatenate([r.applied_twist, lf.applied_twist]).astype(f32),
            "safety.afc_active": np.array([*r.afc_active, *lf.afc_active], dtype=f32),
            "safety.desired_force": np.concatenate([r.desired_force_n, lf.desired_force_n]).astype(f32),
            "safety.compliance": np.concatenate([r.compliance_m_per_n, lf.compliance_m_per_n]).astype(f32),
            "safety.barrier_active": np.array([r.barrier_active, lf.barrier_active], dtype=f32),
            "safety.correction": np.array([r.correction, lf.correction], dtype=f32),
            "safety.fault": np.array([int(r.fault), int(lf.fault)], dtype=f32),
            "safety.guards": np.array([r.guards, lf.guards], dtype=f32),
            "safety.retracting": np.array([r.retracting, lf.retracting], dtype=f32),
        }


class SafetyLayer:
    """Both arms' safety layers; the pair entry point used by every loop.

    Args:
        mode: ``"barrier"`` (default), ``"paper"`` or ``"off"``.
        dt_s: control period [s].
        config: per-arm settings; ``mode`` overrides their mode.
    """

    def __init__(self, mode: str | SafetyMode = SafetyMode.BARRIER, dt_s: float = 0.01,
                 config: SafetyConfig | None = None) -> None:
        self.mode = SafetyMode.parse(mode)
        base = config or SafetyConfig()
        cfg = SafetyConfig(**{**base.__dict__, "mode": self.mode})
        self.arms = {arm: ArmSafety(ROBOTS[arm], cfg, dt_s) for arm in ARMS}
        self.dt = dt_s

    def reset(self) -> None:
        for a in self.arms.values():
            a.reset()
            a.retracting = False

    def retract(self, arm: str, on: bool = True) -> None:
        """The operator's named retract command: while on, ``arm``'s minimum insertion is lifted
        so the tool may leave its port (every report says so: ``ArmReport.retracting``)."""
        if arm not in self.arms:
            raise ConfigError(f"unknown arm {arm!r}; choose one of: {', '.join(ARMS)}")
        self.arms[arm].retracting = bool(on)

    def tick(self, nominal: Array, readings: Mapping[str, ArmInput | None],
             t_s: float) -> tuple[SafeCommand, PairReport]:
        """Nominal (12,) = right twist then left twist -> a SafeCommand and the report."""
        arr = np.asarray(nominal, dtype=float)
        parts: list[Array]
        if arr.shape != (12,):
            parts = [np.full(6, np.nan), np.full(6, np.nan)]
        else:
            parts = [arr[:6], arr[6:]]
        qd: dict[str, Array] = {}
        reports: dict[str, ArmReport] = {}
        for part, arm in zip(parts, ARMS, strict=True):
            qd[arm], reports[arm] = self.arms[arm].step(part, readings.get(arm), t_s)
        return mint(qd, t_s), PairReport(reports["right"], reports["left"])
