"""The microscope as a pinhole camera registered to the right arm's base frame {S}.

Image coordinates: ``u`` to the right, ``v`` down, in pixels, continuous; the pixel in row ``r``
and column ``c`` covers ``[c, c + 1) x [r, r + 1)`` (its centre at ``(c + 0.5, r + 0.5)``).
The camera frame is OpenGL's (MuJoCo's): x right, y up, looking along -z.

The registration is the camera's pose in {S} (``rot_s_cam``: camera axes in {S};
``pos_s_cam``: its optical centre in {S} [m]). On the simulated pair it comes from the MuJoCo
model (:meth:`PinholeCamera.from_mujoco`, the camera and the base body's poses); on the real
pair from a JSON file with the same numbers (:meth:`to_json` / :meth:`from_json`), the result of
a camera-to-robot calibration.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

Array = NDArray[np.float64]
JSON_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "rot_s_cam", "pos_s_cam")


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics (pixels) and the pose of the camera in the right arm's base frame {S}."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rot_s_cam: tuple[tuple[float, ...], ...]  # (3, 3): camera axes (columns) in {S}
    pos_s_cam: tuple[float, ...]  # (3,): optical centre in {S} [m]

    def __post_init__(self) -> None:
        r = np.asarray(self.rot_s_cam, dtype=float)
        if r.shape != (3, 3) or np.asarray(self.pos_s_cam).shape != (3,):
            raise ConfigError("camera registration needs rot_s_cam 3x3 and pos_s_cam of 3 "
                              "numbers (the camera's pose in the right arm's base frame)")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6):
            raise ConfigError("camera rot_s_cam is not a rotation matrix; pass the camera "
                              "axes in {S} as orthonormal columns")
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"camera size {self.width}x{self.height} and focal lengths "
                              f"{self.fx}, {self.fy} must be positive")

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_fovy(cls, fovy_rad: float, width: int, height: int, rot_s_cam: Array,
                  pos_s_cam: Array) -> PinholeCamera:
        """A camera of vertical field of view ``fovy_rad`` (square pixels, centred)."""
        f = 0.5 * height / math.tan(0.5 * fovy_rad)
        rot = tuple(tuple(float(x) for x in row) for row in np.asarray(rot_s_cam, dtype=float))
        return cls(int(width), int(height), f, f, 0.5 * width, 0.5 * height, rot,
                   tuple(float(x) for x in np.asarray(pos_s_cam, dtype=float)))

    @classmethod
    def from_mujoco(cls, model: Any, data: Any, width: int, height: int,
                    camera: str = "microscope", base_body: str = "right/base") -> PinholeCamera:
        """The MuJoCo model's ``camera`` registered to ``base_body``'s frame (poses from
        ``data`` after a forward pass; both are fixed in the world)."""
        cam, base = model.camera(camera).id, model.body(base_body).id
        rot_wc = np.asarray(data.cam_xmat[cam], dtype=float).reshape(3, 3)
        rot_ws = np.asarray(data.xmat[base], dtype=float).reshape(3, 3)
        pos_w = np.asarray(data.cam_xpos[cam], dtype=float) - np.asarray(data.xpos[base])
        fovy = math.radians(float(model.cam_fovy[cam]))
        return cls.from_fovy(fovy, width, height, rot_ws.T @ rot_wc, rot_ws.T @ pos_w)

    def resized(self, width: int, height: int) -> PinholeCamera:
        """The same camera imaging at another size (intrinsics scaled)."""
        sx, sy = width / self.width, height / self.height
        return PinholeCamera(int(width), int(height), self.fx * sx, self.fy * sy,
                             self.cx * sx, self.cy * sy, self.rot_s_cam, self.pos_s_cam)

    # ------------------------------------------------------------------ geometry
    def to_camera(self, points_s: Array) -> Array:
        """(..., 3) points in {S} -> the camera frame [m]."""
        r = np.asarray(self.rot_s_cam)
        out: Array = (np.asarray(points_s, dtype=float) - np.asarray(self.pos_s_cam)) @ r
        return out

    def project(self, points_s: Array) -> Array:
        """(..., 3) points in {S} -> (..., 2) image positions (u, v) [px]; NaN behind the
        camera."""
        pc = self.to_camera(points_s)
        depth = -pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.fx * pc[..., 0] / depth
            v = self.cy - self.fy * pc[..., 1] / depth
        uv = np.stack([u, v], axis=-1)
        uv[depth <= 0] = np.nan
        return uv

    def px_per_m(self, depth_m: float) -> float:
        """Image scale of a length across the view at ``depth_m`` from the camera [px/m]."""
        return self.fx / depth_m

    def depth_of(self, point_s: Array) -> float:
        """Distance of ``point_s`` ({S}) in front of the camera along its axis [m]."""
        return float(-self.to_camera(point_s)[..., 2])

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        return {k: (list(map(list, self.rot_s_cam)) if k == "rot_s_cam"
                    else list(self.pos_s_cam) if k == "pos_s_cam" else getattr(self, k))
                for k in JSON_KEYS} | {"frame": "right arm base {S}", "units": "px, m"}

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PinholeCamera:
        missing = [k for k in JSON_KEYS if k not in d]
        if missing:
            raise ConfigError(f"camera calibration lacks {', '.join(missing)}; it needs "
                              f"{', '.join(JSON_KEYS)} (see PinholeCamera.to_json)")
        rot = tuple(tuple(float(x) for x in row) for row in d["rot_s_cam"])
        return cls(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]),
                   float(d["cx"]), float(d["cy"]), rot, tuple(float(x) for x in d["pos_s_cam"]))

    @classmethod
    def from_json(cls, path: str | Path) -> PinholeCamera:
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, ValueError) as err:
            raise ConfigError(f"cannot read camera calibration {path}: {err}; pass a JSON "
                              "file written by PinholeCamera.to_json") from err
        if not isinstance(d, dict):
            raise ConfigError(f"camera calibration {path} is not a JSON object")
        return cls.from_dict(d)
