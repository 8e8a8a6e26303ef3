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

from dataclasses import dataclass

import cv2
import numpy as np

from scipy.spatial import cKDTree
from .bends import centreline_samples, follow_bends, may_cut_bends
from .ccic_tip import median
from .grasp import GraspRefinement, on_edge_batch, on_edge_refinement, profile_centres, refine_grasp
from ..geometry.polyline import distance_to_polyline
from ..geometry.rings import Rings
from ..params import IpdicConfig, KeypointsConfig
from .centreline import _traced_sets, _within


def _walk(rings: Rings, indices: np.ndarray, last: np.ndarray, width: float, kp: KeypointsConfig
          ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Algorithm 4 at successive outline indices: (points, normals) of the valid refinements."""
    if kp.on_edge_direction == "tangent":
        mids, nrm, _, ok = on_edge_batch(rings, indices, width, kp)
        return list(mids[ok]), list(nrm[ok])
    pts, normals = [], []
    for i in indices:  # the paper's line depends on the previous key point: sequential
        res = on_edge_refinement(rings, int(i), last, width, kp)
        if res is not None:
            last = res[0]
            pts.append(res[0])
            normals.append(res[1])
    return pts, normals


def _behind_tip(pts: list, normals: list, tip: np.ndarray, tip_axis: np.ndarray | None, apex: np.ndarray,
                width: float) -> tuple[list, list]:
    """The outline walk's points without the leading ones that lie ahead of the centreline's end
    along the thread's axis (``tip_axis``, pointing out of the tip) when the outline's ``apex``, where
    the walk starts, is more than 1.5 widths from that end (``ccic_tip.centreline_tip`` puts it half a
    width behind the apex): a frayed tip's loose fibre ends there (``ccic_tip.fibre_end``), and the
    fibres are not the thread. Otherwise (a thread that curls back right after its tip) they stay."""
    if not _off_fibre(tip, tip_axis, apex, width):
        return pts, normals
    k = 0
    while k < len(pts) and float(np.dot(np.asarray(pts[k]) - tip, tip_axis)) > 0.0:
        k += 1
    return pts[k:], normals[k:]


def _off_fibre(tip: np.ndarray, tip_axis: np.ndarray | None, apex: np.ndarray, width: float) -> bool:
    """The centreline's end was taken off a frayed tip's loose fibre (``ccic_tip.fibre_end``): the outline's
    ``apex`` lies more than 1.5 widths from it (a plain end's is half a width beyond it)."""
    return tip_axis is not None and float(np.linalg.norm(np.asarray(apex, float) - tip)) > 1.5 * width


def _without_spurs(pts: list, normals: list, tip: np.ndarray, grasp: np.ndarray, width: float,
                   kp: KeypointsConfig) -> tuple[list, list]:
    """The outline walk's points without its spurs: where a vessel or fibre joins the thread's outline,
    the walk goes out along that side branch and back, its key points turning back by more than
    ``spur_turn_deg`` at the branch's end and retracing their own path (within ``spur_retrace_widths``
    widths, 1 px at least). The turning point and the run on either side of it that retraces the other
    side's path are dropped, and so is a point next to that run lying more than a width off the chord of
    its neighbours (the walk's point in the junction, beside the thread); a sharp bend of the thread itself
    retraces nothing and stays."""
    if kp.spur_turn_deg >= 180.0 or len(pts) < 2:
        return pts, normals
    path = np.vstack([np.asarray(tip, float)] + [np.asarray(p, float) for p in pts] + [np.asarray(grasp, float)])
    d = np.diff(path, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)))
    tol = max(float(kp.spur_retrace_widths) * width, 1.0)
    keep = np.ones(len(path), bool)
    for m in np.flatnonzero(turn > float(kp.spur_turn_deg)) + 1:  # the path's vertex turning back
        lo = hi = int(m)
        while lo - 1 > 0 and distance_to_polyline(path[lo - 1], path[m:]) < tol:
            lo -= 1
        while hi + 1 < len(path) - 1 and distance_to_polyline(path[hi + 1], path[:m + 1]) < tol:
            hi += 1
        if lo < m or hi > m:  # retraced: a side branch walked out and back
            keep[lo:hi + 1] = False
            for k in (lo - 1, hi + 1):
                _drop_off_chord(path, keep, k, width)
    kept = np.flatnonzero(keep[1:-1])
    return [pts[k] for k in kept], [normals[k] for k in kept]


def _drop_off_chord(path: np.ndarray, keep: np.ndarray, k: int, width: float) -> None:
    """Unmark ``path[k]`` (an inner vertex) when it lies more than ``width`` off the segment joining
    the nearest kept vertices on either side of it."""
    if not 0 < k < len(path) - 1 or not keep[k]:
        return
    before = np.flatnonzero(keep[:k])
    after = k + 1 + np.flatnonzero(keep[k + 1:])
    if len(before) and len(after) and distance_to_polyline(path[k], path[[before[-1], after[0]]]) > width:
        keep[k] = False


@dataclass
class KeyPoints:
    keypoints: np.ndarray        # (G, 2) tip first, grasp last
    extra: np.ndarray            # (M, 2) second set (self-intersection), may be empty
    grasp: np.ndarray            # (2,)
    i1: float
    i2: float | None
    reversed: bool               # True if the walk went backwards along the outline
    inserted: np.ndarray | None = None  # (G,) bool: a key point inserted at a tight bend (``bends``), optional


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
                   width: float, kp: KeypointsConfig, ip: IpdicConfig, darkness: np.ndarray | None = None,
                   origin=(0.0, 0.0),
                   threshold: float = 0.0, grasp: GraspRefinement | None = None,
                   tip_axis: np.ndarray | None = None) -> KeyPoints:
    """Key points from the tip to the grasp (stop criteria), plus the Fig. 14 second set.

    ``grasp``: a ``refine_grasp`` result for this outline, computed here when not given (its
    ``Rings`` are reused when they hold these outlines; ``ip`` is read only then, for ``refine_grasp``).
    ``tip_axis``: unit thread axis at the tip pointing out of it (``ccic_tip.centreline_tip``).

    When the outline encloses a loop (a hole larger than ``(2 w)^2``), the key points are not
    taken along the outline, which runs round the outside of the loop on one side and skips it
    on the other: the thread is traced from the tip through the crossing (``trace_centreline``)
    to the grasp, key points every ``eta_2`` of traced arc, and on from the grasp to the
    thread's other end for the second set (Fig. 14). If the trace misses the grasp, the outline
    walk is used, on the side that runs round a loop lying between the tip and the grasp
    (``_loop_side``).
    """
    eta = float(kp.eta_2)
    rings, grasp = _rings_for(closed, holes, grasp, grasp_click, width, kp, ip)
    rings, closed, s, total, stops, rev, big_holes = _walk_side(rings, holes, grasp, width)
    arcs, n_walk, walk_idx = _stop_arcs(s, total, stops, eta, len(closed))
    tip = np.asarray(tip, float)
    walked = None  # the outline walk (Alg. 4 up to the stop criteria): only when no trace replaces it
    extra_pts, extra_n = [], []
    traced = None
    bend_pts = []  # key points inserted at tight bends (``_with_bends``)
    if big_holes:  # a loop: the outline walk would skip it, follow the thread itself instead
        if tip_axis is not None:
            into = -np.asarray(tip_axis, float)
        else:
            walked = _walk(rings, walk_idx[:n_walk], tip, width, kp)
            into = walked[0][0] - tip if walked[0] else None
        if into is not None and np.linalg.norm(into) > 1e-9:
            # the centreline is about half as long as the outline round it, and about as long as
            # the side of the outline walked up to the grasp (its inner edge is shorter on bends)
            traced = _traced_sets(rings, tip, into, grasp.point, width, eta, 0.5 * total + 4.0 * eta,
                                  0.75 * min(stops), kp.trace_bridge_widths)
    if traced is not None:
        pts, normals, extra_pts, extra_n = traced
    else:
        pts, normals = walked if walked is not None else _walk(rings, walk_idx[:n_walk], tip, width, kp)
        pts, normals, bend_pts = _with_bends(pts, normals, rings, s, min(stops), tip, grasp.point, width, kp)
        pts, normals = _behind_tip(pts, normals, tip, tip_axis, closed[0], width)
        pts, normals = _without_spurs(pts, normals, tip, grasp.point, width, kp)
    inserted = np.array([False] + [any(p is q for q in bend_pts) for p in pts] + [False])
    if traced is None and big_holes:  # Fig. 14: go on round the rest of the outline
        _rest_of_outline(rings, walk_idx[(arcs > max(stops) + 0.5 * eta)], tip, grasp, pts, extra_pts, extra_n,
                         eta, width, kp)
    g_point = grasp.point
    if kp.profile_refine and darkness is not None:
        frayed = kp.frayed_body_width and _off_fibre(tip, tip_axis, closed[0], width)
        body = body_width(rings, walk_idx[:n_walk], width, kp, frayed)
        pts, extra_pts, g_point = _profile_refined(pts, normals, extra_pts, extra_n, grasp, darkness, origin,
                                                   width, threshold, kp, body)
    key = np.array([np.asarray(tip, float)] + list(pts) + [g_point]).reshape(-1, 2)
    extra = np.array(extra_pts).reshape(-1, 2)
    return KeyPoints(key, extra, np.asarray(g_point, float), grasp.i1, grasp.i2, rev, inserted)


def _with_bends(pts: list, normals: list, rings, s, end_arc: float, tip, grasp_point, width: float,
                kp: KeypointsConfig) -> tuple[list, list, list]:
    """The walk's points with those ``bends.follow_bends`` inserts at tight bends, and the inserted ones."""
    if not may_cut_bends(pts, tip, grasp_point, width, kp):  # no turn tight enough for a cut across a bend
        return pts, normals, []
    samples = centreline_samples(rings, s, end_arc, width, float(kp.eta_2), kp)
    walk_pts = {id(p) for p in pts}
    pts, normals = follow_bends(pts, normals, samples, tip, width, kp)
    return pts, normals, [p for p in pts if id(p) not in walk_pts]


def _rings_for(closed, holes, grasp, grasp_click, width, kp: KeypointsConfig, ip: IpdicConfig):
    """The outline and holes' ``Rings`` (the grasp's when it was refined on these outlines) and the
    grasp refinement (computed when not given)."""
    given = [closed] + list(holes)
    rings = grasp.rings if grasp is not None else None
    if rings is None or len(rings) != len(given) or not all(np.array_equal(a, b) for a, b in zip(given, rings)):
        rings = Rings(given)  # the grasp was refined on other outlines (or not at all)
    if grasp is None:
        grasp = refine_grasp(rings, grasp_click, width, kp, ip)
    return rings, grasp


def _walk_side(rings, holes, grasp, width):
    """Which way round the outline to walk (the shorter side to the grasp, or the one round a loop):
    (rings, closed, arc, closed length, stop arcs, reversed, holes large enough to be loops),
    the outline reversed (still from the tip) when walked the other way."""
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
    return rings, closed, s, total, stops, rev, big_holes


def _stop_arcs(s, total, stops, eta, n_closed):
    """Arcs every ``eta`` along the outline, how many precede the first stop, their outline indices."""
    arcs = np.arange(1, max(int(total // eta), 1) + 1) * eta
    arcs = arcs[arcs < total - eta]
    stopped = np.zeros(len(arcs), bool)
    for st in stops:  # stop criteria |I_c - I_1| < eta_2 or |I_c - I_2| < eta_2
        stopped |= np.abs(arcs - st) < eta
    n_walk = int(np.argmax(stopped)) if stopped.any() else len(arcs)
    walk_idx = np.minimum(np.searchsorted(s, arcs), n_closed - 1)
    return arcs, n_walk, walk_idx


def _rest_of_outline(rings, rest, tip, grasp, pts, extra_pts, extra_n, eta, width, kp: KeypointsConfig):
    """Fig. 14's second set: the outline walked on past the grasp (indices ``rest``), appended to
    ``extra_pts``/``extra_n`` where farther than 0.6 eta from every key point."""
    known = [tip, grasp.point] + pts
    for q, nq in zip(*_walk(rings, rest, pts[-1] if pts else tip, width, kp)):
        if min(np.linalg.norm(np.array(known) - q, axis=1)) > 0.6 * eta:
            extra_pts.append(q)
            extra_n.append(nq)
            known.append(q)


def body_width(rings: Rings, indices: np.ndarray, width: float, kp: KeypointsConfig, frayed: bool = False) -> float:
    """The thread body's width for centring the key points: the median Alg. 4 pair distance at the outline
    ``indices`` walked from the tip to the grasp, when ``keypoints.body_width_walk`` or ``frayed`` (the tip was
    taken off a loose fibre: ``keypoints.frayed_body_width``) and at least five pairs are valid, and when
    narrower than ``width`` (the width at the tip, which fibres splaying from a frayed tip widen: profiles that
    wide take in a neighbouring fibre or lint); else ``width``."""
    if not (kp.body_width_walk or frayed) or len(indices) < 5:
        return width
    _, _, gaps, ok = on_edge_batch(rings, indices, width, kp)
    gaps = gaps[ok & (gaps > 0.0)]
    return min(width, median(gaps)) if len(gaps) >= 5 else width


def _profile_refined(pts, normals, extra_pts, extra_n, grasp, darkness, origin, width, threshold, kp=None,
                     body=None):
    """Key points, second set and grasp moved onto the darkness profile's centres (``kp``: the key points
    of a thread lit on one side centred between its edges, ``lit_side``; not the grasp). ``body``: the width
    the key points' profiles scale with (``body_width``; default ``width``, the grasp's)."""
    body = width if body is None else body
    n_main = len(pts)
    g_point = grasp.point
    all_pts = np.array(pts + extra_pts + [g_point]).reshape(-1, 2)
    all_n = np.array(normals + extra_n + [grasp.normal]).reshape(-1, 2)
    origin = np.asarray(origin, float)
    # each point's profile on its own: the key points between tip and grasp with ``kp``, the grasp (its
    # click's foot stays on the centroid) without
    ref = np.vstack([profile_centres(all_pts[:-1], all_n[:-1], darkness, origin, body, threshold, lit=kp),
                     profile_centres(all_pts[-1:], all_n[-1:], darkness, origin, width, threshold)])
    pts = list(ref[:n_main])
    extra_pts = list(ref[n_main:-1])
    g_point = ref[-1]
    return pts, extra_pts, g_point
