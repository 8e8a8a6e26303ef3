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

"""Key points of the thread in the left image (paper Sec. III-A, Algorithms 3 and 4, stop criteria).

* Algorithm 3, out-of-edge refinement (the grasp click): the contour point ``P_j`` nearest to the
  click inside the RoI (within ``keypoints.roi_size / 2`` of it) and more than ``2 eta_2`` of outline away from
  the tip (a thread bending back must not pull the grasp onto its own tip), the line through click
  and ``P_j``, the other
  crossing ``P_k`` of that line with the thread's outlines nearest to ``P_j``; result
  ``(P_j + P_k) / 2``. ``P_j`` and ``P_k`` give the contour indices ``I_1``, ``I_2``.
  ``P_j`` is taken among the *feet* of the click (local minima of its distance along the
  outline): where the nearest allowed point merely borders the tip zone, the click aims at the
  tip's own end, and the grasp belongs elsewhere (e.g. the other end of a thread laid in a
  closed shape); ``GraspRefinement.foot`` is False when the click has no foot outside the zone.
* Algorithm 4, on-edge refinement: from a contour point ``P_i``, a line orthogonal to the
  direction from the last key point to ``P_i`` (``on_edge_direction = "paper"``) or to the local
  contour tangent (``"tangent"``, insensitive to the half-width offset of ``P_i``); its other
  crossing ``P_j`` with the outlines nearest to ``P_i``; result ``(P_i + P_j) / 2``.
  Crossings are found with subpixel interpolation on the outline polylines.
  A pair farther apart than ``max_width_ratio`` thread widths (a crossing, a junction with
  clutter) gives no key point.
* Grasp, made robust: Alg. 3 gives ``I_1``/``I_2``; the reported grasp is the foot of the click on
  a quadratic fitted to the Alg. 4 mid-points within ``eta_2`` of ``I_1`` (pairs of implausible
  width - a shadow or clutter bump on the outline - excluded), falling back to Alg. 3's mid-point.
* Planning: contour points every ``eta_2`` pixels of *arc length* from the contour tip (the paper's
  ``eta_2`` elements of a contour at original resolution; with upsampling the element count would
  change meaning, arc length does not). The walk goes round the outline in the direction that
  meets the grasp's crossings first; stop criterion ``|I_c - I_1| < eta_2`` or
  ``|I_c - I_2| < eta_2`` (in arc length). Key points: tip, refined points, grasp last.
* Self-intersecting thread (Fig. 14): when the thread's outline encloses another outline (the
  hole of a loop), the outline walk would skip the loop (the outer outline runs round it on one
  side only). The centreline is traced instead (``trace_centreline``) from the tip straight on
  through the crossing to the grasp: key points every ``eta_2`` of traced arc, in the thread's
  order; tracing on from the grasp to the thread's other end gives the second set,
  ``keypoints_extra`` (ordered from the grasp). When no trace reaches the grasp covering the
  loop, the walk continues past the grasp round the rest of the outline and the new points
  (not already represented) form the second set.
* ``profile_refine``: each key point is finally moved along the thread normal to the centroid of
  the black-hat darkness across the thread (subpixel; the binary mask is quantised).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import cv2
import numpy as np

from scipy.ndimage import minimum_filter1d
from scipy.spatial import cKDTree

from .binarize import well_composed
from .ccic import angle_change, arc_length, closed_length, contour_boxes, median, orientation
from .contour import three_layer_contour, trace_contours
from .errors import NotFoundError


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


@dataclass
class GraspRefinement:
    point: np.ndarray          # (2,) refined grasp
    i1: float                  # outline index of P_j (on the main outline, ring 0)
    i2: float | None           # outline index of P_k when it is on the main outline
    normal: np.ndarray         # unit direction of the refinement line
    # P_j is a foot of the click (a local minimum of its distance), not just the allowed outline
    # point nearest to a click aimed at the tip
    foot: bool = True
    # the outlines it was found on (reused by ``plan_keypoints``)
    rings: "Rings | None" = field(default=None, repr=False, compare=False)


def out_of_edge_refinement(click: np.ndarray, rings: list[np.ndarray], width: float, params) -> GraspRefinement:
    """Algorithm 3 for a point off the contour (the grasp click); ``rings[0]`` is the thread's outline.
    A click within ``ipdic.update_distance_px`` of ``P_j`` (on the edge) takes the outline normal
    at ``P_j`` as its line instead (Algorithm 4's).

    Distances to the click are computed only for the outline points in the RoI (``Rings.near``);
    the arc length comes precomputed with ``Rings``. The outline is scanned once, for the points
    within reach of both the RoI and the crossings of the line through the click and ``P_j`` (which
    lies in the RoI).
    """
    kp = params.keypoints
    if not isinstance(rings, Rings):
        rings = Rings(rings)
    main = rings[0]
    n = len(main)
    half = kp.roi_size / 2.0
    max_gap = kp.max_width_ratio * width
    # line_crossings' disc (radius max_gap + 2 round a point within ``half`` of the click) lies in it
    reach = rings.near(click, half + max_gap + 3.0)
    # the RoI: the exact test on these candidates
    near = reach[reach < n]
    dx, dy = main[near, 0] - click[0], main[near, 1] - click[1]
    dist_near = np.sqrt(dx * dx + dy * dy)
    near, dist_near = near[dist_near <= half], dist_near[dist_near <= half]
    # the outline starts at the thread's tip: the grasp is not within 2 eta_2 of arc of it
    s, total = rings.arc, rings.closed_length
    sn = s[near]
    allowed = np.minimum(sn, total - sn) > 2.0 * kp.eta_2
    in_roi, dist = near[allowed], dist_near[allowed]
    if not len(in_roi):
        raise NotFoundError("the thread does not pass through the RoI of the grasp click")
    # P_j is a foot of the click on the outline: a local minimum of the click distance along the
    # closed outline (about 5 px of arc either side), not a point where the allowed stretch of
    # outline is merely cut off by the tip zone or the RoI border
    half_win = max(int(round(5.0 * n / max(total, 1.0))), 1)
    # the nearest allowed point, the answer when it is a foot (outline points outside the RoI are
    # farther from the click than it: their distance cannot break the minimum)
    j = int(in_roi[np.argmin(dist)])
    win = main[(j + np.arange(-half_win, half_win + 1)) % n] - click
    is_foot = bool(dist.min() <= np.sqrt(win[:, 0] * win[:, 0] + win[:, 1] * win[:, 1]).min())
    if not is_foot:  # the nearest foot elsewhere in the RoI, if any
        # points outside the RoI never decide a local minimum: their distance is left infinite
        dist_all = np.full(n, np.inf)
        dist_all[near] = dist_near
        foot = dist <= minimum_filter1d(dist_all, 2 * half_win + 1, mode="wrap")[in_roi]
        if foot.any():
            is_foot = True
            j = int(in_roi[np.flatnonzero(foot)[np.argmin(dist[foot])]])
    pj = main[j]
    v = pj - click
    if np.linalg.norm(v) <= params.ipdic.update_distance_px:
        # a click on the edge (the paper's 1 px, as in Update 2): the direction to P_j is noise
        # there, so the line is Algorithm 4's, along the outline normal at P_j
        v = _perp(main[(j + rings.tangent_step) % n] - main[j - rings.tangent_step])
    d = v / np.linalg.norm(v)
    t_j = float(np.dot(pj - click, d))
    pk = _other_crossing(rings, click, d, t_j, max_gap, 0.5 * min(width, 2.0), reach)
    if pk is None:
        raise NotFoundError("no opposite thread edge found at the grasp click")
    i2 = pk.index if pk.ring == 0 else None
    return GraspRefinement(0.5 * (pj + pk.point), float(j), i2, d, is_foot, rings)


def on_edge_refinement(rings: list[np.ndarray], index: int, last_keypoint: np.ndarray, width: float,
                       params, tangent: bool = False) -> tuple[np.ndarray, np.ndarray, Crossing] | None:
    """Algorithm 4 at outline point ``rings[0][index]``; returns (point, unit normal, opposite crossing).

    ``tangent`` forces the local-tangent line whatever ``keypoints.on_edge_direction`` says.
    """
    kp = params.keypoints
    main = rings[0]
    pi = main[index]
    if kp.on_edge_direction == "paper" and not tangent:
        along = pi - last_keypoint
    else:
        step = rings.tangent_step if isinstance(rings, Rings) else 2
        along = main[(index + step) % len(main)] - main[index - step]
    if np.linalg.norm(along) < 1e-9:
        return None
    n = _perp(along / np.linalg.norm(along))
    pj = _other_crossing(rings, pi, n, 0.0, kp.max_width_ratio * width, 0.5 * min(width, 2.0))
    if pj is None:
        return None
    return 0.5 * (pi + pj.point), n, pj


def on_edge_batch(rings: Rings, indices: np.ndarray, width: float, params
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Algorithm 4 ("tangent" line) at many outline points at once.

    Returns mid-points (M, 2), unit normals (M, 2), pair distances (M,) and a validity mask (M,)
    (False where no opposite crossing lies within ``max_width_ratio`` widths).
    """
    kp = params.keypoints
    main = rings[0]
    n = len(main)
    idx = np.asarray(indices, dtype=np.int64) % n
    m = len(idx)
    p = main[idx]
    along = main[(idx + rings.tangent_step) % n] - main[idx - rings.tangent_step]
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
    nrm = np.stack([-along[:, 1], along[:, 0]], 1)
    max_gap, min_gap = kp.max_width_ratio * width, 0.5 * min(width, 2.0)
    mids, gaps, ok = p.copy(), np.zeros(m), np.zeros(m, bool)
    if m == 0:
        return mids, nrm, gaps, ok
    seg, lens = rings.near_many(p, max_gap + 2.0)
    if lens.sum() == 0:
        return mids, nrm, gaps, ok
    line = np.repeat(np.arange(m), lens)
    ends = rings.segments.take(seg, 1)  # rows x_a, x_b, y_a, y_b
    # every candidate segment against its line: gathers of 1-D columns (several times faster
    # than of (M, 2) rows); a crossing point only for the crossing segments
    px, py, nx, ny = (np.ascontiguousarray(v)[line] for v in (p[:, 0], p[:, 1], nrm[:, 0], nrm[:, 1]))
    ha = nx * (ends[2] - py) - ny * (ends[0] - px)
    hb = nx * (ends[3] - py) - ny * (ends[1] - px)
    hit, f = _segment_crossings(ha, hb)
    line = line[hit]
    pl, dl = p[line], nrm[line]
    a, b = ends[0:4:2, hit].T, ends[1:4:2, hit].T
    x = a + f[:, None] * (b - a)
    t = np.abs(np.einsum("ij,ij->i", x - pl, dl))
    good = (t >= min_gap) & (t <= max_gap)
    if not good.any():
        return mids, nrm, gaps, ok
    line, t, x = line[good], t[good], x[good]
    order = np.lexsort((t, line))
    first = order[np.concatenate([[True], np.diff(line[order]) != 0])]
    sel = line[first]
    ok[sel] = True
    gaps[sel] = t[first]
    mids[sel] = 0.5 * (p[sel] + x[first])
    return mids, nrm, gaps, ok


def profile_centres(points: np.ndarray, normals: np.ndarray, darkness: np.ndarray, origin: np.ndarray,
                    width: float, threshold: float) -> np.ndarray:
    """Move points along their normals to the darkness centroid across the thread (vectorised)."""
    if len(points) == 0:
        return points
    taus = np.linspace(-1.25 * width, 1.25 * width, 21)
    xy = points[:, None, :] + taus[None, :, None] * normals[:, None, :] - origin
    mx = xy[..., 0].astype(np.float32)
    my = xy[..., 1].astype(np.float32)
    prof = cv2.remap(darkness, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    w = np.maximum(prof - 0.5 * threshold, 0.0).astype(np.float64)
    # keep only the run of positive weight containing the current centre
    pos = w > 0
    mid = len(taus) // 2
    left = np.cumprod(pos[:, mid::-1], axis=1)[:, ::-1]
    right = np.cumprod(pos[:, mid:], axis=1)
    run = np.concatenate([left[:, :-1], right], axis=1).astype(bool)
    w = np.where(run, w, 0.0)
    tot = w.sum(axis=1)
    shift = np.where(tot > 0, (w * taus).sum(axis=1) / np.maximum(tot, 1e-12), 0.0)
    shift = np.clip(shift, -0.5 * width, 0.5 * width)
    return points + shift[:, None] * normals


def local_centreline_foot(click: np.ndarray, rings: list[np.ndarray], index: float, width: float,
                          params) -> tuple[np.ndarray, np.ndarray] | None:
    """Foot of ``click`` on the thread's centreline near outline index ``index`` (robust Alg. 3).

    Alg. 4 mid-points every 2 px of arc within ``eta_2`` of ``index`` whose pair distance is
    0.6-1.4 widths (so a bump of clutter or shadow on the outline does not count) are fitted by a
    quadratic along their principal axis, refitted twice without points off the fit; returns (foot
    point, unit normal there), or None when fewer than 5 mid-points are valid.
    """
    main = rings[0]
    s = rings.arc if isinstance(rings, Rings) else arc_length(main)
    total = s[-1]
    i0 = int(round(index)) % len(main)
    offsets = np.arange(-params.keypoints.eta_2, params.keypoints.eta_2 + 1, 2.0)
    targets = (s[i0] + offsets) % max(total, 1e-9)
    idx = np.minimum(np.searchsorted(s, targets), len(main) - 1)
    mids, _, gaps, ok = on_edge_batch(rings, idx, width, params)
    mids = mids[ok & (gaps >= 0.6 * width) & (gaps <= 1.4 * width)]
    if len(mids) < 5:
        return None
    for _ in range(3):  # refit without outliers (mid-points of a side branch, a clutter bump)
        centre = mids.mean(axis=0)
        _, _, vt = np.linalg.svd(mids - centre, full_matrices=False)
        ax, nx = vt[0], vt[1]
        t = (mids - centre) @ ax
        h = (mids - centre) @ nx
        coef = np.polyfit(t, h, 2 if np.ptp(t) > 2 * width else 1)
        res = np.abs(h - np.polyval(coef, t))
        good = res <= max(0.75, 3.0 * median(res))
        if good.all() or good.sum() < 5:
            break
        mids = mids[good]
    tt = np.linspace(t.min(), t.max(), 400)
    curve = centre + tt[:, None] * ax + np.polyval(coef, tt)[:, None] * nx
    j = int(np.argmin(np.linalg.norm(curve - click, axis=1)))
    slope = np.polyval(np.polyder(coef), tt[j])
    tangent = ax + slope * nx
    tangent /= np.linalg.norm(tangent)
    return curve[j], _perp(tangent)


def _walk(rings: Rings, indices: np.ndarray, last: np.ndarray, width: float, params
          ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Algorithm 4 at successive outline indices: (points, normals) of the valid refinements."""
    if params.keypoints.on_edge_direction == "tangent":
        mids, nrm, _, ok = on_edge_batch(rings, indices, width, params)
        return list(mids[ok]), list(nrm[ok])
    pts, normals = [], []
    for i in indices:  # the paper's line depends on the previous key point: sequential
        res = on_edge_refinement(rings, int(i), last, width, params)
        if res is not None:
            last = res[0]
            pts.append(res[0])
            normals.append(res[1])
    return pts, normals


@dataclass
class ThreadEnd:
    """An end cap of a mask outline: where a thread piece stops (its tip, its far end, or a gap)."""

    contour: int        # index of the outline in the list searched
    apex: np.ndarray    # (2,) the middle of the cap
    axis: np.ndarray    # (2,) unit, out of the end, from the midpoint of its two sides
    width: float        # distance of the two sides ``step`` px of arc from the apex
    sides: np.ndarray   # (2, 2) those two side points


def thread_ends(contour: np.ndarray, index: int, step: float, min_angle: float) -> list[ThreadEnd]:
    """End caps of a closed outline: convex turns (Eq. 5 over chords of ``step`` px of arc) of at
    least ``min_angle`` rad, each at the middle of its run of angles within 90 % of its peak, peaks
    more than ``step`` of arc apart."""
    pts = np.asarray(contour, float)
    n = len(pts)
    m = min(n // 2, int(np.ceil(2.0 * step)) + 2)
    if n < 8 or closed_length(pts) < 3.0 * step:
        return []
    ring = np.concatenate([pts[-m:], pts, pts[:m]])
    s = arc_length(ring)
    ang = np.nan_to_num(orientation(pts) * angle_change(ring, step, signed=True, s=s), nan=0.0)
    out: list[ThreadEnd] = []
    free = np.zeros(len(ring), bool)
    free[m:m + n] = True
    while free.any() and len(out) < _MAX_ENDS:
        best = int(np.argmax(np.where(free, ang, -1.0)))
        if ang[best] < min_angle:
            break
        run = np.flatnonzero(ang >= 0.9 * ang[best])
        split = np.flatnonzero(np.diff(run) > 1)
        lo = np.concatenate([[0], split + 1])
        k = int(np.searchsorted(run[lo], best, side="right")) - 1
        hi = split[k] if k < len(split) else len(run) - 1
        i = (run[lo[k]] + run[hi]) // 2
        free &= np.abs(s - s[best]) > step
        at = np.array([s[i] - step, s[i] + step])
        sides = np.stack([np.interp(at, s, ring[:, 0]), np.interp(at, s, ring[:, 1])], axis=1)
        axis = ring[i] - sides.mean(axis=0)
        norm = math.hypot(axis[0], axis[1])
        if norm > 1e-9:
            width = math.hypot(*(sides[0] - sides[1]))
            out.append(ThreadEnd(index, ring[i].copy(), axis / norm, width, sides))
    return out


_MAX_ENDS = 4  # ends looked for per outline (a thread piece has two; a clutter outline is no piece to follow)


def facing_ends(ends: list[ThreadEnd], max_widths: float, max_angle: float, max_ratio: float = 1.6
                ) -> list[tuple[ThreadEnd, ThreadEnd]]:
    """Pairs of ends of different outlines that continue each other across a gap: at most
    ``max_widths`` of their mean width apart, each one's axis within ``max_angle`` (rad) of the
    direction to the other, widths within ``max_ratio`` of each other. Nearest pairs first, each
    end in one pair at most."""
    if len(ends) < 2:
        return []
    P = np.array([e.apex for e in ends])
    A = np.array([e.axis for e in ends])
    W = np.array([max(e.width, 1.0) for e in ends])
    C = np.array([e.contour for e in ends])
    ij = cKDTree(P).query_pairs(max_widths * float(W.max()), output_type="ndarray")  # texture: many ends, few near
    if not len(ij):
        return []
    i, j = ij[:, 0], ij[:, 1]
    d = P[j] - P[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(dist, 1e-9)[:, None]
    wi, wj = W[i], W[j]
    cos = np.cos(max_angle)
    ok = (C[i] != C[j]) & (dist <= max_widths * 0.5 * (wi + wj))
    ok &= np.maximum(wi, wj) <= max_ratio * np.minimum(wi, wj)
    ok &= (np.einsum("ij,ij->i", u, A[i]) >= cos) & (np.einsum("ij,ij->i", -u, A[j]) >= cos)
    pairs, used = [], set()
    for k in np.flatnonzero(ok)[np.argsort(dist[ok], kind="stable")]:
        if i[k] not in used and j[k] not in used:
            pairs.append((ends[i[k]], ends[j[k]]))
            used.update((int(i[k]), int(j[k])))
    return pairs


def bridge_gaps(band, contours: list[np.ndarray], params, gaps: list | None = None
                ) -> tuple[object, list[np.ndarray]]:
    """Follow the thread across short gaps of its mask (a specular glint, a light fibre across it,
    a short occlusion): end caps of different outlines of the band (spanning at least ``2 ccic.eta_1``) that
    face each other within
    ``keypoints.bridge_widths`` of their width (``facing_ends``) are joined in the mask by the convex
    hull of their apexes and side points, and the outlines traced again. Returns ``(band, contours)``,
    the same objects when there is nothing to bridge. ``gaps``: a list that receives each bridged
    gap as ``(apex, apex)`` (2, 2) in original pixels (no image measurement inside)."""
    kp = params.keypoints
    if kp.bridge_widths <= 0 or len(contours) < 2:
        return band, contours
    step = float(params.ccic.eta_1)
    box = contour_boxes(contours)
    long = np.flatnonzero(np.max(box[:, 2:] - box[:, :2], axis=1) >= 2.0 * step)  # clutter specks: no piece to follow
    ends = [e for i in long for e in thread_ends(contours[i], int(i), step, np.radians(kp.bridge_end_angle))]
    pairs = facing_ends(ends, kp.bridge_widths, np.radians(kp.bridge_angle))
    if not pairs:
        return band, contours
    mask = band.mask.copy()
    origin = np.array([band.x0, band.y0], float)
    for a, b in pairs:
        pts = np.vstack([a.sides, a.apex, b.sides, b.apex])
        px = np.round(((pts - origin + 0.5) * band.scale - 0.5) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, cv2.convexHull(px), 1, cv2.LINE_8, 4)
        if gaps is not None:
            gaps.append(np.vstack([a.apex, b.apex]))
    well_composed(mask)
    band = replace(band, mask=mask)
    thin = three_layer_contour(mask, params.contour.max_iterations)
    return band, [band.to_original(c) for c in trace_contours(thin)]


BRIDGE_WIDTHS = 14.0  # longest stretch (thread widths) the tracer crosses without a single-thread section


class _Sections:
    """Cross-sections for the tracer: the outline segments near the trace head (those starting in
    a disc round it), fetched again only when the head has moved so far that a segment crossing a
    section within ``reach`` of it could lie outside the fetched disc (its start point farther
    than the reach plus the longest outline segment from the head). A new disc is centred ahead
    of the head along its heading, within that bound: the head stays inside it for longer.

    A section costs a fixed handful of array operations: one matrix product gives the signed
    distances of all fetched segment ends from the section line, and the segments whose ends it
    puts on both sides of the line (within ``slack``, far above the product's rounding error)
    are the candidates. Only for these are the distances computed again, term by term in Python
    floats (``n0 y - n1 x - c``), and these decide which of them cross and where."""

    def __init__(self, rings: Rings, radius: float):
        self.rings, self.radius = rings, float(radius)
        self.centre = (math.inf, math.inf)
        self.margin = self.radius - rings.longest_segment - 2.0
        self.line = np.empty(3)  # (n0, -n1, -c) of the current section line n0 y - n1 x - c = 0
        # for a crossing (exact distances of opposite signs, or zero) the product's distances,
        # each within 1e-6 px of the exact one and none beyond two radii and a segment (the head
        # lies in the disc), multiply to at most this
        self.slack = 1e-6 * (2.0 * self.radius + rings.longest_segment + 1.0)

    def _fetch(self, cx: float, cy: float) -> None:
        self.centre = (cx, cy)
        ends = self.rings.segments
        d = ends[0] - cx  # squared distances of all segment starts (cheaper here than a tree query)
        d *= d
        e = ends[2] - cy
        e *= e
        d += e
        idx = (d <= self.radius * self.radius).nonzero()[0]
        m = len(idx)
        self.ends = ends.take(idx, 1)  # rows x_a, x_b, y_a, y_b
        # columns: the ends a then b as (y, x, 1), for the product with ``line``
        self.coords = np.ones((3, 2 * m))
        self.coords[0] = self.ends[2:4].reshape(-1)
        self.coords[1] = self.ends[0:2].reshape(-1)
        self.h = np.empty(2 * m)
        self.ha, self.hb = self.h[:m], self.h[m:]
        self.prod, self.hit = np.empty(m), np.empty(m, bool)

    def __call__(self, qx: float, qy: float, n0: float, n1: float, reach: float
                 ) -> tuple[float | None, float | None]:
        """Signed positions of the outline crossings of the line ``q + t n`` nearest to ``q`` on
        either side within ``reach`` (None for a side without one; ``line_crossings`` reduced
        to what the tracer needs)."""
        allowed = self.margin - reach  # farthest the head may be from the disc's centre
        if math.hypot(qx - self.centre[0], qy - self.centre[1]) > allowed:
            lead = 0.8 * max(allowed, 0.0)  # the new centre, ahead along the heading (n1, -n0)
            self._fetch(qx + lead * n1, qy - lead * n0)
        c = n0 * qy - n1 * qx
        line = self.line
        line[0], line[1], line[2] = n0, -n1, -c
        np.dot(line, self.coords, self.h)
        np.less_equal(np.multiply(self.ha, self.hb, self.prod), self.slack, self.hit)
        lo, hi = -reach, reach
        neg, pos = None, None
        # the candidates in Python floats: signed distances n0 y - n1 x - c, a crossing where
        # their product is not positive, then its position along the line
        for ax, bx, ay, by in self.ends.take(self.hit.nonzero()[0], 1).T.tolist():
            fa = ay * n0 - ax * n1 - c
            fb = by * n0 - bx * n1 - c
            if fa * fb > 0:
                continue
            f = 0.0 if fa == fb else fa / (fa - fb)
            x = ax + f * (bx - ax) - qx
            y = ay + f * (by - ay) - qy
            t = x * n0 + y * n1
            if lo <= t < 0 and (neg is None or t > neg):
                neg = t
            elif 0 < t <= hi and (pos is None or t < pos):
                pos = t
        return neg, pos


class _PastCentres:
    """The tracer's centres older than its recent steps, in a uniform grid of ``cell`` px: the
    loop test (does a new centre come within ``r`` of a stretch traced before?) looks at the few
    centres in the cells around it instead of measuring the distance to every earlier centre.

    Between two loop tests the tracer steps back at most two centres (fewer than its recent
    steps), so it never rewrites a centre while it is held."""

    def __init__(self, pts: list, cell: float):
        self.pts, self.cell = pts, float(cell)  # the tracer's list of centres (read, not copied)
        self.grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
        self.keys: list[tuple[int, int]] = []  # cell of each held centre, in order

    def hold(self, n: int) -> None:
        """Hold exactly the centres ``0 .. n - 1`` (the tracer may step back and overwrite later ones)."""
        grid, keys, g = self.grid, self.keys, self.cell
        while len(keys) > n:
            grid[keys.pop()].pop()  # a cell's centres are appended in order: its last is the latest
        while len(keys) < n:
            x, y = self.pts[len(keys)]
            key = (math.floor(x / g), math.floor(y / g))
            grid.setdefault(key, []).append((x, y))
            keys.append(key)

    def clear_of(self, cx: float, cy: float, r: float) -> bool:
        """No held centre within ``r`` of ``(cx, cy)`` (squared distances compared with ``r * r``)."""
        g, rr, m = self.cell, r * r, r * (1.0 + 1e-9) + 1e-9  # cells reaching a hair beyond r
        get = self.grid.get
        for i in range(math.floor((cx - m) / g), math.floor((cx + m) / g) + 1):
            for j in range(math.floor((cy - m) / g), math.floor((cy + m) / g) + 1):
                for x, y in get((i, j), ()):
                    x -= cx
                    y -= cy
                    if x * x + y * y <= rr:
                        return False
        return True


def trace_centreline(rings: Rings, start: np.ndarray, direction: np.ndarray, width: float,
                     stop: np.ndarray | None = None, max_length: float = 1e5, one_sided: bool = True,
                     curved: bool = True, step_widths: float = 1.0, bridge_turn: float = 0.5
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Follow the thread's centreline from ``start`` along ``direction`` through self-crossings.

    Every step of ``step_widths`` widths predicts the next centre with the recent curvature
    (``curved``; else straight), then centres it on the cross-section orthogonal to the heading:
    the outline crossings nearest to the prediction on either side (an Alg. 4 pair). A pair
    0.6-1.4 running widths apart and centred within 0.4 width is a single thread: position,
    heading, curvature and width follow it. With ``one_sided``, a section with only one edge at
    its expected half-width offset (the other replaced by a crossing strand's rim) keeps the
    heading and shifts by at most 0.2 width. A centre on a stretch traced before (the loop's
    first pass) does not count. Otherwise the prediction is retried straight, then the step is
    bridged (turning by ``bridge_turn`` times the recent turn per step), starting two steps back
    (their sections may already lean towards the other strand; only when both are centres on
    the thread, not right after a bridge) along the chord of the four steps before, for at most
    ``BRIDGE_WIDTHS`` widths (a shallow crossing with a wider, lifted strand is that long), so
    the trace goes straight on through a crossing; beyond that the thread has ended and the
    bridged tail is dropped. While bridging, a section meeting a single edge within a width of
    the prediction (the bridge drifted off beside a curving thread) is taken again half a width
    beyond that edge; the first single-thread section after a bridge moves the centre onto the
    thread but keeps the bridge's heading and turn (that offset is the bridge's drift, not the
    thread's direction); unless the next step finds the thread too, it was the other strand's
    rims and the bridge goes on from before it. With ``stop`` the trace ends where it passes
    within 1.5 widths of it. Returns (points (N, 2), unit headings (N, 2), reached ``stop``).
    """
    step = max(step_widths * float(width), 2.5 * step_widths)
    blind_max = max(int(np.ceil(BRIDGE_WIDTHS * width / step)), 3)
    recent = blind_max + 4  # steps behind the head that may lie within a width of it
    px, py = (float(v) for v in start)
    gx, gy = (float(v) for v in stop) if stop is not None else (0.0, 0.0)  # Python floats: cheaper per step
    dx, dy = (float(v) for v in np.asarray(direction, float) / max(np.linalg.norm(direction), 1e-12))
    cap = int(max_length / (0.25 * step)) + 4  # a bound on the steps
    # per step: centre, heading, on the thread (not bridged), turn; Python lists, cheaper per item
    pts, heads, seen, turns = [None] * cap, [None] * cap, [False] * cap, [0.0] * cap
    pts[0], heads[0], seen[0], k = (px, py), (dx, dy), True, 1
    past = _PastCentres(pts, 2.0 * max(float(width), 1.0))
    w_run, turn, blind, length, reached, recaptured = float(width), 0.0, 0, 0.0, False, 0
    section = _Sections(rings, 10.0 * max(width, 2.5) + 4.0)
    while length < max_length and k < cap - 1:
        ok = False
        for tr in dict.fromkeys((turn, 0.0, 0.5 * turn)):  # curved on, else straight through
            c, sn = math.cos(tr), math.sin(tr)
            ex, ey = c * dx - sn * dy, sn * dx + c * dy
            qx, qy = px + step * ex, py + step * ey
            a, b = section(qx, qy, -ey, ex, 2.0 * w_run)
            centred = 1.6 if blind else 0.8  # after a bridge: its drift
            if blind and (a is None) != (b is None) and abs(a if b is None else b) <= w_run:
                # a bridge drifting off beside the thread: its one edge in reach is the near rim,
                # the thread lies half a width beyond it (a section there must find both rims)
                t = a - 0.5 * w_run if b is None else b + 0.5 * w_run
                qx, qy = qx - t * ey, qy + t * ex
                a, b = section(qx, qy, -ey, ex, 2.0 * w_run)
                centred = 0.8  # aimed at the centre: no drift to allow for
            tol = 0.25 * w_run + 0.6 + (0.5 * w_run if blind else 0.0)  # after a bridge: its drift
            ok_a = a is not None and abs(a + 0.5 * w_run) <= tol
            ok_b = b is not None and abs(b - 0.5 * w_run) <= tol
            both = (a is not None and b is not None and 0.6 * w_run <= b - a <= 1.4 * w_run
                    and abs(a + b) <= centred * w_run)  # centred within 0.4 (0.8) w
            # one edge where the other strand's outline replaced the second: centre from that edge
            ok = both or (one_sided and (ok_a or ok_b) and not blind)
            mid = 0.5 * (a + b) if both else (a + 0.5 * w_run if ok_a else (b - 0.5 * w_run if ok_b else 0.0))
            if ok and k > recent:  # not back onto a strand already traced (the loop)
                past.hold(k - recent)
                ok = past.clear_of(qx - mid * ey, qy + mid * ex, w_run)
            if ok:
                break
        if ok and not both:  # one edge only (a crossing's rim): hold the heading, shift at most 0.2 w
            mid = min(max(mid, -0.2 * w_run), 0.2 * w_run)
            cx, cy, nx, ny, recaptured = qx - mid * ey, qy + mid * ex, ex, ey, 0
        elif ok and blind:  # recaptured after a bridge: its lateral drift is corrected, the heading kept
            cx, cy, nx, ny = qx - mid * ey, qy + mid * ex, ex, ey
            w_run = 0.9 * w_run + 0.1 * (b - a)
            blind, recaptured = 0, blind
        elif ok:
            cx, cy = qx - mid * ey, qy + mid * ex
            nx, ny = cx - px, cy - py
            nn = max(math.hypot(nx, ny), 1e-12)
            nx, ny = nx / nn, ny / nn
            if not curved:
                turn = 0.0
            else:
                turn = 0.6 * turn + 0.4 * math.atan2(dx * ny - dy * nx, dx * nx + dy * ny)
            w_run, recaptured = 0.9 * w_run + 0.1 * (b - a), 0
        else:  # bridge half-way between the curved and the straight prediction
            if recaptured:  # the recapture just before is not confirmed: the bridge goes on from before it
                k -= 1
                length = max(length - step, 0.0)
                px, py = pts[k - 1]
                dx, dy = heads[k - 1]
                blind, recaptured = recaptured, 0
            elif blind == 0 and k > 3 and seen[k - 2]:  # entering a crossing: the last two centres may lean
                k -= 2
                length = max(length - 2.0 * step, 0.0)
                px, py = pts[k - 1]
                m = min(4, k - 1)
                hx, hy = pts[k - 1][0] - pts[k - 1 - m][0], pts[k - 1][1] - pts[k - 1 - m][1]
                hn = max(math.hypot(hx, hy), 1e-12)
                dx, dy, turn = hx / hn, hy / hn, turns[k - 1]
            c, sn = math.cos(bridge_turn * turn), math.sin(bridge_turn * turn)
            nx, ny = c * dx - sn * dy, sn * dx + c * dy
            cx, cy = px + step * nx, py + step * ny
            blind += 1
            if blind > blind_max:
                break
        length += math.hypot(cx - px, cy - py)
        if stop is not None:
            sx, sy = cx - px, cy - py
            f = min(max(((gx - px) * sx + (gy - py) * sy) / max(sx * sx + sy * sy, 1e-12), 0.0), 1.0)
            if math.hypot(px + f * sx - gx, py + f * sy - gy) < 1.5 * w_run:
                pts[k], heads[k], seen[k] = (gx, gy), (nx, ny), True
                k += 1
                reached = True
                break
        px, py, dx, dy = cx, cy, nx, ny
        pts[k], heads[k], seen[k], turns[k] = (px, py), (dx, dy), ok, turn
        k += 1
    last = k - 1
    while last > 0 and not seen[last]:  # the bridged run past the thread's end
        last -= 1
    return np.array(pts[:last + 1], dtype=float), np.array(heads[:last + 1], dtype=float), reached


def _resample(points: np.ndarray, heads: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` px of arc along a traced polyline (its first point excluded)."""
    s = arc_length(points)
    at = np.arange(spacing, s[-1] - 0.5 * spacing, spacing) if s[-1] > spacing else np.zeros(0)
    j = np.clip(np.searchsorted(s, at), 1, len(points) - 1)
    f = ((at - s[j - 1]) / np.maximum(s[j] - s[j - 1], 1e-12))[:, None]
    pts = points[j - 1] + f * (points[j] - points[j - 1])
    h = heads[j]
    nrm = np.stack([-h[:, 1], h[:, 0]], 1) if len(h) else np.zeros((0, 2))
    return pts, nrm


def _within(tree: cKDTree, pts: np.ndarray, r: float, stride: int = 4) -> np.ndarray:
    """``np.isfinite(tree.query(pts, distance_upper_bound=r)[0])``, the points of ``pts`` closer
    than ``r`` to the tree's, for outline points (neighbours in ``pts`` lie close together) with
    about one query in ``stride``: by the triangle inequality a point is within ``r`` when the
    sample before it is closer than ``r`` by more than their distance, beyond ``r`` when farther
    by more; only the points in between (margins far above the rounding) are queried as before,
    so the mask is the same."""
    if len(pts) == 0:
        return np.zeros(0, bool)
    sample = np.arange(len(pts)) // stride * stride
    gap = np.linalg.norm(pts - pts[sample], axis=1)
    dist = tree.query(pts[::stride], distance_upper_bound=r + float(gap.max()) + 1.0)[0][sample // stride]
    margin = 1e-9 * (r + 1.0)
    near = dist + gap < r - margin
    unsure = np.flatnonzero(~near & (dist - gap <= r + margin))
    if len(unsure):
        near[unsure] = np.isfinite(tree.query(pts[unsure], distance_upper_bound=r)[0])
    return near


def _traced_sets(rings: Rings, tip: np.ndarray, into: np.ndarray, grasp: np.ndarray, width: float, eta: float,
                 max_length: float, min_length: float):
    """(points, normals) tip->grasp and grasp->end along the traced centreline, or None.

    The trace is run in five variants (``trace_centreline``: with one-edge sections and the
    curvature prediction; without one-edge sections; with straight predictions; with half-width
    steps; bridging a crossing along the full recent turn, for a small loop whose strand leaves
    the crossing still curving), since which one gets through a given crossing differs;
    of the traces that reach the grasp at least ``min_length`` px of arc from the tip (a grasp
    at the crossing is also passed at its other strand, before the loop) and whose centreline
    (tip -> grasp -> end) passes within ``w + 1`` px (half a width + tolerance) of at least
    90 % of the points of the loops' inner outlines (the holes; a trace that turned onto the
    other strand at a crossing leaves the loop uncovered), the one passing near the most outline
    points of all wins (the first passing near 98 % of them ends the search). None when no trace
    qualifies (the caller walks the outline instead).
    """
    best, best_cover = None, 0.0
    for one_sided, curved, sw, bt in ((True, True, 1.0, 0.5), (False, True, 1.0, 0.5), (True, False, 1.0, 0.5),
                                      (True, True, 0.5, 0.5), (True, True, 1.0, 1.0)):
        tr, hd, reached = trace_centreline(rings, tip, into, width, stop=grasp, max_length=max_length,
                                           one_sided=one_sided, curved=curved, step_widths=sw, bridge_turn=bt)
        if not reached or arc_length(tr)[-1] < min_length:
            continue
        tail, thd, _ = trace_centreline(rings, grasp, hd[-1], width, max_length=max_length, one_sided=one_sided,
                                        curved=curved, step_widths=sw, bridge_turn=bt)
        near = _within(cKDTree(np.vstack([tr, tail])), rings.points, width + 1.0)
        cover = float(np.mean(near))
        if np.mean(near[len(rings[0]):]) >= 0.9 and cover > best_cover:
            best, best_cover = (tr, hd, tail, thd), cover
            if cover >= 0.98:  # the whole thread is accounted for: no variant can do better
                break
    if best is None:
        return None
    tr, hd, tail, thd = best
    pts, nrm = _resample(tr, hd, eta)
    e_pts, e_nrm = _resample(tail, thd, eta)
    if len(tail) > 1 and np.linalg.norm(tail[-1] - (e_pts[-1] if len(e_pts) else grasp)) > 0.5 * eta:
        e_pts = np.vstack([e_pts, tail[-1]])
        e_nrm = np.vstack([e_nrm, _perp(thd[-1])])
    return list(pts), list(nrm), list(e_pts), list(e_nrm)


@dataclass
class KeyPoints:
    keypoints: np.ndarray        # (G, 2) tip first, grasp last
    extra: np.ndarray            # (M, 2) second set (self-intersection), may be empty
    grasp: np.ndarray            # (2,)
    i1: float
    i2: float | None
    reversed: bool               # True if the walk went backwards along the outline


def refine_grasp(rings: Rings, grasp_click: np.ndarray, width: float, params) -> GraspRefinement:
    """The grasp on the thread whose outline ``rings[0]`` starts at its tip: Algorithm 3, then the
    foot of the click on the local centreline fit (``local_centreline_foot``) when there is one."""
    click = np.asarray(grasp_click, float)
    grasp = out_of_edge_refinement(click, rings, width, params)
    foot = local_centreline_foot(click, rings, grasp.i1, width, params)
    if foot is not None:
        grasp.point, grasp.normal = foot
    return grasp


def _loop_side(closed: np.ndarray, s: np.ndarray, first_stop: float, last_stop: float, loops: list[np.ndarray],
               width: float, shorter_rev: bool) -> bool:
    """Which way to walk the outline from the tip to the grasp when it encloses loops (Fig. 14):
    reversed or not. A loop between the tip and the grasp is part of the thread up to the
    grasp, and only one side of the outline runs round it (the other cuts across the crossing);
    the side passing within ``1.5 w + 1`` px of more of the loops' inner outlines wins, when
    one of them passes near at least half of them. Otherwise the shorter side
    (``shorter_rev``), as without loops."""
    inner = np.vstack(loops)
    reach = 1.5 * width + 1.0
    cover = []
    for side in (closed[s <= first_stop], closed[s >= last_stop]):
        if len(side) == 0:
            cover.append(0.0)
            continue
        cover.append(float(np.mean(_within(cKDTree(side), inner, reach))))
    if max(cover) < 0.5 or abs(cover[0] - cover[1]) < 0.1:
        return shorter_rev
    return cover[1] > cover[0]


def plan_keypoints(closed: np.ndarray, holes: list[np.ndarray], tip: np.ndarray, grasp_click: np.ndarray,
                   width: float, params, darkness: np.ndarray | None = None, origin=(0.0, 0.0),
                   threshold: float = 0.0, grasp: GraspRefinement | None = None,
                   tip_axis: np.ndarray | None = None) -> KeyPoints:
    """Key points from the tip to the grasp (stop criteria), plus the Fig. 14 second set.

    ``grasp``: a ``refine_grasp`` result for this outline, computed here when not given (its
    ``Rings`` are reused when they hold these outlines).
    ``tip_axis``: unit thread axis at the tip pointing out of it (``ccic.centreline_tip``).

    When the outline encloses a loop (a hole larger than ``(2 w)^2``), the key points are not
    taken along the outline, which runs round the outside of the loop on one side and skips it
    on the other: the thread is traced from the tip through the crossing (``trace_centreline``)
    to the grasp, key points every ``eta_2`` of traced arc, and on from the grasp to the
    thread's other end for the second set (Fig. 14). If the trace misses the grasp, the outline
    walk is used, on the side that runs round a loop lying between the tip and the grasp
    (``_loop_side``).
    """
    kp = params.keypoints
    eta = float(kp.eta_2)
    given = [closed] + list(holes)
    rings = grasp.rings if grasp is not None else None
    if rings is None or len(rings) != len(given) or not all(np.array_equal(a, b) for a, b in zip(given, rings)):
        rings = Rings(given)  # the grasp was refined on other outlines (or not at all)
    if grasp is None:
        grasp = refine_grasp(rings, grasp_click, width, params)
    closed, s, total = rings[0], rings.arc, rings.closed_length  # (``ccic.arc_length`` of the outline)

    def arc_at(index: float) -> float:
        i = int(np.floor(index)) % len(closed)
        f = index - np.floor(index)
        nxt = s[i + 1] if i + 1 < len(s) else total
        return s[i] + f * (nxt - s[i])

    stops = [arc_at(grasp.i1)] + ([arc_at(grasp.i2)] if grasp.i2 is not None else [])
    forward = min(stops)
    backward = total - max(stops)
    rev = backward < forward
    big_holes = [h for h in holes if abs(cv2.contourArea(h.astype(np.float32))) > (2.0 * width) ** 2]
    if big_holes:  # should the trace below fail: walk the side that runs round the loop(s)
        rev = _loop_side(closed, s, min(stops), max(stops), big_holes, width, rev)
    if rev:  # walk the other way: same outline, reversed, still starting at the tip
        rings = Rings([np.roll(closed[::-1], 1, axis=0)] + holes)
        closed, s = rings[0], rings.arc
        stops = [(total - a) % total for a in stops]

    arcs = np.arange(1, max(int(total // eta), 1) + 1) * eta
    arcs = arcs[arcs < total - eta]
    stopped = np.zeros(len(arcs), bool)
    for st in stops:  # stop criteria |I_c - I_1| < eta_2 or |I_c - I_2| < eta_2
        stopped |= np.abs(arcs - st) < eta
    n_walk = int(np.argmax(stopped)) if stopped.any() else len(arcs)
    walk_idx = np.minimum(np.searchsorted(s, arcs), len(closed) - 1)
    tip = np.asarray(tip, float)
    walked = None  # the outline walk (Alg. 4 up to the stop criteria): only when no trace replaces it
    extra_pts, extra_n = [], []
    traced = None
    if big_holes:  # a loop: the outline walk would skip it, follow the thread itself instead
        if tip_axis is not None:
            into = -np.asarray(tip_axis, float)
        else:
            walked = _walk(rings, walk_idx[:n_walk], tip, width, params)
            into = walked[0][0] - tip if walked[0] else None
        if into is not None and np.linalg.norm(into) > 1e-9:
            # the centreline is about half as long as the outline round it, and about as long as
            # the side of the outline walked up to the grasp (its inner edge is shorter on bends)
            traced = _traced_sets(rings, tip, into, grasp.point, width, eta, 0.5 * total + 4.0 * eta,
                                  0.75 * min(stops))
    if traced is not None:
        pts, normals, extra_pts, extra_n = traced
    else:
        pts, normals = walked if walked is not None else _walk(rings, walk_idx[:n_walk], tip, width, params)
    if traced is None and big_holes:  # Fig. 14: go on round the rest of the outline
        rest = walk_idx[(arcs > max(stops) + 0.5 * eta)]
        known = [tip, grasp.point] + pts
        for q, nq in zip(*_walk(rings, rest, pts[-1] if pts else tip, width, params)):
            if min(np.linalg.norm(np.array(known) - q, axis=1)) > 0.6 * eta:
                extra_pts.append(q)
                extra_n.append(nq)
                known.append(q)
    n_main = len(pts)
    g_point = grasp.point
    if kp.profile_refine and darkness is not None:
        all_pts = np.array(pts + extra_pts + [g_point]).reshape(-1, 2)
        all_n = np.array(normals + extra_n + [grasp.normal]).reshape(-1, 2)
        ref = profile_centres(all_pts, all_n, darkness, np.asarray(origin, float), width, threshold)
        pts = list(ref[:n_main])
        extra_pts = list(ref[n_main:-1])
        g_point = ref[-1]
    key = np.array([np.asarray(tip, float)] + list(pts) + [g_point]).reshape(-1, 2)
    extra = np.array(extra_pts).reshape(-1, 2)
    return KeyPoints(key, extra, np.asarray(g_point, float), grasp.i1, grasp.i2, rev)
