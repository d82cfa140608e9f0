r"""The safety layer's arithmetic for one arm and one tick, compiled (numba).

The definitions live in :mod:`sherlearn.safety.qp` (``joint_bounds``, ``barrier_rows``,
``build_joint_qp``) and :mod:`sherlearn.kinematics` (``body_jacobian_closed_form``): readable
numpy, what the tests and the docs use. Here the same arithmetic runs in two compiled calls per
arm and tick around the solver, writing into buffers allocated once, because at 100 Hz x 2 arms
the Python overhead of ~40 small numpy calls cost more than the QP itself (profile in
benchmarks/README.md). ``tests/test_safety_kernel.py`` pins these to the definitions.

:func:`prepare` fills the QP of the module docstring of :mod:`sherlearn.safety.qp` in daqp's
form (simple bounds first, then the barrier rows with a lower bound of -inf);
:func:`finish` clips the solution to the joint bounds and measures what the report needs.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from sherlearn.safety.qp import BARRIER_HALF_ANGLE_RAD, COS_HALF, NO_LOWER

Array = NDArray[np.float64]

# Layout of the scalar vector passed to prepare().
S_DT, S_K_HAT, S_DEPTH, S_LIMIT, S_ENGAGE, S_DIST_X, S_DIST_Y = range(7)
S_LENGTH, S_PITCH_OFFSET, S_DAMPING, S_BARRIER = range(7, 11)
S_HALF, S_COS_HALF = 11, 12  # the barrier's half angle, from sherlearn.safety.qp
N_SCALARS = 13


class Buffers:
    """Per-arm work arrays, allocated once."""

    def __init__(self) -> None:
        self.scalars = np.zeros(N_SCALARS)
        # passed in, not read as globals: numba freezes globals into its on-disk cache, which
        # does not notice an edit to qp.py
        self.scalars[S_HALF], self.scalars[S_COS_HALF] = BARRIER_HALF_ANGLE_RAD, COS_HALF
        self.limits = np.zeros((4, 5))  # q_min, q_max, qd_max, qdd_max
        self.jac = np.zeros((6, 5))
        self.P = np.zeros((5, 5))
        self.c = np.zeros(5)
        self.G = np.zeros((3, 5))
        self.upper = np.zeros(8)
        self.lower = np.full(8, NO_LOWER)
        self.sense = np.zeros(8, dtype=np.intc)


@numba.njit(cache=True)
def prepare(q: Array, force: Array, desired: Array, weights: Array, limits: Array,
            s: Array, jac: Array, P: Array, c: Array, G: Array, upper: Array,
            lower: Array) -> int:
    """Jacobian, joint bounds, barrier rows and QP matrices; returns the barrier row count, or
    -1 when the joint bounds leave no velocity (lower > upper: the QP is infeasible)."""
    dt = s[S_DT]
    # body_jacobian_closed_form
    ca, sa = math.cos(q[3]), math.sin(q[3])
    pt = q[4] + s[S_PITCH_OFFSET]
    cc, sc = math.cos(pt), math.sin(pt)
    length = s[S_LENGTH]
    jac[:] = 0.0
    jac[0, 0], jac[0, 1], jac[0, 2], jac[0, 4] = ca * cc, sa * cc, -sc, length
    jac[1, 0], jac[1, 1], jac[1, 3] = -sa, ca, length * sc
    jac[2, 0], jac[2, 1], jac[2, 2] = ca * sc, sa * sc, cc
    jac[3, 3], jac[4, 4], jac[5, 3] = -sc, 1.0, cc
    # joint_bounds
    for i in range(5):
        up, dn = limits[1, i] - q[i], q[i] - limits[0, i]
        v, a = limits[2, i], limits[3, i]
        upper[i] = min(v, math.sqrt(2.0 * a * up) if up > 0.0 else 0.0, up / dt)
        lower[i] = max(-v, -math.sqrt(2.0 * a * dn) if dn > 0.0 else 0.0, -dn / dt)
        if lower[i] > upper[i] + 1e-12:
            return -1
    # build_joint_qp: P = (W J)^T (W J) + damping I, c = -(W J)^T (W twist)
    for i in range(5):
        acc_c = 0.0
        for k in range(6):
            acc_c += jac[k, i] * weights[k] * weights[k] * desired[k]
        c[i] = -acc_c
        for j in range(i, 5):
            acc = 0.0
            for k in range(6):
                acc += jac[k, i] * jac[k, j] * weights[k] * weights[k]
            P[i, j] = acc
            P[j, i] = acc
        P[i, i] += s[S_DAMPING]
    # barrier_rows
    if s[S_BARRIER] == 0.0:
        return 0
    fx, fy = force[0], force[1]
    if math.hypot(fx, fy) < s[S_ENGAGE]:
        return 0
    base = math.atan2(fy, fx)
    kdt, depth = s[S_K_HAT] * dt, s[S_DEPTH]
    free_x, free_y = fx + s[S_DIST_X] * dt, fy + s[S_DIST_Y] * dt
    cut, half = s[S_LIMIT] * s[S_COS_HALF], s[S_HALF]
    for r in range(3):
        ang = base if r == 0 else (base - half if r == 1 else base + half)
        nx, ny = math.cos(ang), math.sin(ang)
        for i in range(5):
            sx = kdt * (jac[0, i] - depth * jac[4, i])
            sy = kdt * (jac[1, i] + depth * jac[3, i])
            G[r, i] = nx * sx + ny * sy
        upper[5 + r] = cut - (nx * free_x + ny * free_y)
    return 3


@numba.njit(cache=True)
def finish(x: Array, jac: Array, P: Array, G: Array, upper: Array, lower: Array, rows: int,
           weights: Array, free_twist: Array, depth: float, afc_active: bool
           ) -> tuple[Array, Array, float, float, bool, float]:
    """Clip to the bounds; applied twist, port rate, barrier_on, correction (see ArmReport)."""
    qd = np.empty(5)
    at_bound = False
    for i in range(5):
        v = min(max(x[i], lower[i]), upper[i])
        qd[i] = v
        if v >= upper[i] - 1e-12 or v <= lower[i] + 1e-12:
            at_bound = True
    applied = jac @ qd
    rate_x = applied[0] - depth * applied[4]
    rate_y = applied[1] + depth * applied[3]
    barrier_on = False
    for r in range(rows):
        if G[r] @ qd >= upper[5 + r] - 1e-9:
            barrier_on = True
    correction = 0.0
    if afc_active or barrier_on or at_bound:
        # the nominal twist's unconstrained weighted least squares: P free = (W J)^T W twist
        rhs = np.empty(5)
        for i in range(5):
            acc = 0.0
            for k in range(6):
                acc += jac[k, i] * weights[k] * weights[k] * free_twist[k]
            rhs[i] = acc
        free = np.linalg.solve(P, rhs)
        err = weights * (jac @ (qd - free))
        correction = math.sqrt(err @ err)
    return qd, applied, rate_x, rate_y, barrier_on, correction


@numba.njit(cache=True)
def all_finite(a: Array) -> bool:
    """No NaN or infinity in the 1-D array ``a``."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True
