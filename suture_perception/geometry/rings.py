# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""``Rings``: a closed contour with its arc length and fast line crossings."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .polyline import arc_length, closed_length


@dataclass
class Crossing:
    t: float          # signed position along the line (px)
    point: np.ndarray  # (2,)
    ring: int          # which outline
    index: float       # fractional outline index


def _perp(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


# ``Rings.near_many``: up to this many centre x point tests by brute force rather than by runs of
# ``_RUN`` consecutive outline points sharing a bounding box
_BRUTE_FORCE_PAIRS = 100_000


_RUN = 32


class Rings(list):
    """The thread's closed outlines (``[0]`` = the main outline P^S, then loop holes) with the
    points near a given one (``near``, ``near_many``), so a line's crossings are looked for only
    near the line's piece of interest instead of along the whole outline."""

    def __init__(self, rings):
        super().__init__(np.asarray(r, dtype=np.float64) for r in rings)
        self.points = np.vstack(self)
        self.x, self.y = np.ascontiguousarray(self.points.T)  # contiguous columns: faster scans
        self.ring = np.concatenate([np.full(len(r), i) for i, r in enumerate(self)])
        self.local = np.concatenate([np.arange(len(r)) for r in self])
        starts = np.cumsum([0] + [len(r) for r in self])[:-1]
        nxt = np.arange(len(self.points)) + 1
        ends = starts + np.array([len(r) for r in self]) - 1
        nxt[ends] = starts  # closed: the last point links back to the first
        self.next = nxt
        # outline elements spanning ~2 px of arc: the chord of the local tangent (Alg. 4 "tangent")
        main = self[0]
        # per-outline data reused by every Algorithm 3 call on this outline (IPdIC Update 2 calls
        # it many times): cumulative arc length of the main outline and its closed length
        self.arc = arc_length(main)
        self.closed_length = closed_length(main, self.arc)
        self.tangent_step = max(int(round(len(main) / max(float(self.arc[-1]), 1.0) * 2.0)), 1)

    @cached_property
    def runs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bounding boxes ``x_min, x_max, y_min, y_max`` of the runs of ``_RUN`` consecutive outline
        points (the last run may be shorter), built on first use."""
        starts = np.arange(0, len(self.points), _RUN)
        return tuple(f.reduceat(v, starts) for v in (self.x, self.y) for f in (np.minimum, np.maximum))

    def near(self, centre: np.ndarray, radius: float, among: np.ndarray | None = None) -> np.ndarray:
        """Indices (ascending) of the outline points within ``radius`` of one ``centre``.

        A single query scans the points: cheaper than building an index for the few queries
        of Algorithms 3 and 4 at one point, and even than one k-d tree query of a large RoI.
        The test is scipy's k-d tree's (squared distance, x then y, against ``radius**2``).
        ``among`` (ascending indices, a superset of the answer) restricts the scan to them.
        """
        x, y = (self.x, self.y) if among is None else (self.x[among], self.y[among])
        dx, dy = x - centre[0], y - centre[1]
        hit = np.flatnonzero(dx * dx + dy * dy <= radius * radius)
        return hit if among is None else among[hit]

    def near_many(self, centres: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """``near`` for each of ``centres`` (M, 2): the indices concatenated and the count per centre.

        Every centre is tested with ``near``'s test: when the centres lie close together (the
        centreline fit round one outline point), against the points near all of them; else
        against the points of the runs (``runs``) whose box comes within ``radius`` of it.
        Consecutive outline points lie close together, so a disc meets few runs, and taken in
        order the runs give each centre's points ascending. The box test drops no point within
        ``radius``: per axis, a point's rounded distance from the centre is at least its box's.
        """
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        if len(c) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        mid = 0.5 * (c.min(axis=0) + c.max(axis=0))
        spread = float(np.hypot(*(c.max(axis=0) - mid)))
        crop = self.near(mid, radius + spread + 1.0)  # a point within radius of a centre is in it
        if len(c) * len(crop) <= _BRUTE_FORCE_PAIRS:
            q = self.points[crop]
            dx, dy = q[None, :, 0] - c[:, None, 0], q[None, :, 1] - c[:, None, 1]
            row, col = np.nonzero(dx * dx + dy * dy <= radius * radius)
            return crop[col], np.bincount(row, minlength=len(c))
        cx, cy = np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1])
        x0, x1, y0, y1 = self.runs
        gx = np.maximum(np.maximum(x0 - cx[:, None], cx[:, None] - x1), 0.0)  # box to centre, per axis
        gy = np.maximum(np.maximum(y0 - cy[:, None], cy[:, None] - y1), 0.0)
        row, run = np.nonzero(gx * gx + gy * gy <= radius * radius)
        size = np.minimum(_RUN, len(self.points) - run * _RUN)  # the runs' point indices, in order
        last = np.cumsum(size)
        idx = np.arange(int(last[-1]) if len(last) else 0) + np.repeat(run * _RUN - (last - size), size)
        row = np.repeat(row, size)
        dx, dy = self.x[idx] - cx[row], self.y[idx] - cy[row]
        keep = np.flatnonzero(dx * dx + dy * dy <= radius * radius)
        return idx[keep], np.bincount(row[keep], minlength=len(c))

    @cached_property
    def segments(self) -> np.ndarray:
        """(4, N) end points of every outline segment (point ``i`` to ``next[i]``), rows
        ``x_a, x_b, y_a, y_b`` (the tracer's layout, ``_Sections``)."""
        return np.stack([self.x, self.x[self.next], self.y, self.y[self.next]])

    @cached_property
    def longest_segment(self) -> float:
        """Length of the longest outline segment (px)."""
        sg = self.segments
        return float(np.hypot(sg[1] - sg[0], sg[3] - sg[2]).max())


def _segment_crossings(ha: np.ndarray, hb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outline segments crossing a line, from the signed distances ``ha``, ``hb`` of their start and
    end points from it: the indices of those whose ends lie on opposite sides (or whose start lies
    on it), and for each the fraction of the way from start to end where it meets the line."""
    hit = ((ha == 0) | (ha * hb < 0)).nonzero()[0]
    ha, hb = ha[hit], hb[hit]
    return hit, np.where(ha == 0, 0.0, ha / np.where(ha == hb, 1.0, ha - hb))


def line_crossings(rings: Rings, p: np.ndarray, d: np.ndarray, t_lo: float, t_hi: float,
                   among: np.ndarray | None = None) -> list[Crossing]:
    """Crossings of the segment ``p + t d`` (unit ``d``, ``t_lo <= t <= t_hi``) with the closed outlines
    (the outline segments starting near it; ``among`` as in ``Rings.near``)."""
    idx = rings.near(p + 0.5 * (t_lo + t_hi) * d, 0.5 * (t_hi - t_lo) + 2.0, among)
    if len(idx) == 0:
        return []
    nxt = rings.next[idx]
    ha = d[0] * (rings.y[idx] - p[1]) - d[1] * (rings.x[idx] - p[0])
    hb = d[0] * (rings.y[nxt] - p[1]) - d[1] * (rings.x[nxt] - p[0])
    hit, f = _segment_crossings(ha, hb)
    if not len(hit):
        return []
    idx = idx[hit]
    a, b = rings.points[idx], rings.points[rings.next[idx]]
    x = a + f[:, None] * (b - a)
    t = (x - p) @ d
    keep = (t >= t_lo) & (t <= t_hi)
    return [Crossing(float(t[k]), x[k], int(rings.ring[idx[k]]), float(rings.local[idx[k]] + f[k]))
            for k in np.flatnonzero(keep)]


def _other_crossing(rings, p, d, exclude_t: float, max_gap: float, min_gap: float,
                    among: np.ndarray | None = None) -> Crossing | None:
    """Crossing nearest to ``exclude_t`` along the line, at least ``min_gap`` and at most ``max_gap`` from it."""
    best = None
    for c in line_crossings(rings, p, d, exclude_t - max_gap, exclude_t + max_gap, among):
        gap = abs(c.t - exclude_t)
        if min_gap <= gap <= max_gap and (best is None or gap < abs(best.t - exclude_t)):
            best = c
    return best
