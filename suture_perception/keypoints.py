"""Key points of the thread in the left image (paper Sec. III-A, Algorithms 3 and 4, stop criteria).

* Algorithm 3, out-of-edge refinement (the grasp click): the contour point ``P_j`` nearest to the
  click inside the RoI (side ``keypoints.roi_size``), the line through click and ``P_j``, the other
  crossing ``P_k`` of that line with the thread's outlines nearest to ``P_j``; result
  ``(P_j + P_k) / 2``. ``P_j`` and ``P_k`` give the contour indices ``I_1``, ``I_2``.
* Algorithm 4, on-edge refinement: from a contour point ``P_i``, a line orthogonal to the
  direction from the last key point to ``P_i`` (``on_edge_direction = "paper"``) or to the local
  contour tangent (``"tangent"``, insensitive to the half-width offset of ``P_i``); its other
  crossing ``P_j`` with the outlines nearest to ``P_i``; result ``(P_i + P_j) / 2``.
  Crossings are found with subpixel interpolation on the outline polylines.
  A pair farther apart than ``max_width_ratio`` thread widths (a crossing, a junction with
  clutter) gives no key point.
* Planning: contour points every ``eta_2`` pixels of *arc length* from the contour tip (the paper's
  ``eta_2`` elements of a contour at original resolution; with upsampling the element count would
  change meaning, arc length does not). The walk goes round the outline in the direction that
  meets the grasp's crossings first; stop criterion ``|I_c - I_1| < eta_2`` or
  ``|I_c - I_2| < eta_2`` (in arc length). Key points: tip, refined points, grasp last.
* Self-intersecting thread (Fig. 14): when the thread's outline encloses another outline (the
  hole of a loop), the walk continues past the grasp round the rest of the outline and the new
  points (not already represented) form a second set, ``keypoints_extra``.
* ``profile_refine``: each key point is finally moved along the thread normal to the centroid of
  the black-hat darkness across the thread (subpixel; the binary mask is quantised).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .ccic import arc_length
from .errors import NotFoundError


@dataclass
class Crossing:
    t: float          # signed position along the line (px)
    point: np.ndarray  # (2,)
    ring: int          # which outline
    index: float       # fractional outline index


def _perp(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


def line_crossings(rings: list[np.ndarray], p: np.ndarray, d: np.ndarray, reach: float) -> list[Crossing]:
    """Crossings of the line ``p + t d`` (unit ``d``) with closed polylines, ``|t| <= reach``."""
    out: list[Crossing] = []
    for ri, pts in enumerate(rings):
        near = np.abs(pts - p).max(axis=1) <= reach + 2.0
        if not near.any():
            continue
        rel = pts - p
        h = d[0] * rel[:, 1] - d[1] * rel[:, 0]
        h_next = np.roll(h, -1)
        cand = np.flatnonzero(near & ((h == 0) | (h * h_next < 0)))
        for i in cand:
            j = (i + 1) % len(pts)
            f = 0.0 if h[i] == 0 else h[i] / (h[i] - h_next[i])
            x = pts[i] + f * (pts[j] - pts[i])
            t = float(np.dot(x - p, d))
            if abs(t) <= reach:
                out.append(Crossing(t, x, ri, i + f))
    return out


def _other_crossing(rings, p, d, exclude_t: float, max_gap: float, min_gap: float) -> Crossing | None:
    """Crossing nearest to ``exclude_t`` along the line, at least ``min_gap`` and at most ``max_gap`` from it."""
    best = None
    for c in line_crossings(rings, p, d, abs(exclude_t) + max_gap):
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


def out_of_edge_refinement(click: np.ndarray, rings: list[np.ndarray], width: float, params) -> GraspRefinement:
    """Algorithm 3 for a point off the contour (the grasp click); ``rings[0]`` is the thread's outline."""
    kp = params.keypoints
    main = rings[0]
    half = kp.roi_size / 2.0
    in_roi = np.abs(main - click).max(axis=1) <= half
    if not in_roi.any():
        raise NotFoundError("the thread does not pass through the RoI of the grasp click")
    idx = np.flatnonzero(in_roi)
    dist = np.linalg.norm(main[idx] - click, axis=1)
    j = int(idx[np.argmin(dist)])
    pj = main[j]
    v = pj - click
    if np.linalg.norm(v) < 1e-6:  # click exactly on the outline: use the outline normal
        v = _perp(main[(j + 2) % len(main)] - main[j - 2])
    d = v / np.linalg.norm(v)
    t_j = float(np.dot(pj - click, d))
    pk = _other_crossing(rings, click, d, t_j, kp.max_width_ratio * width, 0.5 * min(width, 2.0))
    if pk is None:
        raise NotFoundError("no opposite thread edge found at the grasp click")
    i2 = pk.index if pk.ring == 0 else None
    return GraspRefinement(0.5 * (pj + pk.point), float(j), i2, d)


def on_edge_refinement(rings: list[np.ndarray], index: int, last_keypoint: np.ndarray, width: float,
                       params) -> tuple[np.ndarray, np.ndarray, Crossing] | None:
    """Algorithm 4 at outline point ``rings[0][index]``; returns (point, unit normal, opposite crossing)."""
    kp = params.keypoints
    main = rings[0]
    pi = main[index]
    if kp.on_edge_direction == "paper":
        along = pi - last_keypoint
    else:
        step = max(int(round(len(main) / max(arc_length(main)[-1], 1.0) * 2.0)), 1)
        along = main[(index + step) % len(main)] - main[index - step]
    if np.linalg.norm(along) < 1e-9:
        return None
    n = _perp(along / np.linalg.norm(along))
    pj = _other_crossing(rings, pi, n, 0.0, kp.max_width_ratio * width, 0.5 * min(width, 2.0))
    if pj is None:
        return None
    return 0.5 * (pi + pj.point), n, pj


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


@dataclass
class KeyPoints:
    keypoints: np.ndarray        # (G, 2) tip first, grasp last
    extra: np.ndarray            # (M, 2) second set (self-intersection), may be empty
    grasp: np.ndarray            # (2,)
    i1: float
    i2: float | None
    reversed: bool               # True if the walk went backwards along the outline


def plan_keypoints(closed: np.ndarray, holes: list[np.ndarray], tip: np.ndarray, grasp_click: np.ndarray,
                   width: float, params, darkness: np.ndarray | None = None, origin=(0.0, 0.0),
                   threshold: float = 0.0) -> KeyPoints:
    """Key points from the tip to the grasp (stop criteria), plus the Fig. 14 second set."""
    kp = params.keypoints
    eta = float(kp.eta_2)
    grasp = out_of_edge_refinement(np.asarray(grasp_click, float), [closed] + holes, width, params)
    s = arc_length(closed)
    total = s[-1] + np.linalg.norm(closed[-1] - closed[0])

    def arc_at(index: float) -> float:
        i = int(np.floor(index)) % len(closed)
        f = index - np.floor(index)
        nxt = s[i + 1] if i + 1 < len(s) else total
        return s[i] + f * (nxt - s[i])

    stops = [arc_at(grasp.i1)] + ([arc_at(grasp.i2)] if grasp.i2 is not None else [])
    forward = min(stops)
    backward = total - max(stops)
    rev = backward < forward
    if rev:  # walk the other way: same outline, reversed, still starting at the tip
        closed = np.roll(closed[::-1], 1, axis=0)
        s = arc_length(closed)
        stops = [(total - a) % total for a in stops]
    rings = [closed] + holes

    pts, normals, arcs = [], [], []
    last = np.asarray(tip, float)
    a = eta
    while a < total - eta and not any(abs(a - st) < eta for st in stops):
        i = min(int(np.searchsorted(s, a)), len(closed) - 1)
        res = on_edge_refinement(rings, i, last, width, params)
        if res is not None:
            last = res[0]
            pts.append(res[0]); normals.append(res[1]); arcs.append(a)
        a += eta
    n_main = len(pts)
    extra_pts, extra_n = [], []
    big_holes = [h for h in holes if abs(cv2.contourArea(h.astype(np.float32))) > (2.0 * width) ** 2]
    if big_holes:  # Fig. 14: go on round the rest of the outline
        a = max(stops) + eta
        known = [np.asarray(tip, float), grasp.point] + pts
        while a < total - eta:
            i = min(int(np.searchsorted(s, a)), len(closed) - 1)
            res = on_edge_refinement(rings, i, last, width, params)
            if res is not None:
                last = res[0]
                if min(np.linalg.norm(np.array(known) - res[0], axis=1)) > 0.6 * eta:
                    extra_pts.append(res[0]); extra_n.append(res[1]); known.append(res[0])
            a += eta
    g_point = grasp.point
    if kp.profile_refine and darkness is not None:
        all_pts = np.array(pts + extra_pts + [g_point]).reshape(-1, 2)
        all_n = np.array(normals + extra_n + [grasp.normal]).reshape(-1, 2)
        ref = profile_centres(all_pts, all_n, darkness, np.asarray(origin, float), width, threshold)
        pts = list(ref[:n_main]); extra_pts = list(ref[n_main:-1]); g_point = ref[-1]
    key = np.array([np.asarray(tip, float)] + list(pts) + [g_point]).reshape(-1, 2)
    extra = np.array(extra_pts).reshape(-1, 2)
    return KeyPoints(key, extra, np.asarray(g_point, float), grasp.i1, grasp.i2, rev)
