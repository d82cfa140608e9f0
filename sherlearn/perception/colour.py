"""The microscope colour detector: vessel pixels, pin blobs and the intersection.

Classes are thresholds in HSV (hue in degrees, saturation and value 0..1), a colour space
whose hue and saturation survive the lighting: in the simulated microscope the fundus ranges
from washed-out cream (V 1.0, S 0.30) to orange (S 0.61) as the eye turns under the light,
while the vessels keep their hue within 8 deg down to V 0.16 at their shaded edges (measured
with MuJoCo's segmentation render: 1st-99th percentiles over 30 frames of three v1 episodes;
tests/test_perception.py pins the classes against it). The thresholds (:class:`ColourThresholds`):

- a vessel colour: S >= 0.45 and V >= 0.10 and hue in its window: red 340..10, yellow 45..75,
  green 95..165, blue 200..255 (the fundus lies at 20..41, the cyan ports at 180);
- tool (the shafts, grey metal, and their white tips): S < 0.25 and not fundus-bright
  (V < 0.6), or white (S < 0.15, V >= 0.6); the tool occludes the vessels, so the tracker lets
  paths pass through it.

Only pixels inside the microscope's round field stop count (a disc inscribed in the image):
the square image's corners lie outside the view cone.

A pin is a blob of its vessel's colour much thicker than the vessel line: what survives a box
erosion of half-size ``erode_px`` (a pin's radius is ~5x a vessel's; 1 px at v1's 9.2 px/mm,
:meth:`ColourDetector.for_scale`). The intersection is where the dilated masks of at least
three colours meet (the tool counting for a hidden fourth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d

from sherlearn.errors import ConfigError

COLOURS: tuple[str, ...] = ("red", "green", "blue", "yellow")
"""The vessel colours, in the labels' order (label k + 1 is COLOURS[k])."""
PIN_RADIUS_MM = 0.4
"""The phantom's pins' radius (EyeParams.pin_radius_m)."""
TOOL = len(COLOURS) + 1
"""The label of tool pixels."""
Image = NDArray[np.uint8]
Mask = NDArray[np.bool_]
Labels = NDArray[np.uint8]


@dataclass(frozen=True)
class ColourThresholds:
    """HSV windows of the classes (hue in degrees, [lo, hi), wrapping when lo > hi)."""

    hue_deg: tuple[tuple[float, float], ...] = ((340.0, 10.0), (95.0, 165.0), (200.0, 255.0),
                                                (45.0, 75.0))  # red, green, blue, yellow
    min_saturation: float = 0.45
    min_value: float = 0.10
    tool_max_saturation: float = 0.25
    tool_max_value: float = 0.6
    white_max_saturation: float = 0.15


def hsv(image: Image) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """(H, W, 3) uint8 RGB -> hue [deg, 0..360), saturation, value (float32 arrays)."""
    x = image.astype(np.float32) * np.float32(1.0 / 255.0)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    c = mx - mn
    inv = np.float32(60.0) / np.maximum(c, np.float32(1e-6))
    h = np.where(mx == r, (g - b) * inv, np.where(mx == g, (b - r) * inv + 120.0,
                                                    (r - g) * inv + 240.0))
    h = np.where(h < 0, h + 360.0, h).astype(np.float32)
    s = c / np.maximum(mx, np.float32(1e-6))
    return h, s, mx


def field_stop(height: int, width: int) -> Mask:
    """The microscope's round field: pixels whose centre lies inside the inscribed disc."""
    v, u = np.mgrid[0:height, 0:width]
    r = 0.5 * min(height, width)
    return np.asarray(((u + 0.5 - 0.5 * width) ** 2 + (v + 0.5 - 0.5 * height) ** 2) <= r * r)


def box_count(masks: NDArray[np.bool_], k: int) -> NDArray[np.int32]:
    """(..., H, W) masks -> how many pixels of each lie in the (2k+1)^2 box about each pixel
    (outside the image counts as empty), by an integral image of the zero-padded masks."""
    *lead, h, w = masks.shape
    n = 2 * k + 1
    ii = np.zeros((*lead, h + n, w + n), dtype=np.int32)
    ii[..., k + 1:k + 1 + h, k + 1:k + 1 + w] = masks
    ii = ii.cumsum(axis=-2).cumsum(axis=-1)
    out: NDArray[np.int32] = (ii[..., n:, n:] - ii[..., :-n, n:] - ii[..., n:, :-n]
                              + ii[..., :-n, :-n])
    return out


def erode(mask: Mask, k: int) -> Mask:
    """Box erosion of half-size ``k`` (outside the image counts as empty)."""
    return np.asarray(box_count(mask, k) == (2 * k + 1) ** 2)


def dilate(mask: Mask, k: int) -> Mask:
    """Box dilation of half-size ``k`` of (..., H, W) masks (separable maximum filters)."""
    out = mask.view(np.uint8)
    for axis in (-2, -1):
        out = maximum_filter1d(out, 2 * k + 1, axis=axis, mode="constant")
    return out.view(np.bool_)


@dataclass(frozen=True)
class Blob:
    """A detected blob: centre (u, v) [px] and its core's pixel count."""

    u: float
    v: float
    pixels: int

    @property
    def uv(self) -> NDArray[np.float64]:
        return np.array([self.u, self.v])


class ColourDetector:
    """Labels a microscope frame and finds pins and the intersection in it.

    Args:
        erode_px: half-size of the erosion that removes vessel lines and keeps pin cores.
        meet_px: half-size of the dilation under which vessels count as meeting.
        min_pin_px: fewest core pixels that make a pin.
    """

    def __init__(self, erode_px: int = 2, meet_px: int = 5, min_pin_px: int = 3,
                 thresholds: ColourThresholds | None = None) -> None:
        if erode_px < 1 or meet_px < 1:
            raise ConfigError(f"detector erode_px {erode_px} and meet_px {meet_px} must be >= 1")
        self.erode_px, self.meet_px, self.min_pin_px = erode_px, meet_px, min_pin_px
        self.th = thresholds or ColourThresholds()
        self._stops: dict[tuple[int, int], Mask] = {}

    @classmethod
    def for_scale(cls, px_per_mm: float, pin_radius_mm: float = PIN_RADIUS_MM,
                  thresholds: ColourThresholds | None = None) -> ColourDetector:
        """A detector sized for an image scale: the erosion about 40 % of a pin's radius (at
        least 1 px; a vessel line 1-2 px wide never survives it), a pin's core at least 40 %
        of what survives of the whole disc, the vessels meeting within 0.5 mm."""
        r = pin_radius_mm * px_per_mm
        k = max(1, int(0.4 * r))
        return cls(k, max(1, round(0.5 * px_per_mm)),
                   max(3, int(0.4 * math.pi * max(r - k, 1.0) ** 2)), thresholds)

    def labels(self, image: Image) -> Labels:
        """(H, W) uint8: 0 background, k + 1 vessel colour COLOURS[k], TOOL the tools.

        The saturation and value tests run in integers on every pixel; the hue only on the
        vivid ones (the same thresholds as :func:`hsv` would give)."""
        if image.ndim != 3 or image.shape[2] < 3 or image.dtype != np.uint8:
            raise ConfigError(f"the microscope frame must be (H, W, 3) uint8 RGB; got "
                              f"{image.shape} {image.dtype}")
        th = self.th
        r, g, b = (image[..., k].astype(np.int16) for k in range(3))
        mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
        c100 = (mx - mn) * 100
        stop = self._stop(mx.shape)
        out = np.zeros(mx.shape, dtype=np.uint8)
        tool = np.where(mx < round(255 * th.tool_max_value),
                        c100 < round(100 * th.tool_max_saturation) * mx,
                        c100 < round(100 * th.white_max_saturation) * mx)
        out[tool & stop] = TOOL
        vivid = (c100 >= round(100 * th.min_saturation) * mx) & (
            mx >= round(255 * th.min_value)) & stop
        vs, us = np.nonzero(vivid)
        if len(us):
            h, _, _ = hsv(image[vs, us][None, :, :3])
            for k, (lo, hi) in enumerate(th.hue_deg):
                inside = (h[0] >= lo) | (h[0] < hi) if lo > hi else (h[0] >= lo) & (h[0] < hi)
                out[vs[inside], us[inside]] = k + 1
        return out

    def _stop(self, shape: tuple[int, ...]) -> Mask:
        key = (int(shape[0]), int(shape[1]))
        if key not in self._stops:
            self._stops[key] = field_stop(*key)
        return self._stops[key]

    def pin(self, labels: Labels, colour: str) -> Blob | None:
        """The pin of ``colour``: the centroid of its mask's eroded core, or None."""
        box = _bbox(labels == COLOURS.index(colour) + 1, 1)
        if box is None:
            return None
        (v0, u0), mask = box
        vs, us = np.nonzero(erode(mask, self.erode_px))
        if len(us) < self.min_pin_px:
            return None
        return Blob(float(us.mean()) + u0 + 0.5, float(vs.mean()) + v0 + 0.5, int(len(us)))

    def intersection(self, labels: Labels, near: NDArray[np.float64] | None = None,
                     window_px: int = 24) -> Blob | None:
        """Where three or four vessel colours meet (the tool standing in for a hidden one):
        the centroid of the best-scored pixels, or None. ``near``: search only within
        ``window_px`` of this image point (the last estimate; the eye turns slowly)."""
        v0 = u0 = 0
        if near is not None and np.all(np.isfinite(near)):
            h, w = labels.shape
            u0, v0 = (max(0, min(int(near[i]) - window_px, n - 1)) for i, n in ((0, w), (1, h)))
            labels = labels[v0:v0 + 2 * window_px + 1, u0:u0 + 2 * window_px + 1]
        classes = labels[None] == np.arange(1, TOOL + 1, dtype=np.uint8)[:, None, None]
        present = dilate(classes, self.meet_px)
        colours = present[:-1].sum(axis=0)
        if colours.max(initial=0) >= len(COLOURS):  # all four seen meeting: the tool not needed
            score = colours
        else:
            score = np.minimum(colours + present[-1], len(COLOURS))
            score[colours < 3] = 0
        best = int(score.max()) if score.size else 0
        if best < 3:
            return None
        vs, us = np.nonzero(score == best)
        return Blob(float(us.mean()) + u0 + 0.5, float(vs.mean()) + v0 + 0.5, int(len(us)))


def _bbox(mask: Mask, pad: int) -> tuple[tuple[int, int], Mask] | None:
    """``mask`` cropped to its pixels' bounding box grown by ``pad``: ((row0, col0), crop)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return None
    r0, c0 = max(0, int(rows[0]) - pad), max(0, int(cols[0]) - pad)
    return (r0, c0), mask[r0:int(rows[-1]) + pad + 1, c0:int(cols[-1]) + pad + 1]
