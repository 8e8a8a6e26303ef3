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

"""The centreline tip of a closed thread outline (the last step of CCIC, ``ccic.py``).

Centreline tip: the contour's sharpest point lies about half a width beyond the end of the
centreline (round cut). Mid-points of the two thread sides near the tip give the thread axis
and its width ``w``; the reported tip is the contour tip projected on that axis and moved back
along it by ``tip_offset * w``. A frayed tip (loose fibres longer than a width, narrower than
``fibre_ratio * w``) is measured from where the full-width thread ends (``fibre_end``), not from
the fibre's point - an addition to the paper, whose noisy-tip scenes have such fibres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..geometry.polyline import arc_length, closed_length
from ..params import CcicConfig
from .faint_end import faint_end


def median(values: np.ndarray) -> float:
    """``np.median`` of a non-empty 1-D array without NaNs, at a fraction of its overhead on the short
    arrays here: the same value (the middle element, or the mean ``(a + b) / 2`` of the middle pair)."""
    h = len(values) // 2
    if len(values) % 2:
        return float(np.partition(values, h)[h])
    part = np.partition(values, (h - 1, h))
    return float((part[h - 1] + part[h]) / 2)


def _squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) squared distances between the points of ``a`` and ``b``."""
    dx, dy = a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]
    return dx * dx + dy * dy


def _nearest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point of ``a``: distance to and index of the nearest point of ``b``."""
    d = np.sqrt(_squared_distances(a, b))  # np.linalg.norm(axis=2), several times faster
    j = np.argmin(d, axis=1)
    return d[np.arange(len(a)), j], j


def _nearest_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``_nearest(a, b)[0]`` without the indices, at a fraction of the cost: the root of the least
    squared distance (the same value, the square root being monotonic)."""
    return np.sqrt(_squared_distances(a, b).min(axis=1))


def centreline_tip(closed: np.ndarray, scale: int, tip_offset: float, fibre_ratio: float | None = None,
                   s: np.ndarray | None = None,
                   body: tuple[float, ...] = (0.0, 0.0), fade: tuple | None = None
                   ) -> tuple[np.ndarray, float, np.ndarray]:
    """Centreline end, thread width (px) and unit axis direction (pointing out of the tip): ``tip_of_outline``
    without its last value."""
    return tip_of_outline(closed, scale, tip_offset, fibre_ratio, s, body, fade)[:3]


def tip_of_outline(closed: np.ndarray, scale: int, tip_offset: float, fibre_ratio: float | None = None,
                   s: np.ndarray | None = None,
                   body: tuple[float, ...] = (0.0, 0.0), fade: tuple | None = None
                   ) -> tuple[np.ndarray, float, np.ndarray, bool]:
    """Centreline end, thread width (px), unit axis direction (pointing out of the tip) and whether the end
    was taken off faint fibres (``fade``).

    ``closed`` starts at the contour tip. Side A is the outline after the tip, side B the outline
    before it (walked backwards); each A point paired with its nearest B point gives a width and a
    mid-point. The width is the median over 8-24 px of arc; the axis the principal direction of
    the mid-points between 1.5 and 4 widths from the tip.

    Frayed tip (improvement over the paper, whose Eq. 5 tip is the sharpest contour point): with
    ``fibre_ratio`` given, a protrusion at the tip narrower than ``fibre_ratio`` widths and longer
    than one width (``fibre_end``) is a loose fibre, not the thread; the tip is then measured from
    the point where the full-width thread ends instead of from the fibre's point.
    ``s``: the outline's ``arc_length``, when already computed.
    ``body``: (width, reach) - the thread body's width (px, from the working scale's estimate;
    0: unknown) and how many such widths a fibre may stick out: fibres laid side by side can be
    wider than a fibre and longer than the four local widths looked at otherwise, so the test
    compares with the body's width and follows the outline that far (``fibre_end``). A third item, the
    share ``ccic.fibre_body_share``: past a fibre, the full-width thread starts where the outline is that
    share of the body's width wide (fibres fanning out of the end widen it gradually; 0: where the fibre
    ends).
    ``fade``: (darkness, its origin, ``ccic.fibre_fade_share``, ``ccic.fibre_fade_peak``,
    ``ccic.fibre_fade_widths``, ``ccic.fibre_fade_width``) - fibres too wide for ``fibre_end`` and in line
    with the thread, but thinner and fainter than it, end at the body's end too (``faint_end.faint_end``;
    None: not looked for).
    """
    s = arc_length(closed) if s is None else s
    total = closed_length(closed, s)
    back = total - s  # arc length from the tip going backwards
    rise = -back  # ascending, like ``s``: a window of ``back`` is found by bisection too
    apex = closed[0]
    half = total / 2.0
    side = _TipSides(closed, s, back, rise, half)  # the outline after (s) and before (back) the tip
    a_w, b_w = side(8.0, 24.0, s), side(0.0, 40.0, back)
    if len(a_w) < 3 or len(b_w) < 3:
        a_w, b_w = side(1.0, half, s), side(0.0, half, back)
    if len(a_w) == 0 or len(b_w) == 0:
        return apex.copy(), 1.0, np.array([1.0, 0.0]), False

    width = _median_width(a_w, b_w, scale)
    shift = 0.0  # arc from the contour tip to where the full-width thread starts
    if fibre_ratio:
        shift, apex, width, cap = _fibre_shift(side, width, scale, (fibre_ratio, (body + (0.0,))[2]), body, apex,
                                               (body + (0.0, 0.0))[3])
        tip_offset = 0.0 if cap is None else tip_offset - cap
    found = _tip_axis(side, a_w, b_w, apex, width, shift, scale, tip_offset)
    tip = found if fade is None else _behind_faint_fibres(side, found, shift, fade, body, (a_w, b_w), scale)
    return (*tip, tip is not found)


def _behind_faint_fibres(side: _TipSides, found: tuple, shift: float, fade: tuple, body, near: tuple, scale: int):
    """``found`` (``centreline_tip``'s result, its full-width thread ``shift`` px of arc from the contour tip),
    or the centreline's end where a thin faint protrusion ends (``faint_end``; no cap behind it) when that
    lies farther in, along the thread's axis, than ``found``'s tip. ``near``: the sides' points of the width at
    the tip (``_tip_axis``'s fallback); the thread's width the body's (``body``) or ``_longer_width``."""
    ref = body[0] if body[0] > 0.0 else _longer_width(side, found[1], scale)
    faint = faint_end(side.closed, side.s, fade[0], fade[1], ref, tuple(fade[2:6]), max(body[1], 4.0) * ref)
    if faint is None or faint[0] <= shift:
        return found
    a_f, b_f = side(faint[0] + 8.0, faint[0] + 24.0, side.s), side(0.0, faint[0] + 4.0 * ref + 40.0, side.back)
    width = _median_width(a_f, b_f, scale) if len(a_f) >= 3 and len(b_f) >= 3 else ref
    tip = _tip_axis(side, near[0], near[1], faint[1], width, faint[0], scale, 0.0)
    return tip if float((found[0] - tip[0]) @ found[2]) > 0.0 else found


@dataclass
class _TipSides:
    """The outline ``closed`` (from its contour tip) as two sides: A after the tip (arc ``s``), B
    before it (arc ``back`` from the tip going backwards, ``rise`` = -back), each up to ``half``."""

    closed: np.ndarray
    s: np.ndarray
    back: np.ndarray
    rise: np.ndarray
    half: float

    def __call__(self, a0: float, a1: float, arcs: np.ndarray) -> np.ndarray:
        """The points of the side of ``arcs`` (``s`` or ``back``) with a0 <= arcs <= min(a1, half)."""
        # a slice, both arcs being monotone
        a1 = min(a1, self.half)
        if arcs is self.s:
            return self.closed[np.searchsorted(self.s, a0, "left"):np.searchsorted(self.s, a1, "right")]
        return self.closed[np.searchsorted(self.rise, -a1, "left"):np.searchsorted(self.rise, -a0, "right")]


def _median_width(a_pts: np.ndarray, b_pts: np.ndarray, scale: int) -> float:
    """The median distance from the A points to the nearest B points, as a thread width (px)."""
    # outline pixels sit half an (upsampled) pixel inside a mask grown by one upsampled pixel
    return max(median(_nearest_distance(a_pts, b_pts)) - 1.0 / scale, 0.5)


def _fibre_shift(side: _TipSides, width: float, scale: int, ratios: tuple[float, float], body,
                 apex: np.ndarray, turn_deg: float = 0.0):
    """``centreline_tip``'s frayed tip: (arc from the contour tip to the full-width thread, the tip
    measured from there, the width there, how many widths that lies behind a round end's apex; None: the
    tip measured from there is the centreline's end). ``ratios``: (``fibre_ratio``, ``body_share``).
    ``turn_deg``: a wider fibre turning off the thread's axis by more than this (``turned_fibre``; 0: off)."""
    s, back = side.s, side.back
    ref = _longer_width(side, width, scale)
    reach = 4.0 * ref
    if body[0] > 0.0:
        ref, reach = body[0], max(body[1], 4.0) * body[0]
    shift, body_end = fibre_end(side.closed, s, back, side.half, ref, ratios[0], reach)
    cap = 0.0
    if shift == 0.0 and turn_deg > 0.0 and ratios[1] > 0.0:
        shift, body_end = turned_fibre(side, ref, max(reach, body[1] * ref), ratios[1], turn_deg, scale)
        cap = None if shift > 0.0 else 0.0  # the body's end on its centreline, no cap behind it
    elif shift > 0.0 and ratios[1] > 0.0:  # the full-width thread: a share of the body's width past the fibre
        fibre = shift
        shift, body_end = fibre_end(side.closed, s, back, side.half, ref, ratios[0], reach,
                                    ratios[1] * _width_past(side, shift, ref, scale))
        # a round end is that share of its width wide this many widths behind its apex
        cap = 0.5 * (1.0 - np.sqrt(1.0 - ratios[1] ** 2)) if shift > fibre else 0.0
    if shift > 0.0:
        apex = body_end
        a_f, b_f = side(shift + 8.0, shift + 24.0, s), side(0.0, shift + reach + 40.0, back)
        width = _median_width(a_f, b_f, scale) if len(a_f) >= 3 and len(b_f) >= 3 else ref
    return shift, apex, width, cap


def _longer_width(side: _TipSides, width: float, scale: int) -> float:
    """The thread's width to judge a fibre against: a fibre may fill the 8-24 px window ``width`` is the median
    over, so the larger of it and the median over 8-48 px of arc."""
    a_r, b_r = side(8.0, 48.0, side.s), side(0.0, 64.0, side.back)
    return max(width, _median_width(a_r, b_r, scale)) if len(a_r) >= 3 and len(b_r) >= 3 else width


def _width_past(side: _TipSides, shift: float, ref: float, scale: int) -> float:
    """The body's width as the outline shows it past a fibre ending ``shift`` px of arc from the contour tip:
    the median over six widths (48 px at least) of arc, no more than ``ref`` (an estimate of the body may come
    out wide)."""
    span = max(6.0 * ref, 48.0)
    a_b, b_b = side(shift, shift + span, side.s), side(0.0, shift + span + 16.0, side.back)
    return min(ref, _median_width(a_b, b_b, scale)) if len(a_b) >= 3 and len(b_b) >= 3 else ref


def _tip_axis(side: _TipSides, a_w, b_w, apex, width: float, shift: float, scale: int, tip_offset: float):
    """``centreline_tip``'s result from the mid-points between 1.5 and 4 widths past ``shift``."""
    s, back = side.s, side.back
    a_m = side(shift + max(1.5 * width, 3.0), shift + max(4.0 * width, 12.0), s)
    b_m = side(0.0, shift + max(6.0 * width, 20.0), back)
    if len(a_m) < 3 or len(b_m) < 3:
        a_m, b_m = a_w, b_w
    _, j = _nearest(a_m, b_m)
    mids = 0.5 * (a_m + b_m[j])
    centre = mids.mean(axis=0)
    if len(mids) >= 2:
        _, _, vt = np.linalg.svd(mids - centre, full_matrices=False)
        axis = vt[0]
    else:
        axis = apex - centre
    if np.dot(apex - centre, axis) < 0:
        axis = -axis
    axis = axis / max(np.linalg.norm(axis), 1e-12)
    along = float(np.dot(apex - centre, axis)) - 0.5 / scale - tip_offset * width
    return centre + along * axis, width, axis


def body_of(cfg: CcicConfig) -> tuple[float, float, float, float]:
    """``centreline_tip``'s ``body``: (``ccic.body_width_px``, ``ccic.fibre_reach``, ``ccic.fibre_body_share``,
    ``ccic.fibre_turn_deg``)."""
    return float(cfg.body_width_px), float(cfg.fibre_reach), float(cfg.fibre_body_share), float(cfg.fibre_turn_deg)


def fade_of(cfg: CcicConfig, band) -> tuple | None:
    """``centreline_tip``'s ``fade`` for the band ``band`` (its darkness and corner; None: ``ccic.fibre_fade_share``
    is 0 or the band has no darkness)."""
    if not cfg.fibre_fade_share > 0.0 or getattr(band, "darkness", None) is None:
        return None
    return (band.darkness, (band.x0, band.y0), float(cfg.fibre_fade_share), float(cfg.fibre_fade_peak),
            float(cfg.fibre_fade_widths), float(cfg.fibre_fade_width))


def turned_fibre(side: _TipSides, width: float, reach: float, share: float, turn_deg: float, scale: int = 1
                 ) -> tuple[float, np.ndarray]:
    """(arc, point) where a loose fibre that turns off the thread's axis joins the body; (0, tip) if none.

    A fibre nearly as wide as the thread (``fibre_end`` misses it) still leaves the body at an angle: the
    body is straight over a few widths, the fibre a narrower ridge running off along another line. The
    outline's mid-points (side A's points paired with their nearest side-B points) are tried as the join
    every half width of arc, from 2.5 widths to ``reach`` px from the contour tip, while the outline out to
    the join is narrower than ``share`` of the body's ``width``: the join is the first whose body (the
    mid-points over the next three widths, no wider than ``width / share`` and straight: their rms distance
    from their principal line within a quarter width, no fibres joining there) points more than ``turn_deg``
    away from the chord from the join to the mid-point one width from the contour tip (a round end's own
    mid-points swing aside). A thread's own end, round, flat or an oblique cut, keeps within that angle or
    that width. The body ends at the last mid-point before the join within half a width of the body's line
    (the centreline's end itself: no ``tip_offset`` behind it), two widths of arc or more from the contour
    tip (a fibre's root at a corner of the end is no fibre sticking out).
    """
    span = 3.0 * width
    near = side(0.0, 2.5 * width, side.s)  # the first join tried: as wide as the body out to it, no fibre
    if len(near) < 3 or median(_nearest_distance(near, side(0.0, 3.5 * width, side.back))) - 1.0 / scale >= \
            share * width:
        return 0.0, side.closed[0]
    n_a = len(side(0.0, reach + span, side.s))
    step = max(int(scale), 1)  # side A about a pixel apart (its points are 1 / scale apart)
    a_pts, arc = side.closed[:n_a:step], side.s[:n_a:step]
    b_pts = side(0.0, reach + span + 2.0, side.back)
    if len(a_pts) < 4 or len(b_pts) < 2:
        return 0.0, side.closed[0]
    wide, j = _nearest(a_pts, b_pts)
    wide -= 1.0 / scale  # as ``_median_width``
    mids = 0.5 * (a_pts + b_pts[j])
    cos_turn = np.cos(np.radians(turn_deg))
    cap = int(np.searchsorted(arc, width))  # the protrusion's own end (a round cap's mid-points) left out
    for k in np.searchsorted(arc, np.arange(2.5 * width, min(reach, arc[-1] - span) + 1e-9, 0.5 * width)):
        if median(wide[:k]) >= share * width:  # the outline out to here is as wide as the body: no fibre
            break
        stop = int(np.searchsorted(arc, arc[k] + span, "right"))
        if stop - k < 3 or median(wide[k:stop]) * share > width:
            continue
        centre, axis, spread = _principal_line(mids[k:stop])
        if spread > 0.25 * width:  # the body bends or swells here: no line to leave
            continue
        chord = mids[cap] - mids[k]
        if abs(float(chord @ axis)) < cos_turn * max(float(np.linalg.norm(chord)), 1e-12):
            # the body ends where the mid-points leave its line by more than half a width
            rel = mids[:k] - centre
            off = np.flatnonzero(np.abs(rel[:, 0] * axis[1] - rel[:, 1] * axis[0]) > 0.5 * width)
            j = int(off[-1]) + 1 if len(off) else k
            return (float(arc[j]), mids[j]) if arc[j] >= 2.0 * width else (0.0, side.closed[0])
    return 0.0, side.closed[0]


def _principal_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre, unit direction, rms distance from the line) of the points' principal line (closed form)."""
    centre = pts.mean(axis=0)
    d = pts - centre
    sxx, syy, sxy = float((d[:, 0] ** 2).mean()), float((d[:, 1] ** 2).mean()), float((d[:, 0] * d[:, 1]).mean())
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    minor = 0.5 * (sxx + syy) - np.hypot(0.5 * (sxx - syy), sxy)
    return centre, np.array([np.cos(theta), np.sin(theta)]), float(np.sqrt(max(minor, 0.0)))


def fibre_end(closed: np.ndarray, s: np.ndarray, back: np.ndarray, half: float, width: float,
              ratio: float, reach: float | None = None, full: float = 0.0) -> tuple[float, np.ndarray]:
    """(arc, point) where a fibre sticking out of the tip joins the full-width thread; (0, tip) if none.

    Along side A within ``reach`` px of arc (default four widths) of the contour tip, the distance to
    side B is the local width. A thread end - round, flat or an oblique cut (corner angle above
    30 deg) - is at least ``ratio`` widths wide less than one width of arc from its tip; a frayed
    fibre stays narrower for longer. The join is the first side-A point after the last narrow one,
    and the reported point the mid-point between it and its nearest side-B point (the middle of
    the thread's end). ``full``: past a fibre, the join is the first point at least that wide (px; fibres
    fanning out of the end widen it gradually), within ``reach``.
    """
    # s ascends and back descends: both stretches are slices
    reach = 4.0 * width if reach is None else reach
    n_a = int(np.searchsorted(s, min(reach, half), "right"))
    b0 = int(np.searchsorted(-back, -min(reach + 2.0, half), "left"))
    a_pts, a_arc, b_pts = closed[:n_a], s[:n_a], closed[b0:]
    if len(a_pts) < 2 or len(b_pts) < 2:
        return 0.0, closed[0]
    wide = _nearest_distance(a_pts, b_pts)
    narrow = np.flatnonzero(wide < ratio * width)
    if len(narrow) == 0 or narrow[-1] + 1 >= len(a_pts) or a_arc[narrow[-1] + 1] <= width:
        return 0.0, closed[0]
    k = narrow[-1] + 1
    wider = k + np.flatnonzero(wide[k:] >= full)
    k = int(wider[0]) if len(wider) else k
    j = _nearest(a_pts[k:k + 1], b_pts)[1][0]
    return float(a_arc[k]), 0.5 * (a_pts[k] + b_pts[j])
