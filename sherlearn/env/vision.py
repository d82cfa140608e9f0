"""The environment's vision step: the microscope frame through the colour detector and the task
tracker (:mod:`sherlearn.perception`) into ``observation.vision``.

Every :attr:`VisionConfig.every` control ticks (the camera rate, 25 Hz on the 100 Hz loop) the
step asks the backend for a frame (``backend.render("microscope", H, W)``: the simulated
pair's offscreen renderer, or the real pair's camera topic), projects the right tool tip (its
kinematics, in {S}) through the camera's registration, and runs the tracker; between frames the
last output is held. The same step runs on every backend; a backend without a camera is a
:class:`~sherlearn.errors.ConfigError` that says so.

The frame itself stays available as :attr:`VisionStep.frame` (the latest one rendered), so a
recorder or an image policy can reuse it instead of rendering again.

v1's microscope (:func:`configure_v1_microscope`): the camera's field of view frames the task's
view cone (a 35 deg half-angle at the eye centre; the round field stop inscribed in the image
lies :data:`FRAME_MARGIN_RAD` beyond the cone's edge on the retina), so far pins are out of the
image until the eye turns, and the
offscreen renderer draws without multisampling (~4.7 ms a 96x96 frame on software EGL instead of
~13 ms). v0's scene is left as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import VISION_FEATURE
from sherlearn.params import CONTROL_RATE_HZ, EyeParams
from sherlearn.perception import PinholeCamera, TaskTracker, TrackerConfig
from sherlearn.robot import PairObservation, RobotBackend

CAMERA = "microscope"
BASE_BODY = "right/base"
TARE_TICKS = 50
"""Ticks of the trial's start over which the tip-force sensor is tared (0.5 s at 100 Hz)."""
CAMERA_RATE_HZ = 25
"""[E] the vision step's frame rate: a surgical microscope camera's video rate (25-30 fps), and
the rate lerobot policies here train at, so each policy step sees a fresh frame; the tool moves
<= 0.1 mm (1 px) between frames at the expert's speeds."""
VISION_SIZE = 128
"""[E] frame size (square): the 35 deg view cone spans 128 px, ~9.6 px/mm at the retina, so a
vessel (0.15 mm) is 1-2 px wide and a pin (0.8 mm) ~8 px across; 96 px thins the vessels to
aliased dots."""


@dataclass(frozen=True)
class VisionConfig:
    """The vision step's camera rate and frame size."""

    rate_hz: float = CAMERA_RATE_HZ
    height: int = VISION_SIZE
    width: int = VISION_SIZE
    tracker: TrackerConfig | None = None

    def every(self, control_dt_s: float) -> int:
        """Control ticks per frame; the camera rate must divide the control rate."""
        k = 1.0 / (self.rate_hz * control_dt_s)
        if self.rate_hz <= 0 or abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise ConfigError(f"vision rate {self.rate_hz} Hz must divide the control rate "
                              f"{1.0 / control_dt_s:g} Hz (e.g. 10, 20, 25 or 50)")
        return int(round(k))


FRAME_MARGIN_RAD = math.radians(3.0)
"""[E] the image's round field reaches this far beyond the task's view cone (at the eye
centre): a pin the planned eye turn brings 1.5 deg inside the view is then whole in the image
(a pin's radius is 2.1 deg), while pins 10-15 deg outside stay out of it until the eye turns."""


def view_cone_fovy_rad(model: Any, eye: EyeParams, half_angle_rad: float) -> float:
    """The microscope's vertical field of view whose inscribed circle is the cone of
    ``half_angle_rad`` at the eye centre, on the retina (the camera looks along -z at the eye
    centre, the world origin)."""
    cam_z = float(model.cam_pos[model.camera(CAMERA).id][2])
    r = eye.retina_radius_m
    return 2.0 * math.atan(r * math.sin(half_angle_rad) / (cam_z + r * math.cos(half_angle_rad)))


def configure_v1_microscope(model: Any, eye: EyeParams, half_angle_rad: float) -> None:
    """v1's microscope on a MuJoCo model, before any renderer is made: the view cone framed,
    no multisampling."""
    model.cam_fovy[model.camera(CAMERA).id] = math.degrees(
        view_cone_fovy_rad(model, eye, half_angle_rad + FRAME_MARGIN_RAD))
    model.vis.quality.offsamples = 0


def scene_camera(width: int, height: int, eye: EyeParams, half_angle_rad: float
                 ) -> tuple[PinholeCamera, NDArray[np.float64]]:
    """The bundled scene's v1 microscope and eye centre in {S} (the real pair's default
    registration until a calibration file replaces it)."""
    import mujoco

    from sherlearn.robot.sim.pair import scene_path

    model = mujoco.MjModel.from_xml_path(str(scene_path()))
    configure_v1_microscope(model, eye, half_angle_rad)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return mujoco_camera(model, data, width, height)


def mujoco_camera(model: Any, data: Any, width: int, height: int
                  ) -> tuple[PinholeCamera, NDArray[np.float64]]:
    """The model's microscope registered to the right base, and the eye centre (the world
    origin) in {S}."""
    base = model.body(BASE_BODY).id
    rot = np.asarray(data.xmat[base], dtype=float).reshape(3, 3)
    eye_s = rot.T @ (np.zeros(3) - np.asarray(data.xpos[base], dtype=float))
    return PinholeCamera.from_mujoco(model, data, width, height, CAMERA, BASE_BODY), eye_s


class VisionStep:
    """The microscope -> ``observation.vision`` step of an environment (see the module).

    Args:
        backend: the robot pair; ``render("microscope", H, W)`` gives its frames.
        camera: the microscope's registration to the right base {S}; ``eye_centre_s``: the
            eye centre in {S} [m] (for the image scale at the retina, and the tip's view
            angle).
        view_half_angle_rad: the task's view cone (v1's 35 deg): the tracker counts a pin
            touched only with the tip inside it (:meth:`tip_view_angle`); None: no view rule.
    """

    def __init__(self, backend: RobotBackend, camera: PinholeCamera,
                 eye_centre_s: NDArray[np.float64], config: VisionConfig | None = None,
                 eye: EyeParams | None = None, view_half_angle_rad: float | None = None
                 ) -> None:
        self.backend = backend
        self.config = config or VisionConfig()
        self.every = self.config.every(float(backend.control_dt_s))
        self.camera = camera.resized(self.config.width, self.config.height)
        depth = self.camera.depth_of(eye_centre_s) + (eye or EyeParams()).retina_radius_m
        self.eye_centre_s = np.asarray(eye_centre_s, dtype=float)
        # the microscope's axis in {S}: the camera looks along its -z, through the eye centre
        self.axis_s = np.asarray(self.camera.rot_s_cam, dtype=float) @ np.array([0.0, 0.0, -1.0])
        self.tracker = TaskTracker(self.camera.px_per_m(depth) * 1e-3, self.config.tracker,
                                   view_half_angle_rad=view_half_angle_rad)
        self.frame: NDArray[np.uint8] | None = None
        self.frame_time_s = math.nan
        self._ticks = 0
        # since the last frame: the right tip force's peak over the ticks with the tip in the
        # view [N] (NaN: no such tick), whether the tool read a force at all, the tip's least
        # view angle [rad]
        self._peak_in_view_n, self._sensed, self._min_angle = math.nan, False, math.inf
        self._tare_sum, self._tare_n = np.zeros(3), 0
        self._out: NDArray[np.float32] = np.zeros(VISION_FEATURE.dim, dtype=np.float32)

    @property
    def output(self) -> NDArray[np.float32]:
        """The latest ``observation.vision`` (held between frames)."""
        return self._out.copy()

    @property
    def rate_hz(self) -> float:
        return CONTROL_RATE_HZ / self.every if self.every else math.nan

    def _render(self) -> NDArray[np.uint8]:
        render = getattr(self.backend, "render", None)
        if render is None:
            raise ConfigError(f"the vision step needs a microscope camera, and "
                              f"{type(self.backend).__name__} has none: give the backend a "
                              "camera (render) or build the environment with vision=False")
        frame: NDArray[np.uint8] = render(CAMERA, self.config.height, self.config.width)
        return frame

    def reset(self, order: tuple[str, ...], obs: PairObservation) -> NDArray[np.float32]:
        """A new trial: the tracker reset with the vessel order, a first frame."""
        self.tracker.reset(order)
        self._ticks = 0
        self._tare_sum, self._tare_n = np.zeros(3), 0
        self._note(obs)
        return self._see(obs)

    def _tared_tip_force(self, obs: PairObservation) -> float:
        """The right tool's FBG tip-force magnitude [N] after the sensor's tare: the mean of
        its readings over the trial's first :data:`TARE_TICKS` ticks (the tool is outside the eye's
        contact then; a lab tares its FBG tools the same way), so a bias (0.5 mN sd per axis)
        is no contact. NaN where the reading has none."""
        f = np.asarray(getattr(obs.arms["right"], "tip_force", ()), dtype=float)
        if f.shape != (3,) or not np.isfinite(f).all():
            return math.nan
        if self._tare_n < TARE_TICKS:
            self._tare_sum += f
            self._tare_n += 1
        d = f - self._tare_sum / self._tare_n
        return float(math.sqrt(float(d @ d)))

    def tick(self, obs: PairObservation) -> NDArray[np.float32]:
        """After a control tick: a new frame every ``every`` ticks, else the held output (the
        right tip force's peak in between goes to the tracker with the next frame)."""
        self._ticks += 1
        self._note(obs)
        if self._ticks % self.every == 0:
            return self._see(obs)
        return self._out.copy()

    def _note(self, obs: PairObservation) -> None:
        """One tick's tip force and view angle into the peaks the next frame's tracker gets:
        a contact counts in view only on a tick with the tip in view (the contact and the
        eye's turn that brings the pin into view can fall between two frames)."""
        f, a = self._tared_tip_force(obs), self.tip_view_angle(obs)
        self._min_angle = min(self._min_angle, a)
        if math.isfinite(f):  # NaN: no sensor reading (the image-only rules then)
            self._sensed = True
            if self.tracker.angle_in_view(a) and (math.isnan(self._peak_in_view_n)
                                                or f > self._peak_in_view_n):
                self._peak_in_view_n = f

    def tip_uv(self, obs: PairObservation) -> NDArray[np.float64]:
        """The right tool tip's image position [px], from its kinematics."""
        return np.asarray(self.camera.project(obs.arms["right"].tip_pose[:3, 3]), dtype=float)

    def tip_view_angle(self, obs: PairObservation) -> float:
        """The right tool tip's angle from the microscope's axis, seen from the eye centre
        [rad], from its kinematics (the task's view rule measures a pin's the same way)."""
        d = np.asarray(obs.arms["right"].tip_pose[:3, 3], dtype=float) - self.eye_centre_s
        n = float(np.linalg.norm(d))
        return math.acos(max(-1.0, min(1.0, float(d @ self.axis_s) / n))) if n > 0 else 0.0

    def _see(self, obs: PairObservation) -> NDArray[np.float32]:
        self.frame = self._render()
        self.frame_time_s = float(obs.time_s)
        # with the sensor: the peak in view, 0 without a tick in view (no contact counts then)
        peak = None if not self._sensed else (
            self._peak_in_view_n if math.isfinite(self._peak_in_view_n) else 0.0)
        angle = self._min_angle
        self._peak_in_view_n, self._sensed, self._min_angle = math.nan, False, math.inf
        self._out = self.tracker.update(self.frame, self.tip_uv(obs), peak, angle)
        return self._out.copy()
