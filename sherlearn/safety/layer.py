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

import math
from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.kinematics import SherKinematics
from sherlearn.params import ARMS, CONTROL_DT_S, ROBOTS, SherParams
from sherlearn.safety import kernel
from sherlearn.safety.afc import AfcAxis, hybrid_twist
from sherlearn.safety.command import SafeCommand, mint
from sherlearn.safety.config import SafetyConfig, SafetyMode
from sherlearn.safety.guards import PORT_ACCEL
from sherlearn.safety.qp import JointQP, QPResult, solve_daqp, solve_joint_qp
from sherlearn.safety.report import ArmReport, Fault, PairReport

__all__ = ["ArmInput", "ArmReport", "ArmSafety", "Fault", "PairReport", "SafetyConfig",
           "SafetyLayer", "SafetyMode"]

Array = NDArray[np.float64]
SOFT = 8
"""daqp's sense flag of a soft constraint."""
_ZERO2 = np.zeros(2)
_ZERO2.flags.writeable = False  # shared by reports: nobody may write into it
_UNKNOWN3 = np.full(3, math.nan)
_UNKNOWN3.flags.writeable = False


class ArmInput(Protocol):
    """What the safety layer reads of one arm (``sherlearn.robot.readings.ArmReading`` fits)."""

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
        nominal = np.asarray(nominal, dtype=float)
        bad = self._bad_command(nominal)
        if bad:
            if self.config.mode is not SafetyMode.BARRIER:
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
        fx, fy = float(force[0]), float(force[1])
        active, f_d, desired = self._desired(nominal, fx, fy, t_s, bool(bad))
        alpha = np.array([self.axes[0].alpha, self.axes[1].alpha])
        depth = float(reading.insertion_depth)
        if not math.isfinite(depth):
            depth = 0.0
        rows = self._prepare(reading, force, desired, depth, t_s)
        res, fault, message = self._solve_relaxing(rows, bad)
        if res.qd is None:
            fault = Fault.INFEASIBLE if res.status == "infeasible" else Fault.SOLVER_FAILURE
            why = f"{rows} guard rows" if rows >= 0 else "joint bounds crossed: a joint is past its limit"
            return self._stop(fault, f"QP {res.status} ({why})", nominal)
        b = self._buf
        qd, applied, rate_x, rate_y, guards, correction = kernel.finish(
            res.qd, b.jac, b.P, b.G, b.upper, b.lower, rows, b.groups, self._weights,
            self._scaling * nominal, depth, active[0] or active[1])
        self._rates = (rate_x, rate_y) + self._rates[:2]
        report = ArmReport(fault, message, active, f_d, alpha, bool(guards & 1), correction,
                           res.status, qd, applied, desired, guards, self.retracting)
        return qd, report

    def _desired(self, nominal: Array, fx: float, fy: float, t_s: float,
                 bad: bool) -> tuple[tuple[bool, bool], Array, Array]:
        """Step 1: the AFC's switching and Eq. (10). (active axes, f_d (2,), desired twist)."""
        if bad:
            return (False, False), _ZERO2, nominal
        if self.config.mode is SafetyMode.OFF:
            return (False, False), _ZERO2, self._scaling * nominal
        ox = self.axes[0].step(fx, t_s, self.dt)
        oy = self.axes[1].step(fy, t_s, self.dt)
        active = (ox.active, oy.active)
        f_d = np.array([ox.desired_force_n, oy.desired_force_n])
        desired = hybrid_twist(nominal, self._scaling, active, (ox.velocity_mps, oy.velocity_mps))
        return active, f_d, desired

    def _prepare(self, reading: ArmInput, force: Array, desired: Array, depth: float,
                 t_s: float) -> int:
        """Steps 2-3 into the buffers (guard rows in barrier mode, the QP): the number of guard
        rows, or -1 when the joint bounds cross (kernel.prepare)."""
        b = self._buf
        sc = b.scalars
        sc[kernel.S_DEPTH] = depth
        sc[kernel.S_RETRACT] = float(self.retracting)
        if sc[kernel.S_GUARDS]:
            self._guard_state(float(force[0]), float(force[1]), float(reading.force_stamp_s),
                              reading, t_s)
        q = np.asarray(reading.q, dtype=float)
        return kernel.prepare(q, force, desired, self._weights, b.limits, sc, b.state, b.jac,
                              b.P, b.c, b.G, b.upper, b.lower, b.groups)

    def _solve_relaxing(self, rows: int, bad: str) -> tuple[QPResult, Fault, str]:
        """The QP; if the guards make it infeasible and ``on_infeasible`` is "relax", again with
        the guard rows soft. (result, fault, message) of a solved tick."""
        res = self._solve(rows) if rows >= 0 else QPResult(None, "infeasible")
        fault, message = (Fault.BAD_COMMAND, bad + "; braking") if bad else (Fault.OK, "")
        if (res.qd is None and res.status == "infeasible" and rows > 0
                and self.config.on_infeasible == "relax"):
            res = self._solve(rows, soft=True)
            relaxed = f"guards relaxed ({rows} rows infeasible)"
            fault, message = ((fault, f"{message}, {relaxed}") if bad
                              else (Fault.GUARDS_RELAXED, relaxed))
        return res, fault, message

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


class SafetyLayer:
    """Both arms' safety layers; the pair entry point used by every loop.

    Args:
        mode: ``"barrier"`` (default), ``"paper"`` or ``"off"``.
        dt_s: control period [s] (default sherlearn.params.CONTROL_DT_S).
        config: per-arm settings; ``mode`` overrides their mode.
    """

    def __init__(self, mode: str | SafetyMode = SafetyMode.BARRIER, dt_s: float = CONTROL_DT_S,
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
