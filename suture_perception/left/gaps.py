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

"""Gaps in the thread's contour: thread ends facing each other and the bridges across them, and the
tip followed across gaps too short to bridge (left and right image)."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from scipy.spatial import cKDTree

from .binarize import well_composed
from .ccic import angle_change, contour_boxes, orientation
from .ccic_tip import _nearest_distance
from ..geometry.polyline import arc_length, closed_length
from ..params import CcicConfig, ContourConfig, KeypointsConfig
from .contour import three_layer_contour, trace_contours


@dataclass
class ThreadEnd:
    """An end cap of a mask outline: where a thread piece stops (its tip, its far end, or a gap)."""

    contour: int        # index of the outline in the list searched
    apex: np.ndarray    # (2,) the middle of the cap
    axis: np.ndarray    # (2,) unit, out of the end, from the midpoint of its two sides
    width: float        # distance of the two sides ``step`` px of arc from the apex
    sides: np.ndarray   # (2, 2) those two side points


def thread_ends(contour: np.ndarray, index: int, step: float, min_angle: float, max_ends: int) -> list[ThreadEnd]:
    """End caps of a closed outline: convex turns (Eq. 5 over chords of ``step`` px of arc) of at
    least ``min_angle`` rad, each at the middle of its run of angles within 90 % of its peak, peaks
    more than ``step`` of arc apart; at most ``max_ends`` (``keypoints.bridge_max_ends``: a thread
    piece has two, a clutter outline is no piece to follow)."""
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
    while free.any() and len(out) < max_ends:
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


def facing_ends(ends: list[ThreadEnd], max_widths: float, max_angle: float, max_ratio: float,
                short: tuple[np.ndarray, float] | None = None) -> list[tuple[ThreadEnd, ThreadEnd]]:
    """Pairs of ends of different outlines that continue each other across a gap: at most
    ``max_widths`` of their mean width apart, each one's axis within ``max_angle`` (rad) of the
    direction to the other, widths within ``max_ratio`` (``keypoints.bridge_width_ratio``) of each
    other. Nearest pairs first, each end in one pair at most.

    ``short`` ``(centre, half)`` (the left image: the tip click and half the CCIC RoI): ends within
    ``half`` (either coordinate) of ``centre`` and closer than the wider one's width (a glint lying
    obliquely or along a thread core: both sides taper, and the direction between the apexes is
    mostly across the thread) pair without the width ratio, their axes within ``max_angle`` of
    opposite directions instead of towards each other. Only near the tip click, where the thread's
    free end is looked for: elsewhere it joined the thread to the ends of vessels beside it."""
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
    close = dist <= np.maximum(wi, wj)
    if short is None:
        close[:] = False
    else:
        near = np.all(np.abs(P - np.asarray(short[0], float)) <= short[1], axis=1)
        close &= near[i] & near[j]
    ok &= (np.maximum(wi, wj) <= max_ratio * np.minimum(wi, wj)) | close
    facing = (np.einsum("ij,ij->i", u, A[i]) >= cos) & (np.einsum("ij,ij->i", -u, A[j]) >= cos)
    ok &= facing | (close & (np.einsum("ij,ij->i", A[i], A[j]) <= -cos))
    pairs, used = [], set()
    for k in np.flatnonzero(ok)[np.argsort(dist[ok], kind="stable")]:
        if i[k] not in used and j[k] not in used:
            pairs.append((ends[i[k]], ends[j[k]]))
            used.update((int(i[k]), int(j[k])))
    return pairs


def bridge_gaps(band, contours: list[np.ndarray], kp: KeypointsConfig, ccic: CcicConfig, contour: ContourConfig,
                gaps: list | None = None, short: tuple[np.ndarray, float] | None = None, ragged: bool = False
                ) -> tuple[object, list[np.ndarray]]:
    """Follow the thread across short gaps of its mask (a specular glint, a light fibre across it,
    a short occlusion): end caps of different outlines of the band (spanning at least ``2 ccic.eta_1``) that
    face each other within
    ``keypoints.bridge_widths`` of their width (``facing_ends``) are joined in the mask by the convex
    hull of their apexes and side points, and the outlines traced again (``contour.max_iterations``, ``min_outline``).
    Returns ``(band, contours)``, the same objects when there is nothing to bridge. ``gaps``: a list
    that receives each bridged gap as ``(apex, apex)`` (2, 2) in original pixels (no image measurement
    inside). ``short``: see ``facing_ends`` (the left image's mask; on the right it broke the match of a real pair).
    ``ragged``: also an end cap facing another outline whose own end a glint cut too raggedly for a cap
    (``_ends_facing_pieces``; the left image: on the right it joined real pairs' threads to clutter), none
    within ``short``'s box (the tip's end: ``tip_across_gaps`` follows it on the tip click's evidence)."""
    if kp.bridge_widths <= 0 or len(contours) < 2:
        return band, contours
    step = float(ccic.eta_1)
    box = contour_boxes(contours)
    long = np.flatnonzero(np.max(box[:, 2:] - box[:, :2], axis=1) >= 2.0 * step)  # clutter specks: no piece to follow
    ends = [e for i in long
            for e in thread_ends(contours[i], int(i), step, np.radians(kp.bridge_end_angle), kp.bridge_max_ends)]
    pairs = facing_ends(ends, kp.bridge_widths, np.radians(kp.bridge_angle), kp.bridge_width_ratio, short=short)
    used = {id(e) for pair in pairs for e in pair}
    if short is not None:  # the tip's own end: its pieces beyond are followed on the tip click's evidence only
        used |= {id(e) for e in ends if np.all(np.abs(e.apex - np.asarray(short[0], float)) <= short[1])}
    pieces = _ends_facing_pieces([e for e in ends if id(e) not in used], [contours[i] for i in long], long,
                                 box[long], kp, step, band) if ragged else []
    if not pairs and not pieces:
        return band, contours
    mask = band.mask.copy()
    origin = np.array([band.x0, band.y0], float)
    hulls = [(np.vstack([a.sides, a.apex, b.sides, b.apex]), a.apex, b.apex) for a, b in pairs] + pieces
    for pts, apex_a, apex_b in hulls:
        px = np.round(((pts - origin + 0.5) * band.scale - 0.5) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, cv2.convexHull(px), 1, cv2.LINE_8, 4)
        if gaps is not None:
            gaps.append(np.vstack([apex_a, apex_b]))
    well_composed(mask)
    band = replace(band, mask=mask)
    thin = three_layer_contour(mask, contour.max_iterations)
    return band, [band.to_original(c) for c in trace_contours(thin, contour.min_outline)]


def _ends_facing_pieces(ends: list[ThreadEnd], outlines: list[np.ndarray], index: np.ndarray, boxes: np.ndarray,
                        kp: KeypointsConfig, step: float, band) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """End caps (``ends``, unpaired) facing the body of another outline across a gap, where that outline's
    own end is too ragged for a cap (a glint cut it obliquely: ``thread_ends`` sees two shallow corners):
    the other outline (``outlines``, their indices ``index`` among the band's, ``boxes`` their bounding boxes:
    only those within reach are searched) comes within
    ``keypoints.bridge_widths`` of the end's width of its apex, the direction to its nearest point lies
    within ``keypoints.bridge_angle`` of the end's axis, at least 80 % of its points within three widths
    of that point lie in that cone too and farther on, and their principal direction lies within that
    angle of the axis (``_runs_along``: the piece continues the thread, not a vessel or the thread's own
    body running across in front of a clutter blob's end), and that point lies within two widths of a
    ragged end of the outline (a convex turn of half ``keypoints.bridge_end_angle`` over chords of ``step``:
    end to end, never end to body), and the gap between them is light (``_light_gap``: a glint or a light
    fibre over the thread; between touching outlines of clutter the darkness stays near the threshold).
    Returns each bridge's points to join (the cap's sides and apex, the outline's points within a width of
    its nearest point) and the two ends, as ``bridge_gaps``."""
    out = []
    cos = np.cos(np.radians(kp.bridge_angle))
    for e in ends:
        w = max(e.width, 1.0)
        off = np.maximum(np.maximum(boxes[:, :2] - e.apex, e.apex - boxes[:, 2:]), 0.0)
        for n in np.flatnonzero(np.hypot(off[:, 0], off[:, 1]) <= kp.bridge_widths * w):
            k, c = index[n], outlines[n]
            if k == e.contour:
                continue
            v = c - e.apex
            d = np.hypot(v[:, 0], v[:, 1])
            j = int(np.argmin(d))
            if d[j] > kp.bridge_widths * w or v[j] @ e.axis < cos * d[j]:
                continue
            from_j = np.hypot(*(c - c[j]).T)
            local = from_j <= 3.0 * w
            ahead = (v[local] @ e.axis >= cos * d[local]) & (d[local] >= d[j])
            if (np.mean(ahead) >= 0.8 and _light_gap(band, e.apex, c[j]) and _runs_along(c[local], e.axis, cos)
                    and _near_ragged_end(c, j, w, kp, step)):
                near = c[from_j <= w]
                out.append((np.vstack([e.sides, e.apex, near]), e.apex, c[j]))
                break
    return out


def _light_gap(band, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the darkness ``r`` of ``band`` stays below half its threshold on the inner three fifths of
    the segment ``a``-``b`` (original pixels; nearest pixel)."""
    t = np.linspace(0.2, 0.8, 7)[:, None]
    q = np.round(a + t * (b - a) - [band.x0, band.y0]).astype(int)
    h, w = band.darkness.shape
    if not np.all((q >= 0) & (q < [w, h])):
        return False
    return bool(np.max(band.darkness[q[:, 1], q[:, 0]]) < 0.5 * band.threshold)


def _near_ragged_end(outline: np.ndarray, j: int, width: float, kp: KeypointsConfig, step: float) -> bool:
    """Whether ``outline[j]`` lies within two ``width`` of an end of ``outline`` that turns by at least half
    ``keypoints.bridge_end_angle`` over chords of ``step`` (``thread_ends``)."""
    ends = thread_ends(outline, 0, step, np.radians(0.5 * kp.bridge_end_angle), kp.bridge_max_ends)
    return any(float(np.hypot(*(e.apex - outline[j]))) <= 2.0 * width for e in ends)


def _runs_along(points: np.ndarray, axis: np.ndarray, cos: float) -> bool:
    """Whether the principal direction of ``points`` (an outline's stretch) lies within ``arccos(cos)`` of
    ``axis``: a piece continuing the thread, not one running across in front of its end."""
    if len(points) < 3:
        return False
    _, sv, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    return bool(sv[0] > sv[1] and abs(float(vt[0] @ axis)) >= cos)


def _blob_width(outline: np.ndarray) -> float:
    """Width of an elongated blob from its outline: the rectangle of the same area and perimeter."""
    c = outline.astype(np.float32).reshape(-1, 1, 2)
    area, half = abs(cv2.contourArea(c)), 0.5 * cv2.arcLength(c, True)
    return 0.5 * (half - np.sqrt(max(half * half - 4.0 * area, 0.0)))


def tip_across_gaps(tip: np.ndarray, closed: np.ndarray, width: float, contours: list[np.ndarray], boxes: np.ndarray,
                    index: int, scale: int, kp: KeypointsConfig, ccic: CcicConfig, click: np.ndarray | None = None
                    ) -> np.ndarray:
    """The centreline tip ``tip`` of the outline ``closed`` (from its contour tip; ``contours[index]``)
    moved to the end of the band's other outlines (``boxes``: their ``ccic.contour_boxes``) that
    continue the thread beyond it across short gaps (glints of a pixel or two cut off the last pixels
    of a thin thread): a piece counts when it is too short for ``bridge_gaps`` (spans less than
    ``2 ccic.eta_1``), is no loose fibre (at least ``ccic.fibre_ratio`` widths wide, ``_blob_width``),
    comes within ``keypoints.bridge_widths`` widths of the outline's end (its last three widths of arc
    on either side of the tip), lies nearer to that end than to the rest of the outline (off the end,
    not beside the thread) and has its centre within ``keypoints.bridge_angle`` of the thread's axis
    there (from the outline two to five widths in; a fibre fanning out of a frayed end does not). The
    new tip lies on the piece's mid-line, as far in from its end as the centreline tip is from the
    outline's (``ccic.tip_offset``); pieces beyond it are followed the same way, up to
    ``keypoints.bridge_tip_pieces`` (a run of glints at a thread's end). ``click``: the tip click
    (left image), evidence for where the tip is: a piece that would take the tip farther from it is
    not followed (a vessel or a strand beyond the end while the click points at the end itself)."""
    if kp.bridge_widths <= 0 or len(contours) < 2:
        return tip
    w = max(float(width), 1.0)
    inset = 0.5 / scale + ccic.tip_offset * w
    reach, span = kp.bridge_widths * w + inset, 2.0 * float(ccic.eta_1)
    window = kp.bridge_tip_pieces * (reach + span)  # how far the pieces followed can reach
    short = np.max(boxes[:, 2:] - boxes[:, :2], axis=1) < span
    short &= np.all((boxes[:, :2] - window <= tip) & (tip <= boxes[:, 2:] + window), axis=1)
    short[index] = False
    pieces = [contours[i] for i in np.flatnonzero(short) if _blob_width(contours[i]) >= ccic.fibre_ratio * w]
    s = arc_length(closed)
    from_tip = np.minimum(s, closed_length(closed, s) - s)
    at_end = from_tip <= 3.0 * w
    end, body = closed[at_end], closed[~at_end]
    inner = closed[(from_tip >= 2.0 * w) & (from_tip <= 5.0 * w)]
    axis = tip - (inner.mean(axis=0) if len(inner) else closed.mean(axis=0))  # out of the end
    cos = np.cos(np.radians(kp.bridge_angle))
    for _ in range(min(len(pieces), kp.bridge_tip_pieces)):
        gaps = []
        for i, piece in enumerate(pieces):
            gap, way = float(_nearest_distance(piece, end).min()), piece.mean(axis=0) - tip
            if (gap <= reach and way @ axis >= cos * np.hypot(*way) * np.hypot(*axis)
                    and (not len(body) or _nearest_distance(piece, body).min() > gap)):
                gaps.append((gap, i))
        if not gaps:
            return tip
        piece = pieces.pop(min(gaps)[1])
        axis = piece.mean(axis=0) - tip
        axis /= max(float(np.hypot(axis[0], axis[1])), 1e-9)
        along, across = (piece - tip) @ axis, (piece - tip) @ np.array([-axis[1], axis[0]])
        far = float(along.max())
        new = tip + (far - inset) * axis + float(np.mean(across[along >= far - w])) * np.array([-axis[1], axis[0]])
        if click is not None and np.hypot(*(new - click)) > np.hypot(*(tip - click)):
            return tip
        tip = new
        body, end = np.vstack([body, end]), piece
    return tip
