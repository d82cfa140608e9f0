"""The vessel-following trial of the paper (Section III-B), as a waypoint sequence on the retina.

A trial starts at the intersection of the four vessels, follows the vessels in a random order
with the tip close to the retina without touching it, touches each vessel's pin, comes back
along the vessel, and ends at the intersection. Waypoints live in the eye's frame and move with
the eye; the right (dominant) tool does the task, the left one holds or re-orients the eye.

Success: every pin touched, in the trial's order; back at the intersection after the last pin;
no retina contact outside the pins; within the time limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import ARMS, SCLERA_LIMIT_N, EyeParams
from sherlearn.robot.sim import kernel
from sherlearn.robot.sim.pair import VESSELS, SimPair, Truth

Array = NDArray[np.float64]

HOVER_GAP_M = 0.0003
"""Gap between the tip's surface and the retina while following a vessel [m]."""
REACH_TOL_M = 0.0003
"""A waypoint counts as reached within this distance [m]."""


@dataclass(frozen=True)
class Waypoint:
    eye_pos: Array  # (3,) in the eye frame (world at zero eye rotation)
    vessel: str | None
    is_pin: bool


def vessel_order_text(order: tuple[str, ...]) -> str:
    return "follow the vessels " + ", ".join(order) + "; touch each pin; return to the intersection"


@dataclass
class TrialState:
    order: tuple[str, ...]
    waypoints: list[Waypoint]
    index: int = 0
    pins_touched: list[str] = field(default_factory=list)
    retina_contacts: int = 0
    in_retina_contact: bool = False
    tracking_error_m: list[float] = field(default_factory=list)
    left_eye: bool = False

    @property
    def returned(self) -> bool:
        """Back at the intersection after the last vessel: the last waypoint was reached."""
        return self.index >= len(self.waypoints)

    @property
    def done_fraction(self) -> float:
        return self.index / len(self.waypoints)

    @property
    def success(self) -> bool:
        return (self.returned and self.pins_touched == list(self.order)
                and self.retina_contacts == 0 and not self.left_eye)


class VesselTrial:
    """Builds the trial's waypoints and scores the tool against them."""

    def __init__(self, sim: SimPair, eye: EyeParams) -> None:
        self.sim = sim
        self.eye = eye
        self.hover_radius = eye.retina_radius_m - eye.tip_radius_m - HOVER_GAP_M
        # the eye frame equals the world frame at zero eye rotation (reset state)
        sim.reset()
        self.vessels = {v: sim.vessel_world(v) for v in VESSELS}
        self.intersection = sim.intersection_world()
        self._segments = {}
        for v, pts in self.vessels.items():
            ab = pts[1:] - pts[:-1]
            self._segments[v] = (pts[:-1], ab, (ab * ab).sum(axis=1))
        self.state = TrialState(order=VESSELS, waypoints=[])

    def _hover(self, p: Array) -> Array:
        return p * (self.hover_radius / np.linalg.norm(p))

    def reset(self, rng: np.random.Generator) -> TrialState:
        order = tuple(str(v) for v in rng.permutation(VESSELS))
        wps = [Waypoint(self._hover(self.intersection), None, False)]
        for v in order:
            pts = self.vessels[v]
            for k in range(1, len(pts)):
                wps.append(Waypoint(self._hover(pts[k]), v, k == len(pts) - 1))
            for k in range(len(pts) - 2, -1, -1):
                wps.append(Waypoint(self._hover(pts[k]), v, False))
        self.state = TrialState(order=order, waypoints=wps)
        return self.state

    def eye_rotation(self) -> Array:
        return np.asarray(self.sim.data.xmat[self.sim.eye_body], dtype=float).reshape(3, 3)

    def target_world(self) -> Array:
        s = self.state
        wp = s.waypoints[min(s.index, len(s.waypoints) - 1)]
        return self.eye_rotation() @ wp.eye_pos

    def current(self) -> Waypoint:
        s = self.state
        return s.waypoints[min(s.index, len(s.waypoints) - 1)]

    def _contact_and_tracking(self, truth: Truth, depth_right_m: float, tip: Array, rot: Array,
                              ev: dict[str, float]) -> Waypoint:
        """The tick's retina contact (a new contact is an event), leaving the eye, and the
        tracking error along the current vessel; returns the current waypoint."""
        s = self.state
        touching = truth.retina_penetration > 0.0
        if touching and not s.in_retina_contact:
            s.retina_contacts += 1
            ev["retina_contact"] = 1.0
        s.in_retina_contact = touching
        if depth_right_m < 0.001:
            s.left_eye = True
        wp = self.current()
        if wp.vessel is not None:
            s.tracking_error_m.append(self._vessel_distance(tip, rot, wp.vessel))
        return wp

    def update(self, truth: Truth, depth_right_m: float) -> dict[str, float]:
        """Advance the trial after a tick; returns the tick's events for the reward."""
        s = self.state
        ev = {"waypoint": 0.0, "pin": 0.0, "retina_contact": 0.0, "wrong_pin": 0.0}
        tip = truth.tip_world["right"]
        rot = self.eye_rotation()
        # pins: first touch of each counts, in the order they happen
        for k, v in enumerate(VESSELS):
            if truth.pin_penetration[k] > 0.0 and v not in s.pins_touched:
                s.pins_touched.append(v)
                ev["pin"] = 1.0
                expected = s.order[len(s.pins_touched) - 1]
                if v != expected:
                    ev["wrong_pin"] = 1.0
        wp = self._contact_and_tracking(truth, depth_right_m, tip, rot, ev)
        if s.index < len(s.waypoints):
            off = tip - rot @ wp.eye_pos
            reached = math.sqrt(float(off @ off)) < REACH_TOL_M
            if wp.is_pin:
                reached = wp.vessel in s.pins_touched
            if reached:
                s.index += 1
                ev["waypoint"] = 1.0
        return ev

    def _vessel_distance(self, tip_world: Array, rot: Array, vessel: str) -> float:
        """Distance from the tip, projected on the retina, to the vessel's polyline [m]."""
        p = rot.T @ tip_world
        p = p * (self.eye.retina_radius_m / max(math.sqrt(float(p @ p)), 1e-9))
        a, ab, ab2 = self._segments[vessel]
        return float(kernel.polyline_distance(p, a, ab, ab2))


# ---------------------------------------------------------------------- task sources
class TaskSource(Protocol):
    """Where an environment's task comes from: the trial's target and outcome, as one dict.

    :meth:`report` keys (all optional but ``task``): ``target_rel_m`` (3,) the right tool's next
    target relative to its tip in its base frame, ``is_pin``, ``progress``, ``order``,
    ``pins_touched``, ``retina_contacts``, ``success``, ``returned``, ``left_eye``,
    ``tracking_error_m``, ``true_sclera_force`` (4,), ``tip_force_norm``, ``eye_rotation_rad``,
    ``time_s``. The ROS stand-in publishes the same dict on its task topic.
    """

    def reset(self, rng: np.random.Generator) -> None: ...

    def update(self) -> dict[str, float]: ...

    def report(self) -> dict[str, Any]: ...

    def reward(self, events: dict[str, float]) -> float: ...


class SimTask:
    """The vessel-following trial scored on the simulated pair's ground truth."""

    def __init__(self, sim: SimPair) -> None:
        self.sim = sim
        self.trial = VesselTrial(sim, sim.params.eye)
        self._prev_dist = 0.0
        self._text = vessel_order_text(self.trial.state.order)

    def reset(self, rng: np.random.Generator) -> None:
        self.trial.reset(rng)
        self._text = vessel_order_text(self.trial.state.order)  # fixed for the trial
        self._prev_dist = self._target_distance()

    def update(self) -> dict[str, float]:
        return self.trial.update(self.sim.truth(), self.sim.reading("right").insertion_depth)

    def _target_distance(self) -> float:
        off = self.trial.target_world() - self.sim.truth().tip_world["right"]
        return math.sqrt(float(off @ off))

    def reward(self, ev: dict[str, float]) -> float:
        """Progress towards the target (per mm), waypoints and pins, less retina contact and
        the true sclera force relative to the limit."""
        dist = self._target_distance()
        progress = (self._prev_dist - dist) * 1000.0
        self._prev_dist = dist
        force = (sum(float(f @ f) for f in self.sim.truth().sclera_force.values())
                 / SCLERA_LIMIT_N**2)
        r = progress + ev["waypoint"] + 5.0 * ev["pin"] - 5.0 * ev["wrong_pin"]
        r -= 2.0 * ev["retina_contact"] + 0.05 * force
        if self.trial.state.success:
            r += 10.0
        return float(r)

    def report(self) -> dict[str, Any]:
        st, truth, right = self.trial.state, self.sim.truth(), self.sim.reading("right")
        target = self.sim.world_to_base("right", self.trial.target_world()) - right.tip_pose[:3, 3]
        return {
            "time_s": self.sim.time_s, "order": st.order, "task": self._text,
            "target_rel_m": target, "is_pin": float(self.trial.current().is_pin),
            "progress": st.done_fraction, "success": st.success, "returned": st.returned,
            "left_eye": st.left_eye, "pins_touched": tuple(st.pins_touched),
            "retina_contacts": st.retina_contacts,
            "tracking_error_m": st.tracking_error_m[-1] if st.tracking_error_m else None,
            "true_sclera_force": np.concatenate([truth.sclera_force[a] for a in ARMS]),
            "tip_force_norm": float(np.linalg.norm(self.sim.tip_force_world("right"))),
            "eye_rotation_rad": truth.eye_rotation_rad,
        }


class PublishedTask:
    """The task as a robot backend publishes it (the ROS stand-in's task topic); an empty dict
    on a real pair, where the target and outcome are unknown (NaN / False)."""

    def __init__(self, backend: Any) -> None:
        self.backend = backend

    def reset(self, rng: np.random.Generator) -> None:
        """The backend resets its own trial (``reset_episode``)."""

    def update(self) -> dict[str, float]:
        return {}

    def report(self) -> dict[str, Any]:
        return dict(getattr(self.backend, "task", None) or {})

    def reward(self, events: dict[str, float]) -> float:
        return 0.0
