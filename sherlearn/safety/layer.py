"""The safety layer: the one way from a nominal twist to a robot's joint velocities.

Per arm, each control tick (the arms are independent: no registration between the robots)::

    nominal body twist (6,) --validate--> [fault: stop the arm]
      force reading --fresh?--> [stale/missing: stop the arm]
      1. AFC + switching policy (Alg. 1) + hybrid law (Eq. 10)    modes paper, barrier
      2. sclera-force barrier rows (predicted |F| after one tick)  mode barrier
      3. QP: joint speed and position limits (+ barrier)           all modes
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
from sherlearn.params import ARMS, ROBOTS, SCLERA_LIMIT_N, SherParams
from sherlearn.safety import kernel
from sherlearn.safety.afc import AfcAxis, AfcConfig, hybrid_twist
from sherlearn.safety.command import SafeCommand, mint
from sherlearn.safety.qp import JointQP, QPResult, solve_daqp, solve_joint_qp

Array = NDArray[np.float64]
_ZERO2 = np.zeros(2)
_ZERO2.flags.writeable = False  # shared by reports: nobody may write into it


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


class ArmInput(Protocol):
    """What the safety layer reads of one arm (``sherlearn.env.sim.ArmReading`` fits)."""

    @property
    def q(self) -> Array: ...
    @property
    def sclera_force(self) -> Array: ...
    @property
    def insertion_depth(self) -> float: ...
    @property
    def force_stamp_s(self) -> float: ...
    @property
    def joint_stamp_s(self) -> float: ...


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of one arm's safety layer. Validated when built."""

    mode: SafetyMode = SafetyMode.BARRIER
    afc: AfcConfig = field(default_factory=AfcConfig)
    scaling: tuple[float, ...] = (1.0,) * 6
    """K = diag(kappa_1..kappa_6), Eq. (10). Identity when the source already scaled."""
    limit_n: float = SCLERA_LIMIT_N
    margin_n: float = 0.010
    """The barrier keeps the predicted force under limit - margin = 110 mN, which leaves 10 mN
    for the FBG's noise and bias and for one tick of model error."""
    engage_ratio: float = 0.5
    """The barrier rows are added once |F| > engage_ratio * (limit - margin)."""
    port_stiffness_npm: float = 100.0
    """Geometric prior of the lateral stiffness at the port; k_hat = max(prior, 1/alpha)."""
    disturbance_filter: float = 0.5
    """Low-pass factor for the force rate the arm's own motion does not explain."""
    disturbance_max_nps: float = 2.0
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
        if not 0.0 < self.margin_n < self.limit_n:
            raise ConfigError("SafetyConfig.margin_n must be in (0, limit_n)")
        for name in ("stale_after_s", "port_stiffness_npm", "disturbance_max_nps"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"SafetyConfig.{name} must be > 0")
        if not 0.0 <= self.disturbance_filter < 1.0:
            raise ConfigError("SafetyConfig.disturbance_filter must be in [0, 1)")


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
    correction: float
    """|W J (q_dot - q_dot_free)| [m/s]: how far the applied motion is from the nominal one's
    unconstrained least-squares tracking (angular rows weighted as in the QP). Zero when AFC,
    barrier and limits all leave the command alone; the roll SHER cannot make does not count."""
    qp_status: str
    joint_velocity: Array  # (5,) what was sent
    applied_twist: Array  # (6,) J q_dot
    desired_twist: Array  # (6,) after Eq. (10)

    def __eq__(self, other: object) -> bool:
        return _fields_equal(self, other)


    @property
    def intervened(self) -> bool:
        return bool(self.fault or any(self.afc_active) or self.barrier_active
                    or self.correction > 1e-4)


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
        sc[kernel.S_LIMIT] = config.limit_n - config.margin_n
        sc[kernel.S_ENGAGE] = config.engage_ratio * sc[kernel.S_LIMIT]
        sc[kernel.S_BARRIER] = float(config.mode is SafetyMode.BARRIER)
        self.reset()

    def _solve(self, rows: int) -> QPResult:
        """The QP that :func:`kernel.prepare` left in the buffers (the same matrices
        :func:`~sherlearn.safety.qp.build_joint_qp` builds, tests/test_safety_kernel.py)."""
        b, n = self._buf, 5 + rows
        if self.config.solver == "daqp":  # crossed bounds were caught by kernel.prepare
            return solve_daqp(b.P, b.c, b.G[:rows], b.upper[:n], b.lower[:n], b.sense[:n])
        qp = JointQP(b.P.copy(), b.c.copy(), b.G[:rows].copy(), b.upper[5:n].copy(),
                     b.lower[:5].copy(), b.upper[:5].copy())
        return solve_joint_qp(qp, self.config.solver)

    def reset(self) -> None:
        for ax in self.axes:
            ax.reset()
        self._prev_force: tuple[float, float] | None = None
        self._prev_port_rate: tuple[float, float] = (0.0, 0.0)
        self._disturbance: tuple[float, float] = (0.0, 0.0)

    def _stop(self, fault: Fault, message: str, twist: Array) -> tuple[Array, ArmReport]:
        zero = np.zeros(5)
        self._prev_force = None
        return zero, ArmReport(
            fault, message, (False, False), np.zeros(2),
            np.array([a.alpha for a in self.axes]), False,
            float(np.linalg.norm(np.nan_to_num(twist))), fault.name.lower(), zero, np.zeros(6),
            np.zeros(6),
        )

    def step(self, nominal: Array, reading: ArmInput | None, t_s: float) -> tuple[Array, ArmReport]:
        """One tick: nominal body twist (6,) [m/s, rad/s] -> joint velocities (5,)."""
        cfg = self.config
        nominal = np.asarray(nominal, dtype=float)
        if nominal.shape != (6,) or not kernel.all_finite(nominal):
            return self._stop(Fault.BAD_COMMAND,
                              f"nominal twist must be 6 finite floats (m/s, rad/s), got shape "
                              f"{nominal.shape}" + ("" if nominal.shape != (6,) else
                                                    " with non-finite values"), np.zeros(6))
        if reading is None:
            return self._stop(Fault.STALE_FORCE, "no force reading", nominal)
        force = np.asarray(reading.sclera_force, dtype=float)
        q = np.asarray(reading.q, dtype=float)
        if (force.shape != (2,) or q.shape != (5,) or not kernel.all_finite(force)
                or not kernel.all_finite(q)):
            return self._stop(Fault.STALE_FORCE, "force or joint reading missing or non-finite",
                              nominal)
        for what, stamp in (("force", reading.force_stamp_s), ("joint", reading.joint_stamp_s)):
            age = t_s - stamp
            if not age <= cfg.stale_after_s:  # NaN or missing stamps count as stale
                return self._stop(Fault.STALE_FORCE,
                                  f"{what} reading {age * 1e3:.0f} ms old (bound "
                                  f"{cfg.stale_after_s * 1e3:.0f} ms)", nominal)
        fx, fy = float(force[0]), float(force[1])

        active = (False, False)
        f_d: Array = _ZERO2
        desired: Array
        if cfg.mode is not SafetyMode.OFF:
            ox = self.axes[0].step(fx, t_s, self.dt)
            oy = self.axes[1].step(fy, t_s, self.dt)
            active = (ox.active, oy.active)
            f_d = np.array([ox.desired_force_n, oy.desired_force_n])
            desired = hybrid_twist(nominal, self._scaling, active,
                                   (ox.velocity_mps, oy.velocity_mps))
        else:
            desired = self._scaling * nominal
        ax_, ay_ = self.axes[0].alpha, self.axes[1].alpha
        alpha = np.array([ax_, ay_])
        k_hat = max(cfg.port_stiffness_npm, 1.0 / max(min(ax_, ay_), 1e-9))
        depth = float(reading.insertion_depth)
        if not math.isfinite(depth):
            depth = 0.0

        # Force rate the arm's own last motion does not explain (the other arm, the eye).
        if self._prev_force is not None:
            a = cfg.disturbance_filter
            ex = (fx - self._prev_force[0]) / self.dt - k_hat * self._prev_port_rate[0]
            ey = (fy - self._prev_force[1]) / self.dt - k_hat * self._prev_port_rate[1]
            dx = a * self._disturbance[0] + (1.0 - a) * ex
            dy = a * self._disturbance[1] + (1.0 - a) * ey
            norm = math.hypot(dx, dy)
            if norm > cfg.disturbance_max_nps:
                dx, dy = dx * cfg.disturbance_max_nps / norm, dy * cfg.disturbance_max_nps / norm
            self._disturbance = (dx, dy)
        self._prev_force = (fx, fy)

        b = self._buf
        sc = b.scalars
        sc[kernel.S_K_HAT], sc[kernel.S_DEPTH] = k_hat, depth
        sc[kernel.S_DIST_X], sc[kernel.S_DIST_Y] = self._disturbance
        rows = kernel.prepare(q, force, desired, self._weights, b.limits, sc, b.jac, b.P, b.c,
                              b.G, b.upper, b.lower)
        res = self._solve(rows) if rows >= 0 else QPResult(None, "infeasible")
        if res.qd is None:
            fault = Fault.INFEASIBLE if res.status == "infeasible" else Fault.SOLVER_FAILURE
            self._prev_port_rate = (0.0, 0.0)
            why = f"{rows} barrier rows" if rows >= 0 else "joint bounds crossed: a joint is past its limit"
            zero, rep = self._stop(fault, f"QP {res.status} ({why})", nominal)
            self._prev_force = (fx, fy)
            return zero, rep
        qd, applied, rate_x, rate_y, barrier_on, correction = kernel.finish(
            res.qd, b.jac, b.P, b.G, b.upper, b.lower, rows, self._weights,
            self._scaling * nominal, depth, active[0] or active[1])
        self._prev_port_rate = (rate_x, rate_y)
        report = ArmReport(Fault.OK, "", active, f_d, alpha, barrier_on, correction,
                           res.status, qd, applied, desired)
        return qd, report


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
