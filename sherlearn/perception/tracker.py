"""The task tracker: the trial's phases in image space, from the microscope frames alone.

Reset with the vessel order (the task's plan, given to the surgeon as text). Per frame, with
the right tool tip's image position (its kinematics projected through the camera's
registration), it follows the phases: out along the current vessel's trunk to its pin, touch it
(the tip within :attr:`TrackerConfig.touch_mm` of the pin's centre in the image), back along the
trunk to the intersection (within :attr:`TrackerConfig.home_mm`), then the next vessel; after the
last one, the intersection. Phase changes come from the image only.

The next vessel point is the trunk point :attr:`TrackerConfig.lookahead_mm` along the trunk
beyond the tip's nearest trunk point, towards the pin (out) or the intersection (back). While the
pin is outside the view (until the left tool turns the eye) the trunk ends at its farthest
visible point and ``pin_seen`` is 0. A frame that loses something (the tool occluding the pin or
the intersection) keeps the last estimate and says so in ``*_seen``.

Output: the 10 numbers of :data:`sherlearn.features.VISION_NAMES`, float32.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import VISION_NAMES
from sherlearn.perception.colour import COLOURS, TOOL, Blob, ColourDetector, Image, Labels
from sherlearn.perception.trunk import PixelGraph, Trunk, trunk

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TrackerConfig:
    """Distances on the retina [mm], turned into pixels with the camera's scale."""

    lookahead_mm: float = 0.6
    """How far along the trunk the next vessel point lies (the task's waypoints are ~0.8 mm
    apart)."""
    touch_mm: float = 0.65
    """The pin counts as touched once the tip's image position, within this of the pin's
    centre (the pin's radius 0.4 mm plus the tip's 0.25 mm: touching spheres are no farther
    apart), moves away again (the tool turned back), or at once within ``press_mm``. The
    expert touches at 0.39-0.58 mm in the image (6 seeds, 24 touches) and turns back."""
    press_mm: float = 0.35
    retreat_mm: float = 0.15
    """Moving away by this from the closest approach counts as turning back."""
    turn_back_mm: float = 1.0
    """Heading out, the tip back towards the intersection by this from its farthest point (in
    the image) counts as the pin touched too: a pin the tool hides (the right tool's shaft
    covers a vessel that runs towards its port)."""
    min_out_mm: float = 2.0
    """... once the tip got this far from the intersection."""
    start_mm: float = 1.0
    """A vessel's out phase starts with the tip this close to the intersection (the first
    vessel's: the tool comes from its home to the intersection first, the task's first
    waypoint); before that no touch counts."""
    home_mm: float = 0.4
    """Back at the intersection within this (the task's reach tolerance is 0.3 mm)."""
    contact_n: float = 3.0e-3
    """With a tip-force sensor (the FBG tool's, ``observation.tip_force``): the pin counts as
    touched when the tip force's peak since the last frame reaches this while the tip is within
    ``contact_mm`` of the pin in the image, or out along the vessel ``min_out_mm`` from the
    intersection (a pin the shaft hides). [E] 3 mN: above the FBG's bias (0.5 mN sd per axis)
    and noise (0.3 mN per update) by ~3 sd of their norm, below the expert's pin presses
    (4-7 mN). The image-only rules above (closest approach, turn-back) are used only without
    the sensor: a learned policy that wavers near a pin, or turns back before it, fooled them
    into the next vessel."""
    contact_mm: float = 1.0
    view_margin_rad: float = math.radians(1.2)
    """With the task's view cone given (:class:`TaskTracker` ``view_half_angle_rad``): a contact
    counts only with the tip's view angle (its kinematics, about the eye centre from the
    microscope's axis) this far inside the cone, since the trial counts a pin only once the
    pin's centre is in view. [I] the tip at first contact lies 1.3-1.6 deg nearer the axis than
    the pin's centre (the expert, seeds 0-5, 24 touches). With 1.2 deg the tracker counts all
    24, each 2-26 ticks after the trial does and none before; without the check a learned BC
    pressing a pin 0.3-2.5 deg outside the view (seeds 1000, 1002, 1004, 1008) was counted,
    and so were 14 of the expert's 24 first contacts, made before its eye turn brought the pin
    into view."""
    pin_hold_fraction: float = 0.5
    """A pin blob smaller than this fraction of its largest sighting is occluded: the last
    estimate is kept."""


@dataclass
class TrackerState:
    """What the tracker carries between frames (image positions in px)."""

    order: tuple[str, ...] = ()
    vessel: int = 0  # index into order; len(order) when every vessel is done
    to_pin: bool = True
    pin: Array | None = None  # the current vessel's pin, last seen
    pin_px: int = 0  # its largest core so far
    closest: float = math.inf  # the tip's closest approach to the pin so far [px]
    farthest: float = 0.0  # the tip's farthest distance from the intersection, heading out [px]
    pin_rel: Array | None = None  # the pin relative to the intersection, when last seen
    started: bool = False  # the tip was at the intersection since this vessel began
    intersection: Array | None = None
    target: Array | None = None
    end: Array | None = None  # the trunk's far end (the pin, or the farthest visible point)
    seen: dict[str, bool] = field(default_factory=dict)


class TaskTracker:
    """Turns microscope frames into :data:`~sherlearn.features.VISION_NAMES` (see the module).

    Args:
        px_per_mm: the image scale at the retina.
        config: distances; ``detector``: the colour detector.
        view_half_angle_rad: the task's view cone (v1: 35 deg at the eye centre): a contact
            counts only with the tip inside it by ``config.view_margin_rad`` (the tip's view
            angle comes with each frame); None: no view rule.
    """

    def __init__(self, px_per_mm: float, config: TrackerConfig | None = None,
                 detector: ColourDetector | None = None,
                 view_half_angle_rad: float | None = None) -> None:
        if not (math.isfinite(px_per_mm) and px_per_mm > 0):
            raise ConfigError(f"tracker px_per_mm must be positive; got {px_per_mm}")
        self.px_per_mm = float(px_per_mm)
        self.config = config or TrackerConfig()
        self.detector = detector or ColourDetector.for_scale(px_per_mm)
        self.view_half_angle_rad = view_half_angle_rad
        self.tip_view_angle_rad = math.nan  # the latest frame's
        self.state = TrackerState()
        self.last_trunk: Trunk | None = None
        self.last_update_ms = math.nan  # the last update's cost, wall and CPU (benchmarks)
        self.last_update_cpu_ms = math.nan

    def reset(self, order: tuple[str, ...] | list[str]) -> None:
        """A new trial with this vessel order."""
        bad = [v for v in order if v not in COLOURS]
        if bad or not order:
            raise ConfigError(f"vessel order {tuple(order)} must name vessels of "
                              f"{', '.join(COLOURS)}")
        self.state = TrackerState(order=tuple(order))
        self.last_trunk = None

    @property
    def done(self) -> bool:
        return self.state.vessel >= len(self.state.order)

    def update(self, image: Image, tip_uv: Array, tip_force_n: float | None = None,
               tip_view_angle_rad: float | None = None) -> NDArray[np.float32]:
        """One frame, the tip's image position (u, v) [px] and, where the tool has the sensor,
        the peak tip-force magnitude since the last frame [N] -> the vision vector.
        ``tip_view_angle_rad``: the tip's angle from the microscope's axis at the eye centre
        (needed with ``view_half_angle_rad``; None there: no contact counts), its least since
        the last frame where ``tip_force_n`` is the peak over the ticks in view."""
        self.tip_view_angle_rad = math.nan if tip_view_angle_rad is None \
            else float(tip_view_angle_rad)
        if not self.state.order:
            raise ConfigError("the task tracker needs reset(order) before its first frame")
        t0, c0 = time.perf_counter(), time.thread_time()
        labels = self.detector.labels(image)
        st = self.state
        hit = self.detector.intersection(labels, st.intersection)
        if hit is None and st.intersection is not None:
            hit = self.detector.intersection(labels)
        st.seen["intersection"] = hit is not None
        if hit is not None:
            st.intersection = hit.uv
        tip = np.asarray(tip_uv, dtype=float)
        if not self.done:
            self._see_pin(self.detector.pin(labels, st.order[st.vessel]))
        self._advance(tip, tip_force_n)
        self._aim(labels, tip)
        out = self._vector(tip, labels.shape)
        self.last_update_ms = (time.perf_counter() - t0) * 1e3
        self.last_update_cpu_ms = (time.thread_time() - c0) * 1e3
        return out

    def _px(self, mm: float) -> float:
        return mm * self.px_per_mm

    def _see_pin(self, blob: Blob | None) -> None:
        st = self.state
        full = blob is not None and blob.pixels >= self.config.pin_hold_fraction * st.pin_px
        st.seen["pin"] = bool(full)
        if blob is not None and full:
            st.pin, st.pin_px = blob.uv, max(st.pin_px, blob.pixels)
            if st.intersection is not None:
                st.pin_rel = st.pin - st.intersection
        elif st.pin_rel is not None and st.intersection is not None:
            st.pin = st.intersection + st.pin_rel  # held, moved with the eye

    def _advance(self, tip: Array, tip_force_n: float | None = None) -> None:
        """Phase changes: the pin touched, back home."""
        st = self.state
        if self.done:
            return
        cfg = self.config
        if not st.started:
            st.started = st.intersection is not None and float(
                np.hypot(*(tip - st.intersection))) <= self._px(cfg.start_mm)
            return
        if tip_force_n is not None and math.isfinite(tip_force_n):
            if st.to_pin and tip_force_n >= cfg.contact_n and self._at_pin(tip) \
                    and self.tip_in_view():
                st.to_pin = False
        else:
            self._advance_by_image(tip)
        self._home(tip)

    def angle_in_view(self, angle_rad: float) -> bool:
        """A tip view angle inside the task's view by the margin (True without a view rule;
        False for NaN)."""
        if self.view_half_angle_rad is None:
            return True
        return angle_rad <= self.view_half_angle_rad - self.config.view_margin_rad

    def tip_in_view(self) -> bool:
        """The latest frame's tip view angle inside the task's view (:meth:`angle_in_view`)."""
        return self.angle_in_view(self.tip_view_angle_rad)

    def _at_pin(self, tip: Array) -> bool:
        """Where a tip contact is the pin's: within ``contact_mm`` of it, or (a pin the right
        shaft hides, never seen) out along the vessel at least ``min_out_mm`` from the
        intersection, where nothing else is to be touched."""
        st, cfg = self.state, self.config
        if st.pin is not None and float(np.hypot(*(tip - st.pin))) <= self._px(cfg.contact_mm):
            return True
        return st.intersection is not None and float(
            np.hypot(*(tip - st.intersection))) >= self._px(cfg.min_out_mm)

    def _advance_by_image(self, tip: Array) -> None:
        """Without a tip-force sensor: the touch from the image alone (closest approach, or
        the tool turning back)."""
        st, cfg = self.state, self.config
        if st.to_pin and st.pin is not None:
            d = float(np.hypot(*(tip - st.pin)))
            if d <= self._px(cfg.touch_mm):
                if d <= self._px(cfg.press_mm) or d > st.closest + self._px(cfg.retreat_mm):
                    st.to_pin = False
                st.closest = min(st.closest, d)
        if st.to_pin and st.intersection is not None:
            out = float(np.hypot(*(tip - st.intersection)))
            st.farthest = max(st.farthest, out)
            if st.farthest >= self._px(cfg.min_out_mm) and (
                    out < st.farthest - self._px(cfg.turn_back_mm)):
                st.to_pin = False

    def _home(self, tip: Array) -> None:
        """Coming back: at the intersection, the next vessel."""
        st = self.state
        if not st.to_pin and st.intersection is not None:
            if float(np.hypot(*(tip - st.intersection))) <= self._px(self.config.home_mm):
                st.vessel += 1
                st.to_pin, st.pin, st.pin_px, st.end = True, None, 0, None
                st.closest, st.farthest, st.pin_rel, st.started = math.inf, 0.0, None, True
                st.seen["pin"] = False

    def _aim(self, labels: Labels, tip: Array) -> None:
        """The next vessel point: along the trunk, in the phase's direction."""
        st = self.state
        st.seen["target"] = False
        if self.done or st.intersection is None or not st.started:  # first to the intersection
            if st.intersection is not None:
                st.target, st.seen["target"] = st.intersection, st.seen["intersection"]
            return
        vessel = labels == COLOURS.index(st.order[st.vessel]) + 1
        graph = PixelGraph(vessel, labels == TOOL)
        tr = trunk(graph, st.intersection, st.pin if st.seen.get("pin") else None)
        self.last_trunk = tr
        if tr is None:
            return
        st.end = tr.end
        s_tip, ahead = tr.locate(tip), self._px(self.config.lookahead_mm)
        if st.to_pin:
            beyond = s_tip + ahead - tr.length
            st.target = tr.at(s_tip + ahead)
            if tr.occluded and beyond > 0:  # on along its direction, under the tool
                st.target = tr.end + beyond * tr.direction()
        elif s_tip - ahead <= 0.0:
            st.target = st.intersection
        else:
            st.target = tr.at(s_tip - ahead)
        st.seen["target"] = True

    def _vector(self, tip: Array, shape: tuple[int, ...]) -> NDArray[np.float32]:
        st = self.state
        h, w = float(shape[0]), float(shape[1])
        target = st.target if st.target is not None else tip
        pin = st.pin if st.pin is not None else (st.end if st.end is not None else tip)
        n = len(st.order)
        out = [
            (target[0] - tip[0]) / w, (target[1] - tip[1]) / w, float(st.seen["target"]),
            (pin[0] - tip[0]) / w, (pin[1] - tip[1]) / w, float(bool(st.seen.get("pin"))),
            tip[0] / w, tip[1] / h, float(st.to_pin and not self.done),
            min(st.vessel, n) / n,
        ]
        vec = np.asarray(out, dtype=np.float32)
        assert vec.shape == (len(VISION_NAMES),)
        return vec
