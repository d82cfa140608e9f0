"""A vessel's trunk in the image: the shortest path through its pixels from the intersection to
its pin (or, with the pin out of view, to its farthest visible point where it leaves the view or
goes under a tool), its side branch left out.

The path runs over a pixel graph: the vessel's pixels and the tools' (the tool occludes the
vessel, so it is passable, at :data:`TOOL_COST` per pixel of length), each joined to its
8 neighbours. Distances are Dijkstra's (scipy.sparse.csgraph). The trunk is every vessel pixel
whose distance from the intersection plus its distance to the end is within
:data:`TRUNK_SLACK_PX` of the shortest path's length: a side branch is a dead end, never on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from sherlearn.perception.colour import dilate

Array = NDArray[np.float64]
TOOL_COST = 1.5
"""Path length per pixel through the tool, relative to a vessel pixel's: occluded stretches pass,
shortcuts across the tool do not pay."""
TRUNK_SLACK_PX = 2.5
TOOL_REACH_PX = 4
"""Tool pixels this close (box distance) to the vessel's join the graph: the shaft is ~5 px
wide at 128 px, so its pixels from both sides of a stretch it crosses meet."""
END_DIRECTION_PX = 8.0
"""The trunk's direction at its end: from its point this far back along it."""
BORDER_PX = 3.0
"""A vessel pixel this close to the field stop's edge runs out of the view."""
_OFFSETS = ((0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class Trunk:
    """The trunk's pixels (u, v) [px] ordered by their path distance ``s`` from the
    intersection [px]; ``to_pin``: the end is the pin (True) or the farthest visible point,
    ``occluded``: that point is where the vessel goes under a tool."""

    uv: Array  # (n, 2)
    s: Array  # (n,)
    to_pin: bool
    occluded: bool = False  # the end is not the pin and runs under a tool

    @property
    def end(self) -> Array:
        return np.asarray(self.uv[-1])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def direction(self) -> Array:
        """Unit direction of the trunk at its end (zero on a trunk too short to tell)."""
        d = self.end - self.at(self.length - END_DIRECTION_PX)
        n = float(np.hypot(*d))
        return d / n if n > 1.0 else np.zeros(2)

    def locate(self, p: Array) -> float:
        """Path distance of the trunk pixel nearest ``p`` [px]."""
        d2 = ((self.uv - p) ** 2).sum(axis=1)
        return float(self.s[int(np.argmin(d2))])

    def at(self, s: float) -> Array:
        """The trunk's point at path distance ``s`` (clamped to the trunk): the mean of its
        pixels within 1 px of that distance (a path through the tool is several px wide)."""
        s = min(max(s, float(self.s[0])), float(self.s[-1]))
        lo, hi = np.searchsorted(self.s, [s - 1.0, s + 1.0])
        if hi <= lo:
            return np.asarray(self.uv[min(int(lo), len(self.s) - 1)])
        return np.asarray(self.uv[lo:hi].mean(axis=0))


class PixelGraph:
    """The vessel pixels of one frame and the tool pixels within :data:`TOOL_REACH_PX` of
    them (where the tool crosses the vessel), as a weighted graph."""

    def __init__(self, vessel: NDArray[np.bool_], tool: NDArray[np.bool_]) -> None:
        self.shape = vessel.shape
        h, w = vessel.shape
        passable = vessel.copy()
        box = _box_of(vessel, TOOL_REACH_PX)
        if box is not None:
            passable[box] |= tool[box] & dilate(vessel[box], TOOL_REACH_PX)
        flat = np.flatnonzero(passable)
        n = self.n = len(flat)
        vs, us = np.divmod(flat, w)
        self.uv = np.stack([us + 0.5, vs + 0.5], axis=1).astype(float)
        self.is_vessel = vessel.reshape(-1)[flat]
        cost = np.where(self.is_vessel, 1.0, TOOL_COST)
        idx = np.full(h * w, -1, dtype=np.int64)
        idx[flat] = np.arange(n)
        rows, cols, wts = [], [], []
        for dy, dx in _OFFSETS:
            ok = (vs + dy < h) & (us + dx >= 0) & (us + dx < w)
            a = np.flatnonzero(ok)
            b = idx[flat[a] + dy * w + dx]
            a, b = a[b >= 0], b[b >= 0]
            rows.append(a)
            cols.append(b)
            wts.append(0.5 * (cost[a] + cost[b]) * float(np.hypot(dy, dx)))
        ra, cb = np.concatenate(rows), np.concatenate(cols)
        self.matrix = csr_matrix((np.concatenate(wts), (ra, cb)), shape=(n, n))
        mixed = self.is_vessel[ra] != self.is_vessel[cb]
        self.at_tool = np.zeros(n, dtype=bool)  # vessel pixels next to a tool pixel
        self.at_tool[ra[mixed]] = True
        self.at_tool[cb[mixed]] = True
        self.at_tool &= self.is_vessel

    def nearest(self, p: Array, vessel_only: bool = False) -> int:
        """The node nearest the image point ``p`` (-1 on an empty graph)."""
        d2 = ((self.uv - p) ** 2).sum(axis=1)
        if vessel_only:
            d2 = np.where(self.is_vessel, d2, np.inf)
        return int(np.argmin(d2)) if self.n and np.isfinite(d2.min()) else -1

    def distances(self, sources: list[int]) -> Array:
        """(len(sources), n) path lengths from each source [px] (inf where unreachable)."""
        return np.atleast_2d(dijkstra(self.matrix, directed=False, indices=sources))

    def border(self, radius_px: float) -> NDArray[np.bool_]:
        """Nodes within BORDER_PX of the field stop's edge (a disc of ``radius_px``)."""
        h, w = self.shape
        r = np.hypot(self.uv[:, 0] - 0.5 * w, self.uv[:, 1] - 0.5 * h)
        return np.asarray(r >= radius_px - BORDER_PX)


def _box_of(mask: NDArray[np.bool_], pad: int) -> tuple[slice, slice] | None:
    """The slices of ``mask``'s bounding box grown by ``pad`` (None when empty)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return None
    return (slice(max(0, int(rows[0]) - pad), int(rows[-1]) + pad + 1),
            slice(max(0, int(cols[0]) - pad), int(cols[-1]) + pad + 1))


def trunk(graph: PixelGraph, start: Array, pin: Array | None) -> Trunk | None:
    """The trunk from the image point ``start`` (the intersection) to ``pin``, or, without a
    pin, to the farthest reachable vessel pixel at the view's edge (else the farthest one)."""
    src = graph.nearest(start)
    if src < 0:
        return None
    end = graph.nearest(pin, vessel_only=True) if pin is not None else -1
    if end >= 0:
        d = graph.distances([src, end])
        d_src, d_end = d[0], d[1]
    else:
        d_src = graph.distances([src])[0]
        reach = np.isfinite(d_src) & graph.is_vessel
        if not reach.any():
            return None
        edge = reach & (graph.border(0.5 * min(graph.shape)) | graph.at_tool)
        cand = edge if edge.any() else reach  # a free end inside the view is a side branch
        end = int(np.argmax(np.where(cand, d_src, -1.0)))
        d_end = graph.distances([end])[0]
    total = d_src[end]
    if not np.isfinite(total):
        return None
    on = d_src + d_end <= total + TRUNK_SLACK_PX  # the tool's pixels too: occluded stretches
    on[end] = True
    order = np.argsort(d_src[on], kind="stable")
    return Trunk(graph.uv[on][order], d_src[on][order], pin is not None,
                 pin is None and bool(graph.at_tool[end]))
