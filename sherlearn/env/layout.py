"""Vessel layouts of ``sherlearn/VesselFollowing-v1``, drawn per seed, and the microscope's view.

A layout is four coloured vessels (``VESSELS``) on the retina (radius
``EyeParams.retina_radius_m``) that meet at an intersection near the posterior pole, curve out
towards the periphery and end at a pin each; each vessel has one side branch (drawn, not
followed). All points are in the eye frame (the world frame at zero eye rotation).

The view rule: the surgeon works through the microscope's field of view, a cone about the
microscope's optical axis (world -z through the eye centre) of half-angle
:attr:`LayoutConfig.view_half_angle_rad`, measured at the eye centre. A retinal point at polar
angle ``theta`` from the posterior pole is in view at zero eye rotation iff
``theta <= half_angle``; bringing it into view needs an eye rotation of at least
``theta - half_angle`` (:func:`rotation_needed`). Each layout has one pin (the farthest) that needs
:attr:`LayoutConfig.far_turn_rad` (10-15 deg: surgeons turn the eye to see the periphery, up to
the 15 deg safe rotation), others less, one none; the pins lie at different azimuths about the
right port, so the right tool's insertion depth changes by several mm between them.

:func:`apply_layout` moves the scene's pin, vessel and intersection sites and its 24 vessel
capsules (4 trunk + 2 branch per vessel) to a layout, so the microscope camera shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from sherlearn.env.task import HOVER_GAP_M
from sherlearn.params import SHER_2_1, EyeParams, SherParams
from sherlearn.robot.sim.pair import VESSELS

Array = NDArray[np.float64]

DOWN = np.array([0.0, 0.0, -1.0])
"""The microscope's optical axis (world), from the eye centre towards the posterior pole."""
TRUNK_SEGMENTS = 4
BRANCH_SEGMENTS = 2
VESSEL_SITES = 7
CAPSULE_SURFACE = 0.995
"""Vessel capsules lie at this fraction of the retina radius (as scene.xml's: 55 um above it)."""


@dataclass(frozen=True)
class LayoutConfig:
    """How layouts are drawn. Angles in rad, polar angles from the posterior pole."""

    view_half_angle_rad: float = math.radians(35.0)
    """[E] half-angle of the microscope's view cone at the eye centre (a 70 deg internal field,
    ~46 deg at the nodal point): narrower than a panoramic wide-angle system (100-130 deg, which
    shows every pin at once), wider than a plano macular contact lens (~30-36 deg). Chosen so
    that the periphery needs 10-15 deg eye turns with pins the SHER's +-30 deg wrist reaches
    through a port 30 deg off the visual axis."""
    far_turn_rad: tuple[float, float] = (math.radians(10.0), math.radians(12.5))
    """[E] eye rotation the farthest pin needs: inside 10-15 deg, with room under the 15 deg
    safe rotation for task_v1.VIEW_MARGIN_RAD (1.5 deg)."""
    mid_turn_rad: tuple[float, float] = (math.radians(4.0), math.radians(9.0))
    """[E] the second pin's."""
    near_turn_rad: tuple[float, float] = (math.radians(0.0), math.radians(4.0))
    """[E] the third pin's."""
    inside_margin_rad: tuple[float, float] = (math.radians(2.0), math.radians(10.0))
    """[E] the fourth pin lies this far inside the view at zero rotation."""
    intersection_polar_max_rad: float = math.radians(3.0)
    """[E] the intersection lies within this of the posterior pole."""
    azimuths_rad: tuple[float, ...] = (0.0, math.radians(135.0), math.pi, math.radians(225.0))
    """[E] the vessels' directions from the intersection, azimuth about the visual axis from the
    right port's side (+x): one towards the right port, three fanned across the far side. The
    right tool reaches through its port only there: a vessel towards +-y (a 45-90 deg azimuth)
    needs more than the SHER's +-30 deg of yaw (:func:`wrist_angle_needed`)."""
    azimuth_jitter_rad: float = math.radians(10.0)
    """[E] each direction +- this; which colour runs where is random."""
    max_wrist_rad: float = math.radians(25.0)
    """[E] layouts are redrawn until the right tool reaches every waypoint (at the eye rotation
    its vessel needs) with its yaw and pitch within this of home: 5 deg inside the SHER's +-30."""
    view_margin_rad: float = math.radians(1.5)
    """[E] how far inside the view edge the planned eye rotation brings a vessel's pin (the
    farthest pin then needs at most 12.5 + 1.5 = 14 deg, under the 15 deg safe rotation)."""
    bow_rad: tuple[float, float] = (0.04, 0.12)
    """[E] sideways bow of a vessel (unit-sphere displacement at its middle): a curved vessel."""
    branch_length_m: tuple[float, float] = (0.0015, 0.003)
    """[E] length of each vessel's side branch."""
    points_per_vessel: int = 13
    """Polyline points from the intersection to the pin (waypoints every ~0.8 mm)."""
    min_depth_range_m: float = 0.004
    """Layouts are redrawn until the right tool's depth from its nearest to its farthest pin
    spans at least this (several mm, as in the real logs' 4-28 mm)."""


@dataclass(frozen=True)
class VesselLayout:
    """One trial's vessels in the eye frame [m], on the retina (radius ``radius_m``)."""

    radius_m: float
    intersection: Array  # (3,)
    trunks: dict[str, Array]  # colour -> (points_per_vessel, 3), intersection ... pin
    branches: dict[str, Array]  # colour -> (BRANCH_SEGMENTS + 1, 3)
    view_half_angle_rad: float

    def pin(self, vessel: str) -> Array:
        return np.asarray(self.trunks[vessel][-1], dtype=float)

    def pin_rotation_needed(self) -> dict[str, float]:
        """Per vessel: the least eye rotation that brings its pin into view [rad]."""
        return {v: rotation_needed(self.pin(v), self.view_half_angle_rad) for v in self.trunks}


def polar_angle(p_eye: Array) -> float:
    """Angle of a point from the posterior pole, at the eye centre [rad]."""
    n = max(math.sqrt(float(p_eye @ p_eye)), 1e-12)
    if not math.isfinite(n):
        u = p_eye / n
        return math.acos(max(-1.0, min(1.0, float(u @ DOWN))))
    # u @ DOWN with DOWN = (0, 0, -1), as scalars: the other products are exact zeros, so
    # this is the same number (2 us a call less; the task asks it every tick)
    return math.acos(max(-1.0, min(1.0, -(float(p_eye[2]) / n))))


def rotation_needed(p_eye: Array, half_angle_rad: float) -> float:
    """The least eye rotation (from rest) that brings ``p_eye`` inside the view cone [rad]."""
    return max(0.0, polar_angle(p_eye) - half_angle_rad)


def view_angle(rot: Array, p_eye: Array) -> float:
    """Angle of ``p_eye`` from the optical axis with the eye at rotation ``rot`` [rad]."""
    return polar_angle(rot @ p_eye)


def rotation_to_view(p_eye: Array, half_angle_rad: float, margin_rad: float = 0.0) -> Array:
    """(3,) world rotation vector (axis * angle) from rest that brings ``p_eye`` to
    ``half_angle - margin`` from the optical axis (zero when it already lies there)."""
    angle = rotation_needed(p_eye, half_angle_rad - margin_rad)
    a, b = p_eye, DOWN  # the cross product by hand: np.cross costs ~40 us, this runs per tick
    axis = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])
    n = math.sqrt(float(axis @ axis))
    if angle <= 0.0 or n < 1e-12:
        return np.zeros(3)
    return np.asarray(axis / n * angle, dtype=float)


def depth_from(port_eye: Array, p_eye: Array) -> float:
    """Straight-shaft insertion depth from a port to a point [m]."""
    return float(np.linalg.norm(p_eye - port_eye))


# ---------------------------------------------------------------------- generation
def _unit(theta: float, phi: float) -> Array:
    s = math.sin(theta)
    return np.array([s * math.cos(phi), s * math.sin(phi), -math.cos(theta)])


def _slerp(a: Array, b: Array, s: Array) -> Array:
    om = math.acos(max(-1.0, min(1.0, float(a @ b))))
    if om < 1e-9:
        return np.repeat(a[None, :], len(s), axis=0)
    w_a = np.sin((1.0 - s) * om) / math.sin(om)
    w_b = np.sin(s * om) / math.sin(om)
    return np.asarray(w_a[:, None] * a + w_b[:, None] * b, dtype=float)


def _trunk(start: Array, end: Array, bow: float, wiggle: float, n: int) -> Array:
    """Unit-sphere polyline from ``start`` to ``end`` bowed sideways (curved, S-shaped)."""
    s: Array = np.linspace(0.0, 1.0, n, dtype=np.float64)
    pts = _slerp(start, end, s)
    normal = np.cross(start, end)
    normal /= max(float(np.linalg.norm(normal)), 1e-12)
    side = bow * np.sin(np.pi * s) + wiggle * np.sin(2.0 * np.pi * s)
    pts = pts + side[:, None] * normal[None, :]
    return np.asarray(pts / np.linalg.norm(pts, axis=1, keepdims=True), dtype=float)


def _branch(trunk: Array, rng: np.random.Generator, cfg: LayoutConfig, radius: float) -> Array:
    """A side branch from a trunk point, at 30-50 deg to the trunk (unit sphere)."""
    k = int(rng.integers(len(trunk) // 3, 2 * len(trunk) // 3))
    base = trunk[k]
    tangent = trunk[k + 1] - trunk[k]
    tangent -= (tangent @ base) * base
    tangent /= np.linalg.norm(tangent)
    beta = float(rng.uniform(math.radians(30), math.radians(50))) * float(rng.choice([-1, 1]))
    direction = math.cos(beta) * tangent + math.sin(beta) * np.cross(base, tangent)
    arc = float(rng.uniform(*cfg.branch_length_m)) / radius
    s = np.linspace(0.0, arc, BRANCH_SEGMENTS + 1)
    return np.asarray(np.cos(s)[:, None] * base + np.sin(s)[:, None] * direction, dtype=float)


def _pin_polars(rng: np.random.Generator, cfg: LayoutConfig) -> list[float]:
    """Polar angles of the four pins: far, mid, near (outside the view), one inside it."""
    a = cfg.view_half_angle_rad
    return [a + float(rng.uniform(*cfg.far_turn_rad)), a + float(rng.uniform(*cfg.mid_turn_rad)),
            a + float(rng.uniform(*cfg.near_turn_rad)),
            a - float(rng.uniform(*cfg.inside_margin_rad))]


def _draw(rng: np.random.Generator, eye: EyeParams, cfg: LayoutConfig) -> VesselLayout:
    r = eye.retina_radius_m
    centre = _unit(float(rng.uniform(0.0, cfg.intersection_polar_max_rad)),
                   float(rng.uniform(0.0, 2.0 * math.pi)))
    polars = _pin_polars(rng, cfg)
    slots = rng.permutation(4)  # which direction gets the far, mid, near and inside pin
    colours = rng.permutation(len(VESSELS))  # which colour runs in which direction
    trunks: dict[str, Array] = {}
    branches: dict[str, Array] = {}
    for q in range(4):
        colour = VESSELS[int(colours[q])]
        phi = cfg.azimuths_rad[q] + float(rng.uniform(-1.0, 1.0)) * cfg.azimuth_jitter_rad
        end = _unit(polars[int(np.flatnonzero(slots == q)[0])], phi)
        bow = float(rng.uniform(*cfg.bow_rad)) * float(rng.choice([-1, 1]))
        unit = _trunk(centre, end, bow, 0.3 * bow * float(rng.uniform(-1, 1)),
                      cfg.points_per_vessel)
        trunks[colour] = unit * r
        branches[colour] = _branch(unit, rng, cfg, r) * r
    return VesselLayout(r, centre * r, {v: trunks[v] for v in VESSELS},
                        {v: branches[v] for v in VESSELS}, cfg.view_half_angle_rad)


def right_port_eye(eye: EyeParams) -> Array:
    """The right port in the eye frame (scene.xml's port_right: +x, ``port_polar_rad`` off the
    visual axis, on the eyeball's surface)."""
    return eye.radius_m * np.array([math.sin(eye.port_polar_rad), 0.0,
                                    math.cos(eye.port_polar_rad)])


def pin_depths(layout: VesselLayout, eye: EyeParams, hover_radius_m: float) -> dict[str, float]:
    """The right tool's insertion depth at each pin (tip at the hover radius) [m]."""
    port = right_port_eye(eye)
    return {v: depth_from(port, layout.pin(v) * (hover_radius_m / layout.radius_m))
            for v in layout.trunks}


def hover_radius(eye: EyeParams) -> float:
    """Radius the tip's centre follows the vessels at (as the v0 trial's, task.HOVER_GAP_M)."""
    return eye.retina_radius_m - eye.tip_radius_m - HOVER_GAP_M


def rotation_matrix(rotvec: Array) -> Array:
    """(3, 3) rotation of a rotation vector (axis * angle)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    quat, mat = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(quat, rotvec / angle, angle)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def wrist_angle_needed(p_eye: Array, rotvec: Array, eye: EyeParams,
                       robot: SherParams = SHER_2_1) -> float:
    """How far from home (the larger of |yaw| and |pitch|) the right SHER's wrist must turn for
    its shaft to pass through its port and reach ``p_eye``, the eye turned by ``rotvec`` [rad].

    The right robot's base is the world frame (scene.xml's right_mount) and its shaft points
    along Rz(yaw) Ry(pitch + pi + tilt) z (sherlearn.kinematics): direction
    (-sin t cos yaw, -sin t sin yaw, -cos t) with t = tilt + pitch, either sign of t."""
    rot = rotation_matrix(rotvec)
    d = rot @ (p_eye - right_port_eye(eye))
    d = d / float(np.linalg.norm(d))
    tilt = math.atan2(math.hypot(float(d[0]), float(d[1])), -float(d[2]))
    tau = robot.tool_tilt_rad
    one = max(abs(math.atan2(-float(d[1]), -float(d[0]))), abs(tilt - tau))
    other = max(abs(math.atan2(float(d[1]), float(d[0]))), abs(-tilt - tau))
    return min(one, other)


def planned_rotation(layout: VesselLayout, vessel: str, margin_rad: float) -> Array:
    """The eye rotation (world rotation vector from rest) that brings ``vessel``'s pin
    ``margin_rad`` inside the view: what an operator holds while on that vessel."""
    return rotation_to_view(layout.pin(vessel), layout.view_half_angle_rad, margin_rad)


def layout_wrist_needed(layout: VesselLayout, eye: EyeParams, margin_rad: float) -> float:
    """The most wrist angle (:func:`wrist_angle_needed`) any waypoint of ``layout`` needs, each
    vessel at its planned rotation, the intersection at rest [rad]."""
    scale = hover_radius(eye) / layout.radius_m
    worst = wrist_angle_needed(layout.intersection * scale, np.zeros(3), eye)
    for v, trunk in layout.trunks.items():
        rv = planned_rotation(layout, v, margin_rad)
        worst = max(worst, max(wrist_angle_needed(p * scale, rv, eye) for p in trunk))
    return worst


def _feasible(layout: VesselLayout, eye: EyeParams, cfg: LayoutConfig) -> bool:
    depths = pin_depths(layout, eye, hover_radius(eye))
    if max(depths.values()) - min(depths.values()) < cfg.min_depth_range_m:
        return False
    return layout_wrist_needed(layout, eye, cfg.view_margin_rad) <= cfg.max_wrist_rad


def generate_layout(rng: np.random.Generator, eye: EyeParams, cfg: LayoutConfig | None = None
                    ) -> VesselLayout:
    """A layout drawn from ``rng``, redrawn until the pins' depths span
    ``cfg.min_depth_range_m`` and the right tool reaches every waypoint within
    ``cfg.max_wrist_rad`` (at most 200 draws; the last one otherwise)."""
    cfg = cfg or LayoutConfig()
    layout = _draw(rng, eye, cfg)
    for _ in range(199):
        if _feasible(layout, eye, cfg):
            break
        layout = _draw(rng, eye, cfg)
    return layout


# ---------------------------------------------------------------------- the scene
def _resample(points: Array, n: int) -> Array:
    idx = np.round(np.linspace(0, len(points) - 1, n)).astype(int)
    return np.asarray(points[idx], dtype=float)


class SceneLayout:
    """Addresses of the scene's vessel sites and capsules; :meth:`apply` moves them."""

    def __init__(self, model: mujoco.MjModel) -> None:
        m = self.model = model
        eye = m.body("eye").id
        self.pin = {v: m.site(f"pin_{v}").id for v in VESSELS}
        self.sites = {v: [m.site(f"vessel_{v}_{k}").id for k in range(VESSEL_SITES)]
                      for v in VESSELS}
        self.intersection = m.site("intersection").id
        self.fundus = m.geom("fundus").id
        self._fundus_radius = float(m.geom_size[self.fundus, 0])  # the scene's own
        capsules = [g for g in range(m.ngeom) if m.geom_bodyid[g] == eye
                    and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
        self.capsules: dict[str, list[int]] = {}
        for v in VESSELS:
            rgba = m.site_rgba[self.pin[v]]
            self.capsules[v] = [g for g in capsules if np.allclose(m.geom_rgba[g], rgba)]
            if len(self.capsules[v]) < TRUNK_SEGMENTS + BRANCH_SEGMENTS:
                raise ValueError(f"scene has {len(self.capsules[v])} {v} vessel capsules; "
                                 f"a layout needs {TRUNK_SEGMENTS + BRANCH_SEGMENTS}")

    def _capsule(self, g: int, a: Array, b: Array) -> None:
        m = self.model
        ab = b - a
        half = 0.5 * float(np.linalg.norm(ab))
        m.geom_pos[g] = 0.5 * (a + b)
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, ab / max(2.0 * half, 1e-12))
        m.geom_quat[g] = quat
        m.geom_size[g, 1] = half
        m.geom_rbound[g] = half + m.geom_size[g, 0]

    def apply(self, layout: VesselLayout, data: mujoco.MjData | None = None) -> None:
        """Put the sites and capsules on ``layout`` (then ``mj_forward`` if ``data`` given)."""
        m, s = self.model, CAPSULE_SURFACE
        m.site_pos[self.intersection] = layout.intersection
        for v in VESSELS:
            trunk, branch = layout.trunks[v], layout.branches[v]
            m.site_pos[self.pin[v]] = trunk[-1]
            for sid, p in zip(self.sites[v], _resample(trunk, VESSEL_SITES), strict=True):
                m.site_pos[sid] = p
            pts = _resample(trunk, TRUNK_SEGMENTS + 1) * s
            segs = [(pts[k], pts[k + 1]) for k in range(TRUNK_SEGMENTS)]
            segs += [(branch[k] * s, branch[k + 1] * s) for k in range(BRANCH_SEGMENTS)]
            caps = self.capsules[v]
            for g, (a, b) in zip(caps, segs, strict=False):
                self._capsule(g, a, b)
            for g in caps[len(segs):]:  # spare capsules of a bigger scene: out of sight
                self._capsule(g, trunk[-1] * s, trunk[-1] * s)
        reach = max(float(np.hypot(p[:, 0], p[:, 1]).max()) for p in layout.trunks.values())
        # from the scene's own size, not the last layout's: a seed's image never depends on the
        # episodes before it
        m.geom_size[self.fundus, 0] = max(self._fundus_radius, reach + 0.0008)
        if data is not None:
            mujoco.mj_forward(m, data)
