r"""The safety layer's arithmetic for one arm and one tick, compiled (numba).

The definitions live in :mod:`sherlearn.safety.qp` (``joint_bounds``, ``build_joint_qp``),
:mod:`sherlearn.safety.guards` (``guard_rows``) and :mod:`sherlearn.kinematics`
(``body_jacobian_closed_form``): readable
numpy, what the tests and the docs use. Here the same arithmetic runs in two compiled calls per
arm and tick around the solver, writing into buffers allocated once, because at 100 Hz x 2 arms
the Python overhead of ~40 small numpy calls cost more than the QP itself (profile in
benchmarks/README.md). ``tests/test_safety_kernel.py`` pins these to the definitions.

:func:`prepare` fills the QP of the module docstring of :mod:`sherlearn.safety.qp` in daqp's
form (simple bounds first, then the guard rows with a lower bound of -inf);
:func:`finish` clips the solution to the joint bounds and measures what the report needs.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from sherlearn.safety.guards import POLYGON_SIDES, GuardConfig
from sherlearn.safety.qp import NO_LOWER

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

# Layout of the scalar vector passed to prepare().
S_DT, S_DEPTH, S_LENGTH, S_PITCH_OFFSET, S_DAMPING, S_GUARDS = range(6)
S_CUT, S_DECAY, S_SAFE_R, S_NEAR_ZONE, S_SPEED_CAP = range(6, 11)
S_TIP_ENGAGE, S_TIP_CUT, S_KC_LO, S_KC_HI, S_D_LO, S_D_HI, S_RETRACT = range(11, 18)
S_CORNERS = 18  # 4 corners x (k dt, c), sherlearn.safety.guards.PlantSet.corners
S_SIDES = 26  # POLYGON_SIDES, passed in: numba freezes globals into its on-disk cache
S_ACCEL_STEP = 27  # port_accel_mps2 x dt
N_SCALARS = 28

# Layout of the per-tick guard state vector (sherlearn.safety.guards.GuardInput).
G_STEP, G_RATE, G_RATE_PREV, G_TIP_POS, G_TIP_ROT, G_TIP_FORCE, G_EYE = 0, 2, 4, 6, 9, 18, 21
N_STATE = 24
MAX_ROWS = POLYGON_SIDES + 4 + 1 + 2 + 6 + 2


class Buffers:
    """Per-arm work arrays, allocated once."""

    def __init__(self) -> None:
        self.scalars = np.zeros(N_SCALARS)
        self.scalars[S_SIDES] = POLYGON_SIDES
        self.state = np.zeros(N_STATE)
        self.limits = np.zeros((4, 5))  # q_min, q_max, qd_max, qdd_max
        self.jac = np.zeros((6, 5))
        self.P = np.zeros((5, 5))
        self.c = np.zeros(5)
        self.G = np.zeros((MAX_ROWS, 5))
        self.upper = np.zeros(5 + MAX_ROWS)
        self.lower = np.full(5 + MAX_ROWS, NO_LOWER)
        self.sense = np.zeros(5 + MAX_ROWS, dtype=np.intc)
        self.groups = np.zeros(MAX_ROWS, dtype=np.intp)

    def set_guards(self, cfg: GuardConfig, dt: float, on: bool) -> None:
        """Write the guard settings of ``cfg`` into the scalars."""
        sc = self.scalars
        sc[S_GUARDS] = float(on)
        sc[S_CUT], sc[S_DECAY], sc[S_SAFE_R] = cfg.cut_n, cfg.decay, cfg.safe_radius_m
        sc[S_NEAR_ZONE] = cfg.near_zone_m
        sc[S_SPEED_CAP] = cfg.near_speed_mps(dt) / math.sqrt(3.0)
        sc[S_TIP_ENGAGE], sc[S_TIP_CUT] = cfg.tip_engage_n, cfg.tip_cut_n
        sc[S_KC_LO], sc[S_KC_HI] = cfg.plant.contact_stiffness_npm
        sc[S_D_LO], sc[S_D_HI] = cfg.depth_limits_m
        sc[S_ACCEL_STEP] = cfg.port_accel_mps2 * dt
        for i, (kdt, c) in enumerate(cfg.plant.corners(dt)):
            sc[S_CORNERS + 2 * i], sc[S_CORNERS + 2 * i + 1] = kdt, c
        self.state[G_EYE:G_EYE + 3] = cfg.eye_center_base_m


@numba.njit(cache=True)
def _row(G: Array, upper: Array, groups: IntArray, r: int, group: int, a0: float, a1: float,
         a2: float, a3: float, a4: float, h: float) -> int:
    G[r, 0], G[r, 1], G[r, 2], G[r, 3], G[r, 4] = a0, a1, a2, a3, a4
    upper[5 + r] = h
    groups[r] = group
    return r + 1


@numba.njit(cache=True)
def _cube_axes(x: float, y: float, z: float) -> Array:
    """sherlearn.safety.guards.cube_axes."""
    norm = math.sqrt(x * x + y * y + z * z)
    e3 = np.array([x, y, z]) / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(e3[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e3, helper)
    e1 /= math.sqrt(e1 @ e1)
    e2 = np.cross(e3, e1)
    axes = np.empty((3, 3))
    for k in range(3):
        th = 2.0 * math.pi * k / 3.0
        axes[k] = e3 / math.sqrt(3.0) + math.sqrt(2.0 / 3.0) * (math.cos(th) * e1
                                                               + math.sin(th) * e2)
    return axes


@numba.njit(cache=True)
def _guards(jac: Array, force: Array, desired: Array, s: Array, g: Array, G: Array,
            upper: Array, groups: IntArray) -> int:
    """The rows of sherlearn.safety.guards.guard_rows, in its order; returns their count."""
    dt, depth, gam = s[S_DT], s[S_DEPTH], s[S_DECAY]
    r = 0
    # sclera: every polygon normal at every corner of the (k, c) box
    sx = np.empty(5)
    sy = np.empty(5)
    for i in range(5):
        sx[i] = jac[0, i] - depth * jac[4, i]
        sy[i] = jac[1, i] + depth * jac[3, i]
    fx, fy = force[0], force[1]
    sides = int(s[S_SIDES])
    for j in range(sides):
        ang = 2.0 * math.pi * j / sides
        nx, ny = math.cos(ang), math.sin(ang)
        bound = gam * s[S_CUT] + (1.0 - gam) * (nx * fx + ny * fy)
        tightest = math.inf
        for corner in range(4):
            kdt, c = s[S_CORNERS + 2 * corner], s[S_CORNERS + 2 * corner + 1]
            rate = nx * g[G_RATE] + ny * g[G_RATE + 1]
            rest = (nx * g[G_STEP] + ny * g[G_STEP + 1]) - kdt * rate - c * (
                rate - (nx * g[G_RATE_PREV] + ny * g[G_RATE_PREV + 1]))
            known = nx * fx + ny * fy + max(rest, 0.0) - c * rate
            tightest = min(tightest, (bound - known) / (kdt + c))
        r = _row(G, upper, groups, r, 0, nx * sx[0] + ny * sy[0], nx * sx[1] + ny * sy[1],
                 nx * sx[2] + ny * sy[2], nx * sx[3] + ny * sy[3], nx * sx[4] + ny * sy[4],
                 tightest)
    step = s[S_ACCEL_STEP]
    r = _row(G, upper, groups, r, 5, sx[0], sx[1], sx[2], sx[3], sx[4], step + g[G_RATE])
    r = _row(G, upper, groups, r, 5, -sx[0], -sx[1], -sx[2], -sx[3], -sx[4], step - g[G_RATE])
    r = _row(G, upper, groups, r, 5, sy[0], sy[1], sy[2], sy[3], sy[4], step + g[G_RATE + 1])
    r = _row(G, upper, groups, r, 5, -sy[0], -sy[1], -sy[2], -sy[3], -sy[4],
             step - g[G_RATE + 1])
    # retina: radial direction of the tip from the eye's centre, in {B}
    rx = g[G_TIP_POS] - g[G_EYE]
    ry = g[G_TIP_POS + 1] - g[G_EYE + 1]
    rz = g[G_TIP_POS + 2] - g[G_EYE + 2]
    rho = math.sqrt(rx * rx + ry * ry + rz * rz)
    inv = 1.0 / max(rho, 1e-9)
    a = np.empty(3)
    for k in range(3):  # R^T u, R row-major in the state
        a[k] = (g[G_TIP_ROT + k] * rx + g[G_TIP_ROT + 3 + k] * ry
                + g[G_TIP_ROT + 6 + k] * rz) * inv
    row = np.empty(5)
    for i in range(5):
        row[i] = (a[0] * jac[0, i] + a[1] * jac[1, i] + a[2] * jac[2, i]) * dt
    r = _row(G, upper, groups, r, 1, row[0], row[1], row[2], row[3], row[4],
             gam * (s[S_SAFE_R] - rho))
    # tip force, once a contact is read
    tfx, tfy, tfz = g[G_TIP_FORCE], g[G_TIP_FORCE + 1], g[G_TIP_FORCE + 2]
    known = math.isfinite(tfx) and math.isfinite(tfy) and math.isfinite(tfz)
    mag = math.sqrt(tfx * tfx + tfy * tfy + tfz * tfz) if known else 0.0
    if known and mag > s[S_TIP_ENGAGE]:
        for kc in (s[S_KC_LO], s[S_KC_HI]):
            w = -kc * dt / mag
            for i in range(5):
                row[i] = w * (tfx * jac[0, i] + tfy * jac[1, i] + tfz * jac[2, i])
            r = _row(G, upper, groups, r, 2, row[0], row[1], row[2], row[3], row[4],
                     gam * (s[S_TIP_CUT] - mag))
    # tip speed near the retina (or everywhere without a tip-force reading)
    if rho > s[S_SAFE_R] - s[S_NEAR_ZONE] or not known:
        cap = s[S_SPEED_CAP]
        axes = _cube_axes(desired[0], desired[1], desired[2])
        for k in range(3):
            for i in range(5):
                row[i] = axes[k, 0] * jac[0, i] + axes[k, 1] * jac[1, i] + axes[k, 2] * jac[2, i]
            r = _row(G, upper, groups, r, 3, row[0], row[1], row[2], row[3], row[4], cap)
            r = _row(G, upper, groups, r, 3, -row[0], -row[1], -row[2], -row[3], -row[4], cap)
    # insertion range
    r = _row(G, upper, groups, r, 4, jac[2, 0] * dt, jac[2, 1] * dt, jac[2, 2] * dt,
             jac[2, 3] * dt, jac[2, 4] * dt, gam * max(0.0, s[S_D_HI] - depth))
    if s[S_RETRACT] == 0.0:
        r = _row(G, upper, groups, r, 4, -jac[2, 0] * dt, -jac[2, 1] * dt, -jac[2, 2] * dt,
                 -jac[2, 3] * dt, -jac[2, 4] * dt, gam * max(0.0, depth - s[S_D_LO]))
    return r


@numba.njit(cache=True)
def prepare(q: Array, force: Array, desired: Array, weights: Array, limits: Array,
            s: Array, g: Array, jac: Array, P: Array, c: Array, G: Array, upper: Array,
            lower: Array, groups: IntArray) -> int:
    """Jacobian, joint bounds, guard rows and QP matrices; returns the guard row count, or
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
    if s[S_GUARDS] == 0.0:
        return 0
    rows = _guards(jac, force, desired, s, g, G, upper, groups)
    return _drop_redundant(G, upper, lower, groups, rows)


@numba.njit(cache=True)
def _drop_redundant(G: Array, upper: Array, lower: Array, groups: IntArray, rows: int) -> int:
    """sherlearn.safety.guards.redundant: drop rows no velocity inside the joint bounds can
    reach (the QP's solution is the same; only the solver's work shrinks). Returns the rows
    kept, compacted in order."""
    kept = 0
    for r in range(rows):
        reach = 0.0
        for i in range(5):
            reach += abs(G[r, i]) * max(abs(lower[i]), abs(upper[i]))
        if upper[5 + r] >= reach:
            continue
        if kept != r:
            for i in range(5):
                G[kept, i] = G[r, i]
            upper[5 + kept] = upper[5 + r]
            groups[kept] = groups[r]
        kept += 1
    return kept


@numba.njit(cache=True)
def finish(x: Array, jac: Array, P: Array, G: Array, upper: Array, lower: Array, rows: int,
           groups: IntArray, weights: Array, free_twist: Array, depth: float, afc_active: bool
           ) -> tuple[Array, Array, float, float, int, float]:
    """Clip to the bounds; applied twist, port rate, the bitmask of the guards whose rows are
    active (bit i: GUARD_NAMES[i]), correction (see ArmReport)."""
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
    guards = 0
    for r in range(rows):
        if G[r] @ qd >= upper[5 + r] - 1e-9:
            guards |= 1 << groups[r]
    correction = 0.0
    if afc_active or guards or at_bound:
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
    return qd, applied, rate_x, rate_y, guards, correction


@numba.njit(cache=True)
def command_check(nominal: Array, max_lin: float, max_ang: float) -> int:
    """0: a command; 1: a non-finite value; 2: a component out of range (|v| > max_lin on the
    linear, |w| > max_ang on the angular three)."""
    for i in range(6):
        if not math.isfinite(nominal[i]):
            return 1
    for i in range(6):
        if abs(nominal[i]) > (max_lin if i < 3 else max_ang):
            return 2
    return 0


@numba.njit(cache=True)
def fill_state(g: Array, step_x: float, step_y: float, rate_x: float, rate_y: float,
               prev_x: float, prev_y: float, pose: Array, tip_force: Array) -> None:
    """The guard state vector (layout G_*) from the layer's per-arm memory and the reading."""
    g[G_STEP], g[G_STEP + 1] = step_x, step_y
    g[G_RATE], g[G_RATE + 1] = rate_x, rate_y
    g[G_RATE_PREV], g[G_RATE_PREV + 1] = prev_x, prev_y
    for i in range(3):
        g[G_TIP_POS + i] = pose[i, 3]
        g[G_TIP_FORCE + i] = tip_force[i]
        for j in range(3):
            g[G_TIP_ROT + 3 * i + j] = pose[i, j]


@numba.njit(cache=True)
def all_finite(a: Array) -> bool:
    """No NaN or infinity in the 1-D array ``a``."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True
