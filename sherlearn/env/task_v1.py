"""The task of ``sherlearn/VesselFollowing-v1``: generated layouts, seen through the microscope.

As v0's trial (:mod:`sherlearn.env.task`): from the intersection along each vessel in the
trial's random order, touch its pin, back along it, end at the intersection. What v1 adds:

- the layout is drawn per episode from the environment's seed (:mod:`sherlearn.env.layout`):
  curved, branching vessels out to the periphery, the scene's sites and capsules moved onto it;
- the view rule: a waypoint counts only while it is inside the microscope's view cone
  (:attr:`~sherlearn.env.layout.LayoutConfig.view_half_angle_rad` about the optical axis, at the
  eye centre), and a pin only if touched while in view. Pins in the periphery lie 10-15 deg
  outside the view at rest, so the left tool must turn the eye; the right tool's depth changes
  by several mm between pins.

Success: every pin touched in view, in the trial's order; back at the intersection after the last
pin; no retina contact; within the time limit. The observation is v0's (``target_d*`` still
point at the current waypoint); the eye rotation a target needs is in the task's report and
``info`` (``view_rotation_needed_rad``), never in the observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from sherlearn.env.layout import (
    LayoutConfig,
    SceneLayout,
    VesselLayout,
    generate_layout,
    planned_rotation,
    polar_angle,
    view_angle,
)
from sherlearn.env.task import (
    REACH_TOL_M,
    Array,
    SimTask,
    TrialState,
    VesselTrial,
    vessel_order_text,
)
from sherlearn.params import ARMS, EyeParams
from sherlearn.robot.sim.pair import VESSELS, SimPair, Truth

V1_TIME_LIMIT_S = 120.0
"""[E] v1's episode length: the paper's trials take 21.6-27.5 s on average (SD up to 17 s) on a
layout whose vessels are ~4 mm long; v1's are ~8 mm, out and back, with eye turns between
vessels, so about twice the path and time, with the same margin v0's 60 s gives."""
VIEW_MARGIN_RAD = LayoutConfig().view_margin_rad
"""How far inside the view edge :meth:`SimTaskV1.view_rotation_needed` aims a pin by default."""


@dataclass
class ViewTrialState(TrialState):
    """v0's trial state and what the view rule adds."""

    pins_out_of_view: list[str] = field(default_factory=list)  # touched while out of view
    view_blocked_ticks: int = 0  # ticks at the target (or touching its pin) but out of view
    max_eye_rotation_rad: float = 0.0


class ViewTrial(VesselTrial):
    """v0's trial on a generated layout, scored through the microscope's view."""

    state: ViewTrialState

    def __init__(self, sim: SimPair, eye: EyeParams, config: LayoutConfig) -> None:
        super().__init__(sim, eye)
        self.config = config
        self.scene = SceneLayout(sim.model)
        self.layout: VesselLayout | None = None
        self._plans: dict[tuple[str, float], Array] = {}  # planned rotations of this layout
        self.state = ViewTrialState(order=VESSELS, waypoints=[])

    def reset(self, rng: np.random.Generator) -> ViewTrialState:
        layout = generate_layout(rng, self.eye, self.config)
        self.scene.apply(layout, self.sim.data)
        self.layout = layout
        self._plans = {}
        self.vessels = {v: np.asarray(p, dtype=float) for v, p in layout.trunks.items()}
        self.intersection = np.asarray(layout.intersection, dtype=float)
        for v, pts in self.vessels.items():
            ab = pts[1:] - pts[:-1]
            self._segments[v] = (pts[:-1], ab, (ab * ab).sum(axis=1))
        base = super().reset(rng)
        self.state = ViewTrialState(order=base.order, waypoints=base.waypoints)
        return self.state

    @property
    def half_angle(self) -> float:
        return self.config.view_half_angle_rad

    def in_view(self, rot: Array, p_eye: Array) -> bool:
        return view_angle(rot, p_eye) <= self.half_angle

    def _require_layout(self) -> VesselLayout:
        if self.layout is None:
            raise RuntimeError("the v1 trial has no layout before its first reset")
        return self.layout

    def _touch_pins(self, truth: Truth, rot: Array, ev: dict[str, float]) -> None:
        """First touch of each pin counts, in view only, in the order they happen."""
        s, layout = self.state, self._require_layout()
        for k, v in enumerate(VESSELS):
            if truth.pin_penetration[k] <= 0.0 or v in s.pins_touched:
                continue
            if not self.in_view(rot, layout.pin(v)):
                ev["pin_out_of_view"] = 1.0
                if v not in s.pins_out_of_view:
                    s.pins_out_of_view.append(v)
                continue
            s.pins_touched.append(v)
            ev["pin"] = 1.0
            if v != s.order[len(s.pins_touched) - 1]:
                ev["wrong_pin"] = 1.0

    def update(self, truth: Truth, depth_right_m: float) -> dict[str, float]:
        """Advance the trial after a tick; returns the tick's events for the reward."""
        s = self.state
        ev = {"waypoint": 0.0, "pin": 0.0, "retina_contact": 0.0, "wrong_pin": 0.0,
              "out_of_view": 0.0, "pin_out_of_view": 0.0}
        tip, rot = truth.tip_world["right"], self.eye_rotation()
        self._touch_pins(truth, rot, ev)
        s.max_eye_rotation_rad = max(s.max_eye_rotation_rad, truth.eye_rotation_rad)
        wp = self._contact_and_tracking(truth, depth_right_m, tip, rot, ev)
        if s.index < len(s.waypoints):
            target = rot @ wp.eye_pos  # world; polar_angle(target) is view_angle(rot, eye_pos)
            off = tip - target
            reached = math.sqrt(float(off @ off)) < REACH_TOL_M
            if wp.is_pin:
                reached = wp.vessel in s.pins_touched
                if not reached and truth.pin_penetration[VESSELS.index(wp.vessel)] > 0.0:
                    s.view_blocked_ticks += 1  # touching its pin, but out of view
                    ev["out_of_view"] = 1.0
            elif reached and not polar_angle(target) <= self.half_angle:
                s.view_blocked_ticks += 1
                ev["out_of_view"] = 1.0
                reached = False
            if reached:
                s.index += 1
                ev["waypoint"] = 1.0
        return ev

    def eye_rotation_vector(self) -> Array:
        """(3,) the eye's rotation from rest as a world rotation vector (axis * angle) [rad]."""
        quat, vec = np.zeros(4), np.zeros(3)
        mujoco.mju_mat2Quat(quat, self.eye_rotation().reshape(9))
        mujoco.mju_quat2Vel(vec, quat, 1.0)
        return vec

    def view_rotation_needed(self, margin_rad: float = VIEW_MARGIN_RAD) -> Array:
        """(3,) world rotation vector from rest that brings the current vessel's pin
        ``margin_rad`` inside the view (zero on the way to the intersection and for a pin in
        view at rest): where the left tool should hold the eye."""
        wp = self.current()
        if wp.vessel is None:
            return np.zeros(3)
        key = (wp.vessel, margin_rad)
        if key not in self._plans:  # fixed for a layout: computed once per vessel
            self._plans[key] = planned_rotation(self._require_layout(), wp.vessel, margin_rad)
        return self._plans[key].copy()


class SimTaskV1(SimTask):
    """The v1 trial scored on the simulated pair's ground truth (v0's reward)."""

    trial: ViewTrial

    def __init__(self, sim: SimPair, config: LayoutConfig | None = None) -> None:
        self.sim = sim
        self.trial = ViewTrial(sim, sim.params.eye, config or LayoutConfig())
        self._prev_dist = 0.0
        self._text = vessel_order_text(self.trial.state.order)

    @property
    def layout(self) -> VesselLayout | None:
        return self.trial.layout

    def view_rotation_needed(self, margin_rad: float = VIEW_MARGIN_RAD) -> Array:
        """See :meth:`ViewTrial.view_rotation_needed` (an expert's plan; not an observation)."""
        return self.trial.view_rotation_needed(margin_rad)

    def report(self) -> dict[str, Any]:
        """:meth:`SimTask.report`'s keys, then v1's: computed together (it runs every tick), the
        current target's world position serving both the relative target and the view angle;
        the same numbers as ``SimTask.report`` (tests/test_tick_fast_paths.py holds them equal)."""
        trial, st, sim = self.trial, self.trial.state, self.sim
        truth, right = sim.truth(), sim.reading("right")
        wp = trial.current()
        target = trial.eye_rotation() @ wp.eye_pos  # trial.target_world()
        angle = polar_angle(target)  # view_angle(eye_rotation, wp.eye_pos)
        tip_f = sim.tip_force_world("right")
        return {
            "time_s": sim.time_s, "order": st.order, "task": self._text,
            "target_rel_m": sim.world_to_base("right", target) - right.tip_pose[:3, 3],
            "is_pin": float(wp.is_pin), "progress": st.done_fraction, "success": st.success,
            "returned": st.returned, "left_eye": st.left_eye,
            "pins_touched": tuple(st.pins_touched), "retina_contacts": st.retina_contacts,
            "tracking_error_m": st.tracking_error_m[-1] if st.tracking_error_m else None,
            "true_sclera_force": np.concatenate([truth.sclera_force[a] for a in ARMS]),
            "tip_force_norm": math.sqrt(float(tip_f.dot(tip_f))),  # np.linalg.norm's arithmetic
            "eye_rotation_rad": truth.eye_rotation_rad,
            "version": "v1",
            "target_in_view": bool(angle <= trial.half_angle),
            "target_view_angle_rad": angle,
            "view_half_angle_rad": trial.half_angle,
            "view_rotation_needed_rad": trial.view_rotation_needed(),
            "eye_rotation_vec_rad": trial.eye_rotation_vector(),
            "pins_out_of_view": tuple(st.pins_out_of_view),
            "view_blocked_ticks": st.view_blocked_ticks,
            "max_eye_rotation_rad": st.max_eye_rotation_rad,
        }
