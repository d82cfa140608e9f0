r"""The mid-level optimizer: joint velocities from a desired body twist, as a QP.

.. math::
    \min_{\dot q}\ \tfrac12\|W(J\dot q - \dot X_{des})\|^2 + \tfrac{\lambda}{2}\|\dot q\|^2
    \quad \text{s.t.}\quad lb \le \dot q \le ub,\quad G\dot q \le h

- ``lb, ub``: the joint speed limits, and the joint position limits reached no faster than the
  servo can stop (:math:`|\dot q| \le \sqrt{2 a (q_{lim} - q)}`) and never passed within a tick.
- ``G, h`` (barrier mode): the guards of :mod:`sherlearn.safety.guards` (sclera force robust
  over a plant set, retina, tip force, insertion range). The sclera force changes with the
  lateral velocity of the shaft at the port, :math:`v = P_d J \dot q` with
  :math:`P_d = [[1,0,0,0,-d,0],[0,1,0,d,0,0]]` (d: insertion depth, {B} at the tip).

:func:`build_joint_qp` makes the matrices (tests inspect them); :func:`solve_joint_qp` solves.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import daqp
import numpy as np
import qpsolvers
from numpy.typing import NDArray

Array = NDArray[np.float64]


class JointQP(NamedTuple):
    """One arm's QP in qpsolvers' form (P, q, G, h, lb, ub); G and h may be empty."""

    P: Array
    q: Array
    G: Array
    h: Array
    lb: Array
    ub: Array

    @property
    def barrier_rows(self) -> int:
        return int(self.G.shape[0])


def joint_bounds(
    q: Array, q_min: Array, q_max: Array, qd_max: Array, qdd_max: Array, dt: float
) -> tuple[Array, Array]:
    """Velocity bounds that keep the joints inside their limits one tick later.

    Per joint: ``ub = min(qd_max, sqrt(2 a (q_max - q)), (q_max - q) / dt)`` and the mirror
    image for ``lb`` (scalar loop: five joints cost less in Python floats than in numpy calls).
    """
    lb, ub = [], []
    for qi, lo, hi, v, a in zip(q.tolist(), q_min.tolist(), q_max.tolist(), qd_max.tolist(),
                                qdd_max.tolist(), strict=True):
        up, dn = hi - qi, qi - lo
        ub.append(min(v, math.sqrt(2.0 * a * up) if up > 0.0 else 0.0, up / dt))
        lb.append(max(-v, -math.sqrt(2.0 * a * dn) if dn > 0.0 else 0.0, -dn / dt))
    return np.array(lb), np.array(ub)


def port_map(depth_m: float) -> Array:
    """P_d: body twist at the tip -> lateral velocity of the shaft point at the port, in {B}."""
    return np.array([[1.0, 0.0, 0.0, 0.0, -depth_m, 0.0], [0.0, 1.0, 0.0, depth_m, 0.0, 0.0]])


NO_LOWER = -1e30
"""daqp's lower bound for a one-sided row (the guard rows: G q_dot <= h)."""


def build_joint_qp(
    jac: Array,
    twist: Array,
    weights: Array,
    damping: float,
    lb: Array,
    ub: Array,
    barrier: tuple[Array, Array] | None = None,
) -> JointQP:
    """Matrices of the QP for one arm (see the module docstring)."""
    jw = jac * weights[:, None]
    p = jw.T @ jw
    p.flat[:: p.shape[0] + 1] += damping
    c = -(jw.T @ (weights * twist))
    if barrier is None or barrier[0].shape[0] == 0:
        return JointQP(P=p, q=c, G=_NO_ROWS, h=_NO_RHS, lb=lb, ub=ub)
    return JointQP(P=p, q=c, G=barrier[0], h=barrier[1], lb=lb, ub=ub)


_NO_ROWS = np.zeros((0, 5))
_NO_RHS = np.zeros(0)
_PRIMAL_TOL = 1e-9
"""daqp's feasibility tolerance. Its default (1e-6) let a barrier row in newtons end 3.6e-7 N
outside (a hypothesis counterexample, kept in tests/test_safety_qp.py); 1e-9 N costs one more
active-set iteration at most (measured 3.56 -> 3.72 us per solve)."""


class QPResult(NamedTuple):
    qd: Array | None
    status: str  # "ok" | "infeasible" | "solver_failure"


def solve_daqp(P: Array, c: Array, G: Array, upper: Array, lower: Array,
               sense: NDArray[np.intc]) -> QPResult:
    """daqp called directly: the same solver qpsolvers wraps, without ~15 us of checks.
    ``upper``/``lower``: the simple bounds on all variables, then the bounds of the rows of G.
    The caller makes sure the simple bounds do not cross (:func:`solve_joint_qp` checks;
    the safety layer's ``kernel.prepare`` reports it)."""
    try:
        x, _, flag, _ = daqp.solve(P, c, G, upper, lower, sense, primal_tol=_PRIMAL_TOL)
    except Exception:  # noqa: BLE001 - reported as a solver failure
        return QPResult(None, "solver_failure")
    if flag == -1:
        return QPResult(None, "infeasible")
    if flag < 1 or not math.isfinite(float(x.sum())):
        return QPResult(None, "solver_failure")
    return QPResult(x, "ok")


def solve_joint_qp(qp: JointQP, solver: str = "daqp") -> QPResult:
    """Solve; an infeasible or failed problem returns ``qd=None`` with its status.

    ``solver="daqp"`` calls daqp directly (fastest measured, benchmarks/safety_latency.py);
    any other name goes through ``qpsolvers.solve_qp(..., solver=name)``, e.g. ``"quadprog"``,
    ``"proxqp"``, ``"osqp"``, or ``"qpsolvers:daqp"`` for daqp through qpsolvers.
    """
    if (qp.lb > qp.ub + 1e-12).any():
        return QPResult(None, "infeasible")
    if solver == "daqp":
        m = qp.h.shape[0]
        upper = np.concatenate((qp.ub, qp.h))
        lower = np.concatenate((qp.lb, np.full(m, NO_LOWER)))
        return solve_daqp(qp.P, qp.q, qp.G, upper, lower, np.zeros(upper.shape[0], np.intc))
    solver = solver.removeprefix("qpsolvers:")
    g = qp.G if qp.G.shape[0] else None
    h = qp.h if qp.G.shape[0] else None
    try:
        x = qpsolvers.solve_qp(qp.P, qp.q, g, h, lb=qp.lb, ub=qp.ub, solver=solver)
    except Exception:  # noqa: BLE001 - any backend error is a solver failure, reported
        return QPResult(None, "solver_failure")
    if x is None:
        return QPResult(None, "infeasible")
    if not np.all(np.isfinite(x)):
        return QPResult(None, "solver_failure")
    return QPResult(np.asarray(x, dtype=float), "ok")
