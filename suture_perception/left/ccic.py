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

"""Click-based Contour Identification and Closure, CCIC (paper Sec. II-B, Algorithm 2, Eq. 5-7).

Input: the closed one-pixel outlines of the band (``contour.py``), in original pixels, and the
tip click. Steps:

1. RoI: a square of side ``ccic.roi_size`` centred on the click. Each outline is cut into the runs
   of its points inside the RoI; a run with both ends on the RoI border (Property 1), or an outline
   lying wholly inside the RoI, is a candidate.
2. Tip of a candidate (Eq. 5): the angle between the chords to the contour points ``eta_1`` pixels
   of arc length before and after. The paper samples every ``eta_1``-th element; here the angle is
   evaluated at *every* element with the same chord length, and the tip is the centre of the run of
   elements within 90 % of the largest angle - the same quantity without the ``eta_1`` quantisation.
   Besides the largest angle, further local maxima of a piece are tip hypotheses too (up to
   ``ccic.piece_tips`` in all, ``_tips_of``), each scored by Eq. 6 on its own.
   Only convex turns count: the concave corner between two strands of a crossing is no tip.
3. Penalty (Eq. 6) ``nu = exp(d_1/p_1 - 1) + p_2 d_2 + p_3/n``: ``d_1`` distance between the two
   border ends - measured at equal arc length from the tip, as far as the shorter side reaches
   but at most ``3 eta_1``, so that it stays the thread's width when the same outline re-enters the
   RoI or the tip sticks out of a crossing (``equal_arc_width``). An outline lying wholly inside
   the RoI has no border ends; its ``d_1`` is the same equal-arc width around its tip (taken
   cyclically), so a short wide blob (a vessel piece) is not favoured over a thread end by a zero
   ``d_1``. ``d_2`` tip-to-click distance, ``n`` the run's element count in original pixels
   (upsampled elements / scale). Property 2 as a hard limit too:
   candidates with ``d_1 > max_d1`` (shadows, wide blobs, a thread merely passing through) or an
   angle below ``min_tip_angle`` (no end of a thin object) or shorter than ``4 eta_1`` (specks: the
   angle needs ``eta_1`` of arc on both sides of the tip) are not tips. Addition to Eq. 6 (the
   paper scores the binary image only): ``p_4 max(0, 1 - c/peak)`` (``with_contrast``), ``c`` the
   darkness on the candidate's mid-line near its tip, ``peak`` the thread contrast at the tip
   click - a paler structure that passed the threshold (a vessel end right at the click) no
   longer beats the thread's end. Selection (Eq. 7): the smallest ``nu`` (``select_candidate``);
   ``detect`` extends it with the grasp click (``pipeline.hypotheses._choose_hypothesis``: each candidate's
   outline must reach the grasp click, and of a thread's two ends the one that fits both clicks
   best is the tip).
4. Closure: the whole outline holding the chosen run, rolled to start at the tip; it runs round
   the entire thread in the band and returns to the tip.

Defaults of p_1..p_3 (``config/params.yaml``): ``p_1 = 10`` px keeps the first term below 1 for a
thread end (d_1 about the width, 2-9 px) and makes a 40 px wide dark blob cost ``e^3 = 20``;
``p_2 = 0.02`` /px makes a 70 px click error cost 1.4, so a true tip is not beaten by a nearer
speck; ``p_3 = 200`` px makes a 20-px lint fibre cost 10 while a thread end (n > 150) costs < 1.3.

The centreline tip, width and axis of the closed outline: ``ccic_tip.py``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from ..geometry.polyline import arc_length, closed_length
from ..params import CcicConfig
from .ccic_tip import median


@dataclass
class Candidate:
    """One RoI candidate contour piece and its Eq. 5-6 values."""

    contour: int            # index of its closed outline
    indices: np.ndarray     # outline indices of the piece, in order
    tip_index: int          # outline index of its tip (Eq. 5)
    angle: float            # largest angle change (degrees)
    d1: float               # end-to-end distance (px)
    d2: float               # tip-to-click distance (px)
    n: float                # element count in original pixels
    penalty: float          # Eq. 6 (plus the contrast term of ``with_contrast``)
    valid: bool             # Property 2 and a tip-like angle
    contrast: float = 1.0   # darkness inside it near the tip / the thread contrast (``with_contrast``)


def angle_change(points: np.ndarray, step: float, signed: bool = False, s: np.ndarray | None = None) -> np.ndarray:
    """Eq. 5 at every point of an open polyline, chords of ``step`` px of arc (radians; NaN at the ends).

    ``signed``: positive for turns in the polyline's rotation sense that makes ``x -> y`` (the
    image's clockwise, as cv2.findContours traces outer borders' convex corners), negative otherwise.
    ``s``: the polyline's ``arc_length``, when already computed.
    """
    s = arc_length(points) if s is None else s
    last = len(points) - 1
    before, after = s - step, s + step
    lo = np.maximum(np.searchsorted(s, before, side="right") - 1, 0)  # within the polyline (NaN there)
    hi = np.minimum(np.searchsorted(s, after, side="left"), last)
    x, y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])  # fast 1-D gathers
    x1, y1 = x - x[lo], y - y[lo]
    x2, y2 = x[hi] - x, y[hi] - y
    n1 = np.sqrt(x1 * x1 + y1 * y1)
    n2 = np.sqrt(x2 * x2 + y2 * y2)
    cos = (x1 * x2 + y1 * y2) / np.maximum(n1 * n2, 1e-12)
    out = np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0))
    if signed:
        np.negative(out, out=out, where=x1 * y2 - y1 * x2 < 0)
    out[(before < 0) | (after > s[-1])] = np.nan
    return out


def penalty(d1: float, d2: float, n: float, p_1: float, p_2: float, p_3: float) -> float:
    """Eq. 6: ``exp(d_1/p_1 - 1) + p_2 d_2 + p_3 / n``."""
    return float(np.exp(d1 / p_1 - 1.0) + p_2 * d2 + p_3 / max(n, 1e-9))


def _runs_inside(inside: np.ndarray) -> list[np.ndarray]:
    """Index runs (cyclic) where ``inside`` is true; a wholly inside outline is one run."""
    n = len(inside)
    if inside.all():
        return [np.arange(n)]
    start = int(np.argmin(inside))  # an outside point: runs never wrap past it
    flags = np.concatenate((inside[start:], inside[:start], [False]))  # starts and ends outside
    edges = np.flatnonzero(flags[1:] != flags[:-1]) + 1  # alternately a run's first and past-last
    return [(np.arange(b, e) + start) % n for b, e in zip(edges[0::2], edges[1::2])]


def _tips_of(points: np.ndarray, s: np.ndarray, step: float, sense: float, min_angle: float,
             max_tips: int) -> list[tuple[int, float]]:
    """Tip hypotheses of a piece (``s`` its ``arc_length``): (index into ``points``, angle in rad), largest first.

    Eq. 5 gives the angle change at every point; only convex turns count (``sense`` = orientation
    of the outline, +1 or -1): the concave corner where two strands of a crossing meet is not an
    end of the thread. The largest angle is the paper's tip; further local maxima (``max_tips`` in all) at least
    ``2 step`` of arc away and above ``min_angle`` are kept as well (a shadow's end or a clutter
    corner on the same outline must not hide the thread's own end), each refined to the centre of
    its run of angles within 90 % of its peak.
    """
    ang = sense * angle_change(points, step, signed=True, s=s)
    ang[~(ang >= 0)] = 0.0  # concave turns, and the ends without a chord (NaN): no tip
    free = np.ones(len(ang), bool)
    out: list[tuple[int, float]] = []
    while len(out) < max_tips and free.any():
        best = int(np.argmax(np.where(free, ang, -1.0)))  # the first largest free angle
        if out and ang[best] < min_angle:
            break
        near = ang >= 0.9 * ang[best]
        lo, hi = best, best
        while lo > 0 and near[lo - 1]:
            lo -= 1
        while hi < len(near) - 1 and near[hi + 1]:
            hi += 1
        out.append(((lo + hi) // 2, float(ang[best])))
        free &= np.abs(s - s[best]) > 2 * step
        free[lo:hi + 1] = False
    return out


def orientation(points: np.ndarray) -> float:
    """+1 if the closed polyline turns ``x -> y`` overall (positive shoelace area), else -1."""
    x, y = points[:, 0], points[:, 1]
    # each coordinate against the next point's (``np.roll(v, -1)``, by a cheaper concatenation)
    area = np.dot(x, np.concatenate((y[1:], y[:1]))) - np.dot(y, np.concatenate((x[1:], x[:1])))
    return 1.0 if area >= 0 else -1.0


def equal_arc_width(piece: np.ndarray, k: int, reach: float, s: np.ndarray | None = None) -> float:
    """d_1: distance of the two piece points at equal arc length from the tip ``k``, as far out as
    the shorter side reaches (its RoI border end), at most ``reach``.

    For a thread leaving the RoI this is the distance of the two sides where they leave it (the
    paper's d_1, the thread width); when the same outline comes back into the RoI (a loop, a bend)
    or the tip sticks out of a crossing it stays the width instead of the distance between
    unrelated border crossings. ``s``: the piece's ``arc_length``, when already computed.
    """
    s = arc_length(piece) if s is None else s
    a = min(s[k], s[-1] - s[k], reach)
    at = np.array([s[k] - a, s[k] + a])  # before and after the tip
    x, y = np.interp(at, s, piece[:, 0]), np.interp(at, s, piece[:, 1])
    return float(np.linalg.norm(np.array([x[0] - x[1], y[0] - y[1]])))


def contour_boxes(contours: list[np.ndarray]) -> np.ndarray:
    """(n, 4) bounding boxes ``(u_min, v_min, u_max, v_max)`` of non-empty contours, in one pass."""
    if not contours:
        return np.zeros((0, 4))
    pts = np.concatenate(contours)
    starts = np.cumsum([0] + [len(c) for c in contours[:-1]])
    return np.hstack([np.minimum.reduceat(pts, starts), np.maximum.reduceat(pts, starts)])


def roi_candidates(contours: list[np.ndarray], roi: tuple[float, float, float, float],
                   click: np.ndarray, cfg: CcicConfig, scale: int, boxes: np.ndarray | None = None) -> list[Candidate]:
    """Algorithm 2 step 4-5: every candidate piece in the RoI with its tip and penalty.

    Which of two ends of one thread is the tip is decided with the grasp click as well, by
    ``detect`` (``_choose_hypothesis``), not here. ``boxes``: the ``contour_boxes`` of
    ``contours``, to skip the contours outside the RoI at once (many RoIs on one band of texture).
    """
    x0, y0, x1, y1 = roi
    min_angle = np.radians(cfg.min_tip_angle)
    out: list[Candidate] = []
    near = range(len(contours)) if boxes is None else np.flatnonzero(
        (boxes[:, 2] >= x0) & (boxes[:, 0] < x1) & (boxes[:, 3] >= y0) & (boxes[:, 1] < y1))
    for ci in near:
        ci, pts = int(ci), contours[ci]
        inside = (pts[:, 0] >= x0) & (pts[:, 0] < x1) & (pts[:, 1] >= y0) & (pts[:, 1] < y1)
        if not inside.any():
            continue
        sense = orientation(pts)
        closed = bool(inside.all())
        for idx in _runs_inside(inside):
            if len(idx) < 4 * scale:
                continue
            piece = pts[idx]
            m = 0
            if closed:  # a closed outline: angle and width must be evaluable all round -> pad cyclically
                m = min(len(idx) // 2, int(np.ceil(3 * cfg.eta_1 * scale)) + 2)
                piece = np.concatenate([piece[-m:], piece, piece[:m]])
            s = arc_length(piece)
            tips = [(k, a) for k, a in _tips_of(piece, s, cfg.eta_1, sense, min_angle, cfg.piece_tips)
                    if m <= k < m + len(idx)]
            n = len(idx) / scale
            for k, ang in tips:
                d1 = equal_arc_width(piece, k, 3.0 * cfg.eta_1, s)
                d2 = float(np.linalg.norm(piece[k] - click))
                nu = penalty(d1, d2, n, cfg.p_1, cfg.p_2, cfg.p_3)
                valid = d1 <= cfg.max_d1 and np.degrees(ang) >= cfg.min_tip_angle and n >= 4 * cfg.eta_1
                out.append(Candidate(ci, idx, int(idx[k - m]), float(np.degrees(ang)), d1, d2, n, nu, bool(valid)))
    return out


def tip_contrast(contour: np.ndarray, tip_index: int, darkness: np.ndarray, origin: tuple[float, float],
                 eta_1: float) -> float:
    """Median darkness ``r`` (``binarize``) on the mid-line of a candidate, ``eta_1`` to ``3 eta_1`` px
    of arc from its tip: the mid-points of the two outline sides at equal arc length from the tip
    (cyclic along the closed outline). ``darkness`` covers the band whose corner is ``origin``."""
    ring = close_from_tip(contour, tip_index)
    s = arc_length(ring)
    total = closed_length(ring, s)
    a = np.arange(eta_1, min(3.0 * eta_1, 0.5 * total) + 1e-9, 1.0)
    if len(a) == 0:
        return 0.0
    sc = np.concatenate([s, [total]])
    rc = np.vstack([ring, ring[:1]])
    at = np.concatenate([a, total - a])  # both sides: forward from the tip, then backward
    both = np.stack([np.interp(at, sc, rc[:, 0]), np.interp(at, sc, rc[:, 1])], 1)
    fwd, bwd = both[:len(a)], both[len(a):]
    mid = (0.5 * (fwd + bwd) - np.asarray(origin, float)).astype(np.float32)
    vals = cv2.remap(darkness, mid[:, 0].reshape(1, -1), mid[:, 1].reshape(1, -1), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return median(vals[0])


def with_contrast(candidates: list[Candidate], contours: list[np.ndarray], darkness: np.ndarray,
                  origin: tuple[float, float], peak: float, cfg: CcicConfig) -> list[Candidate]:
    """Eq. 6 plus a contrast term (addition to the paper): ``p_4 max(0, 1 - c / peak)``, ``c`` the
    candidate's ``tip_contrast`` and ``peak`` the thread contrast found near the tip click
    (``binarize``). A fainter dark structure that passed the threshold - a vessel, a soft shadow,
    a stain - is penalised for being paler than the thread; the thread itself (c/peak ~ 0.9-1)
    is hardly affected."""
    out = []
    for c in candidates:
        ratio = tip_contrast(contours[c.contour], c.tip_index, darkness, origin, cfg.eta_1) / max(peak, 1e-9)
        out.append(replace(c, contrast=ratio, penalty=c.penalty + cfg.p_4 * max(0.0, 1.0 - ratio)))
    return out


def select_candidate(candidates: list[Candidate]) -> Candidate | None:
    """Eq. 7: the valid candidate of smallest penalty (None if there is none)."""
    valid = [c for c in candidates if c.valid]
    return min(valid, key=lambda c: c.penalty) if valid else None


def close_from_tip(contour: np.ndarray, tip_index: int) -> np.ndarray:
    """The closed outline P^S_{1,E} ordered from the tip round the thread back to it."""
    return np.roll(contour, -int(tip_index), axis=0)


def holes_of(contours: list[np.ndarray], index: int, closed: np.ndarray) -> list[np.ndarray]:
    """The outlines among ``contours`` (other than ``contours[index]``) inside the closed outline
    ``closed``: the holes of the thread's loops (each tested by its first point)."""
    poly = closed.astype(np.float32)
    return [c for i, c in enumerate(contours)
            if i != index and cv2.pointPolygonTest(poly, (float(c[0, 0]), float(c[0, 1])), False) > 0]
