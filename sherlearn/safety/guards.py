r"""The guards of ``barrier`` mode, as rows :math:`G\dot q \le h` of the joint QP: readable numpy.

Every guard is a discrete-time barrier (a control barrier function :math:`h(x) \ge 0` held by
:math:`h_{k+1} \ge (1-\gamma) h_k`) whose one-tick prediction holds for **every plant in a stated
set** (:class:`PlantSet`), so no guarantee rests on an adapted or estimated parameter. The
compiled twin of these definitions is :func:`sherlearn.safety.kernel.prepare`
(``tests/test_safety_kernel.py`` holds the two together).

**Sclera force** (per arm, in {B}). With :math:`v = P_d J \dot q` the lateral velocity of the
shaft at the port (:func:`sherlearn.safety.qp.port_map`), the port is a spring-damper of unknown
tangent stiffness :math:`k \in [k_{lo}, k_{hi}]` and damping :math:`c \in [0, c_{hi}]` and the
eye and the other arm add a force rate :math:`d` (unknown, its change per tick bounded):

.. math::
    F_{k+1} = F_k + \Delta F_k + k\,\delta t\,(v_k - v_{k-1}) + c\,(v_k - 2 v_{k-1} + v_{k-2})
              + \varepsilon,

where :math:`\Delta F_k = F_k - F_{k-1}` is *measured* (it carries the unknown :math:`k v_{k-1}`
and :math:`d`, so neither needs estimating) and :math:`|\varepsilon|` is bounded by
:attr:`PlantSet.error_n` (FBG bias and noise on two readings, and the one-tick change of
:math:`d`). The prediction is affine in :math:`(k, c)`, so it holds for the whole box if it holds
at its four corners. For each of ``M`` normals :math:`n_j` of a regular polygon turned to the
current force direction, the prediction at every corner must satisfy the decaying barrier

.. math::
    n_j^T \hat F_{k+1} \le \gamma L_c + (1-\gamma)\, n_j^T F^m_k,

a constraint on the scalar :math:`n_j^T P_d J \dot q` (the corners differ by a positive factor
:math:`k\,\delta t + c` and a constant, so the tightest corner gives one row per normal).
With the measured force's error :math:`|e_F| \le b + \nu` (bias, noise), the measured
difference's :math:`|e_{\Delta}| \le 2\nu` and the model's :math:`\mu`, the true force obeys
:math:`n^T F_{k+1} \le \gamma L_c + (1-\gamma) n^T F_k + E`, :math:`E = \gamma (b+\nu) + 2\nu
+ \mu`, so the polygon of apothem :math:`X = L_c + E/\gamma` is invariant. The cut is chosen so
that its circumradius is the limit, :math:`L_c = F_{max}\cos(\pi/M) - E/\gamma`: from any
force in that polygon, the true force one tick later is in it, :math:`|F_{k+1}| \le F_{max}`
(120 mN), whenever the QP is feasible. The port's lateral velocity changes by at most
:attr:`GuardConfig.port_accel_mps2` per tick (4 rows), which bounds the damping's jumps.

**Retina** (per arm): the tip centre stays within :math:`r_{safe} = R_{retina} - r_{tip} - m`
of the eye's centre :math:`c_e` (registered in each robot's base frame):
:math:`u^T R J_{lin}\dot q\,\delta t \le \gamma (r_{safe} - \rho)`, :math:`\rho = |p - c_e|`.

**Tip force** (when a contact is read): the tip force, of contact stiffness in
:math:`[k^c_{lo}, k^c_{hi}]`, stays under :math:`F^t_{max}` (7.5 mN), and inside a zone near
the retina the tip's speed is capped so that a contact that starts inside a tick (unseen until
the next reading) stays under the limit: :math:`k^c_{hi}\,|v|\,\delta t \le F^t_{max} -
F^t_{engage} - \varepsilon^t`.

**Insertion** (per arm): :math:`d_{min} \le d + \dot d\,\delta t \le d_{max}` (the tool stays in
its port), the minimum lifted only while the operator retracts on purpose
(:meth:`sherlearn.safety.SafetyLayer.retract`). A tool outside the range may only move back in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import CONTROL_DT_S, SCLERA_LIMIT_N
from sherlearn.safety.qp import port_map

Array = NDArray[np.float64]

POLYGON_SIDES = 12
"""M: normals of the force polygon; its apothem is cos(pi/12) = 0.966 of its circumradius."""

TIP_FORCE_LIMIT_N = 0.0075
"""[V] tip force limit on the retina: 75 % of retinal manipulation forces are below 7.5 mN
(Gupta, Jensen, de Juan 1999, "Surgical forces and tactile perception during retinal
microsurgery", MICCAI)."""


@dataclass(frozen=True)
class PlantSet:
    """The plants the guards hold for (SI units). Everything the guarantee rests on is here.

    Defaults: the port range asked for in the safety issue (30-400 N/m, 3.3x below and 4x above
    the simulator's 100 N/m, which the controller never reads), a damping range around the
    simulator's 0.5 N s/m, FBG errors from sherlearn.params.SensorParams, and a model error
    measured over 20 randomised MuJoCo plants (benchmarks/safety_plants.py).
    """

    port_stiffness_npm: tuple[float, float] = (30.0, 400.0)
    """[E] tangent lateral stiffness of the port (a nonlinear port is covered while its slope
    stays in the range)."""
    port_damping_max_nspm: float = 1.0
    """[E] lateral damping of the port, in [0, this]; the simulator's is 0.5."""
    fbg_bias_max_n: float = 0.002
    """[I] |bias| of a sclera-force reading: 4 sigma of the 0.5 mN per-episode bias."""
    fbg_noise_max_n: float = 0.0015
    """[I] |noise| of one reading: 4.5 sigma of 0.31 mN, plus half the 0.25 mN resolution."""
    model_error_n: float = 0.002
    """[E] one tick's change of the force rate that the arm's own motion does not explain (the
    eye's lag, the other arm, a reading up to one FBG period old); the largest seen over the
    randomised plants and hostile streams is printed by benchmarks/safety_plants.py."""
    contact_stiffness_npm: tuple[float, float] = (50.0, 200.0)
    """[E] stiffness of a tip contact (retina, pins); the simulator's is 200 N/m."""
    tip_error_n: float = 0.002
    """[I] |bias + noise| of a tip-force reading (4 sigma of the 0.5 mN bias)."""

    def __post_init__(self) -> None:
        k_lo, k_hi = self.port_stiffness_npm
        c_lo, c_hi = self.contact_stiffness_npm
        if not (0.0 < k_lo <= k_hi and 0.0 < c_lo <= c_hi):
            raise ValueError("PlantSet stiffness ranges must be positive (lo, hi) with lo <= hi")
        for name in ("port_damping_max_nspm", "fbg_bias_max_n", "fbg_noise_max_n",
                     "model_error_n", "tip_error_n"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"PlantSet.{name} must be >= 0")

    def error_n(self, decay: float) -> float:
        """E: the one-tick error of the decaying barrier (see the module docstring):
        gamma (bias + noise) of the current reading, the noise of both readings in the measured
        difference (the bias cancels), the model error."""
        return (decay * (self.fbg_bias_max_n + self.fbg_noise_max_n)
                + 2.0 * self.fbg_noise_max_n + self.model_error_n)

    def corners(self, dt: float) -> tuple[tuple[float, float], ...]:
        """(k dt, c) at the four corners of the (stiffness, damping) box."""
        k_lo, k_hi = self.port_stiffness_npm
        c = self.port_damping_max_nspm
        return ((k_lo * dt, 0.0), (k_lo * dt, c), (k_hi * dt, 0.0), (k_hi * dt, c))


@dataclass(frozen=True)
class GuardConfig:
    """Limits and margins of the guards (SI units); the plant set they hold for."""

    plant: PlantSet = PlantSet()
    force_limit_n: float = SCLERA_LIMIT_N
    """|F_s| the true sclera force must never exceed (sherlearn.params.SCLERA_LIMIT_N)."""
    decay: float = 0.5
    """gamma: the fraction of the remaining margin a tick may use (every guard)."""
    eye_center_base_m: tuple[float, float, float] = (-0.0287761, 0.0, 0.00460622)
    """[I] the eye's centre in each robot's base frame {S}: the registration of the nominal set-up
    (both robots are mounted alike). Read off assets/scene.xml at the home pose; a test pins it
    to the MuJoCo scene."""
    retina_radius_m: float = 0.011
    """[E] the retina's inner surface (sherlearn.params.EyeParams)."""
    tip_radius_m: float = 0.00025
    """[V] 25 Ga tool."""
    retina_margin_m: float = 0.0001
    """Gap the guard keeps between the tip's surface and the retina (the task hovers at 0.3 mm)."""
    tracking_error_m: float = 0.00002
    """[I] what one tick adds beyond the linear prediction (the arc of the angular joints, the
    servo's following error): 13 um at most over 20 randomised plants x 10^4 hostile ticks with
    the margin alone; kept on top of retina_margin_m."""
    near_zone_m: float = 0.001
    """Within this of the retina guard's surface the tip speed is capped (near_speed_mps)."""
    tip_force_limit_n: float = TIP_FORCE_LIMIT_N
    tip_engage_n: float = 0.002
    """A tip-force reading above this is a contact (4 sigma of the 0.5 mN bias per axis: a
    biased tool at rest reads a contact in about 1 of 1,000 episodes)."""
    port_accel_mps2: float = 0.5
    """The shaft's lateral velocity at the port changes by at most this x dt per tick (the
    servo's stated deceleration, sherlearn.params.SherParams.servo_decel_mps2): bounds the
    damping's jumps and the spread of the plant set's predictions, so a stream that flips its
    command every tick cannot turn the port into a hammer."""
    depth_range_m: tuple[float, float] = (0.002, 0.024)
    """[E] insertion the tool keeps: >= 2 mm (about twice the sclera's thickness) unless
    retracting on purpose; <= the eye's 24 mm diameter (the retina guard binds first)."""
    depth_error_m: float = 0.0004
    """[I] error of the insertion-depth estimate the guard reads (4 sigma of its 0.1 mm noise,
    sherlearn.params.SensorParams.depth_noise_m): the rows keep the reading this far inside."""

    def __post_init__(self) -> None:
        if not self.port_accel_mps2 > 0.0:
            raise ValueError("GuardConfig.port_accel_mps2 must be > 0")
        if not 0.0 < self.decay <= 1.0:
            raise ValueError("GuardConfig.decay must be in (0, 1]")
        if not self.cut_n > 0.0:
            raise ValueError("GuardConfig: force_limit_n leaves no room for the plant's errors")
        if not self.near_speed_mps() > 0.0:
            raise ValueError("GuardConfig: tip_force_limit_n leaves no room for the tip errors")
        lo, hi = self.depth_limits_m
        if not 0.0 <= lo < hi:
            raise ValueError("GuardConfig.depth_range_m must be (lo, hi) with 0 <= lo < hi, "
                             "further apart than twice depth_error_m")

    @property
    def cut_n(self) -> float:
        """L_c = limit cos(pi/M) - E / gamma (the invariant polygon's circumradius is the
        limit)."""
        return (self.force_limit_n * math.cos(math.pi / POLYGON_SIDES)
                - self.plant.error_n(self.decay) / self.decay)

    @property
    def invariant_apothem_n(self) -> float:
        """X = L_c + E / gamma: the apothem of the polygon the true force never leaves."""
        return self.cut_n + self.plant.error_n(self.decay) / self.decay

    @property
    def depth_limits_m(self) -> tuple[float, float]:
        """The insertion range the rows keep the reading in (depth_range_m less its error)."""
        lo, hi = self.depth_range_m
        return lo + self.depth_error_m, hi - self.depth_error_m

    @property
    def safe_radius_m(self) -> float:
        """Largest distance of the tip's centre from the eye's centre."""
        return (self.retina_radius_m - self.tip_radius_m - self.retina_margin_m
                - self.tracking_error_m)

    def near_speed_mps(self, dt: float = CONTROL_DT_S) -> float:
        """Tip speed cap near the retina: an unseen contact grows at most this x k_hi x dt."""
        room = self.tip_force_limit_n - self.tip_engage_n - self.plant.tip_error_n
        return room / (self.plant.contact_stiffness_npm[1] * dt)

    @property
    def tip_cut_n(self) -> float:
        return self.tip_force_limit_n - self.plant.tip_error_n


GUARD_NAMES = ("sclera", "retina", "tip_force", "near_retina_speed", "depth", "port_accel")
"""Bit i of ArmReport.guards: guard GUARD_NAMES[i] bound the command."""
PORT_ACCEL = GUARD_NAMES.index("port_accel")
"""The group of the port's acceleration box: hard also when the other guards are relaxed."""


class GuardInput(NamedTuple):
    """One arm's state as the guards read it (base frame {S} and tool frame {B}, SI)."""

    force_n: Array  # (2,) sclera force reading, {B}
    force_step_n: Array  # (2,) measured change over the last tick
    port_rate: Array  # (2,) v_{k-1}: lateral port velocity commanded last tick
    port_rate_prev: Array  # (2,) v_{k-2}
    depth_m: float
    tip_pos_m: Array  # (3,) in {S}
    tip_rot: Array  # (3, 3) {B} in {S}
    tip_force_n: Array  # (3,) in {B}; NaN when the tool has no tip-force reading
    retracting: bool


def polygon_normals() -> Array:
    """(M, 2) unit normals of the force polygon, fixed in {B} (a polygon that turned with the
    force would not be invariant from one tick to the next)."""
    ang = 2.0 * math.pi * np.arange(POLYGON_SIDES) / POLYGON_SIDES
    return np.column_stack((np.cos(ang), np.sin(ang)))


def sclera_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float) -> tuple[Array, Array]:
    """(M, 5) rows: per polygon normal, the tightest corner of the (k, c) box."""
    s = port_map(g.depth_m) @ jac  # (2, 5): v = s q_dot
    normals = polygon_normals()
    rows, rhs = [], []
    gam = cfg.decay
    for n in normals:
        bound = gam * cfg.cut_n + (1.0 - gam) * float(n @ g.force_n)
        tightest = math.inf
        for kdt, c in cfg.plant.corners(dt):
            # the last step less what this corner's port made of the arm's own motion: the
            # eye and the other arm; a part that relieved the force (the eye yielding) may stop
            # within a tick (the eye's lag), so only a part that loads it is carried on
            rest = float(n @ g.force_step_n) - kdt * float(n @ g.port_rate) - c * float(
                n @ (g.port_rate - g.port_rate_prev))
            known = float(n @ g.force_n) + max(rest, 0.0) - c * float(n @ g.port_rate)
            tightest = min(tightest, (bound - known) / (kdt + c))
        rows.append(n @ s)
        rhs.append(tightest)
    return np.array(rows), np.array(rhs)


def accel_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float) -> tuple[Array, Array]:
    """(4, 5): |v_i - v_{k-1,i}| <= a dt for the port's two lateral axes."""
    s = port_map(g.depth_m) @ jac
    step = cfg.port_accel_mps2 * dt
    rows, rhs = [], []
    for i in range(2):
        rows += [s[i], -s[i]]
        rhs += [step + g.port_rate[i], step - g.port_rate[i]]
    return np.array(rows), np.array(rhs)


def retina_row(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float) -> tuple[Array, Array]:
    """(1, 5): the tip's radial speed keeps it inside safe_radius_m of the eye's centre."""
    r = g.tip_pos_m - np.asarray(cfg.eye_center_base_m)
    rho = float(np.linalg.norm(r))
    a = g.tip_rot.T @ (r / max(rho, 1e-9))  # radial direction in {B}
    return (a @ jac[:3])[None, :] * dt, np.array([cfg.decay * (cfg.safe_radius_m - rho)])


def near_zone(g: GuardInput, cfg: GuardConfig) -> bool:
    rho = float(np.linalg.norm(g.tip_pos_m - np.asarray(cfg.eye_center_base_m)))
    return rho > cfg.safe_radius_m - cfg.near_zone_m


def _empty(jac: Array) -> tuple[Array, Array]:
    return np.zeros((0, jac.shape[1])), np.zeros(0)


def tip_force_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float
                   ) -> tuple[Array, Array]:
    """(2, 5) once a contact is read: the tip force after a tick stays under the limit for
    every contact stiffness in the range (the force on the tool points out of the contact)."""
    f = g.tip_force_n
    if not np.all(np.isfinite(f)) or float(np.linalg.norm(f)) <= cfg.tip_engage_n:
        return _empty(jac)
    mag = float(np.linalg.norm(f))
    n = f / mag
    rows = [-kc * dt * (n @ jac[:3]) for kc in cfg.plant.contact_stiffness_npm]
    return np.array(rows), np.full(2, cfg.decay * (cfg.tip_cut_n - mag))


def cube_axes(direction: Array) -> Array:
    """(3, 3) rows: orthonormal axes of a cube whose body diagonal points along ``direction``
    (any cube when it is zero), so a speed box on them passes that direction at full speed."""
    norm = float(np.linalg.norm(direction))
    e3 = direction / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(e3[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e3, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e3, e1)
    th = 2.0 * math.pi * np.arange(3) / 3.0
    axes: Array = (e3[None, :] / math.sqrt(3.0)
                   + math.sqrt(2.0 / 3.0) * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2))
    return axes


def speed_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float,
               desired: Array) -> tuple[Array, Array]:
    """(6, 5) near the retina, or everywhere when the tool reads no tip force: |a_i . v| <=
    cap / sqrt(3) on the axes a_i of a cube turned so the desired tip velocity runs along its
    diagonal; the cube lies inside the ball |v| <= cap."""
    if not (near_zone(g, cfg) or not np.all(np.isfinite(g.tip_force_n))):
        return _empty(jac)
    cap = cfg.near_speed_mps(dt) / math.sqrt(3.0)
    axes = cube_axes(np.asarray(desired[:3], dtype=float))
    rows = [r for a in axes for r in (a @ jac[:3], -(a @ jac[:3]))]
    return np.array(rows), np.full(6, cap)


def depth_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float) -> tuple[Array, Array]:
    """(1 or 2, 5): insertion speed bounds; only moving back into the range is left open."""
    lo, hi = cfg.depth_limits_m
    d = g.depth_m
    rows = [jac[2] * dt]
    rhs = [cfg.decay * max(0.0, hi - d)]
    if not g.retracting:
        rows.append(-jac[2] * dt)
        rhs.append(cfg.decay * max(0.0, d - lo))
    return np.array(rows), np.array(rhs)


def guard_rows(jac: Array, g: GuardInput, cfg: GuardConfig, dt: float, desired: Array
               ) -> tuple[Array, Array, NDArray[np.intp]]:
    """All guard rows (sclera, port acceleration, retina, tip force, speed, depth), with the
    guard index (GUARD_NAMES) of each row
    (``desired``: the twist the QP tracks, which turns the speed box)."""
    parts = [sclera_rows(jac, g, cfg, dt), accel_rows(jac, g, cfg, dt),
             retina_row(jac, g, cfg, dt), tip_force_rows(jac, g, cfg, dt),
             speed_rows(jac, g, cfg, dt, desired), depth_rows(jac, g, cfg, dt)]
    ids = (0, PORT_ACCEL, 1, 2, 3, 4)
    groups = np.concatenate([np.full(p[0].shape[0], i, dtype=np.intp)
                             for i, p in zip(ids, parts, strict=True)])
    return np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), groups


def redundant(G: Array, h: Array, lb: Array, ub: Array) -> NDArray[np.bool_]:
    """Rows ``G q_dot <= h`` that no ``q_dot`` inside the joint bounds ``lb <= q_dot <= ub``
    can violate (``h >= sum |G_ij| max(|lb_j|, |ub_j|)``). Dropping them leaves the QP's
    solution as it is; the safety layer does, to spare the solver."""
    reach = np.abs(G) @ np.maximum(np.abs(lb), np.abs(ub))
    return np.asarray(h >= reach)
