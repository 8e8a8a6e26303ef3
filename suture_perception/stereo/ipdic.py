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

"""IPdIC: right-image tip (paper III-B, Eq. 8-9) and iterative key point matching (III-C).

Geometry primitives (this part needs nothing but numpy):

* ``affine_from_pairs`` - the affine map left -> right fixed by three point pairs
  (Eq. 10-12 and the Corollary: a plane through three 3D points projects to both
  views related by one 2x3 affine transform).
* ``max_virtual_triangle`` - Update 1, Eq. 13: for the current
  key point pair W_k, the two virtual points V_i, V_j whose triangles with W_k have
  the largest product of (signed, doubled) areas in both images.

Right-image tip (``find_right_tip``, III-B): the left tip's epipolar curve (Eq. 8; the
distorted curve in original right pixels, over the working volume of the virtual points first
and, when no candidate there matches, over the other depths at which the two views overlap:
``StereoGeometry.search_stages``; a match there needs ``min_correlation_beyond``) is walked by
a sliding window of side ``search_window_px``. Only windows
where the curve passes dark thin structure (the binarisation's darkness above the left
thread's threshold within ``tip_epipolar_px`` of the curve) are evaluated, with the CCIC
machinery of the left image (``binarize``, three-layer contour, RoI candidates with Eq. 5-7
validity, closure, centreline tip). Each candidate whose tip lies within ``tip_epipolar_px``
of the curve is compared with the left thread by Eq. 9, the Pearson correlation of two
*contour signatures*: the closed contour from its tip, ``corr_arc_px`` of arc length on
either side, resampled at ``corr_samples`` equal arc steps per side, as (u, v) coordinates
(both contours oriented the same way by their signed area). Eq. 9 with vector points is
``sum (p_r - mean_r).(p_l - mean_l) / sqrt(sum|p_r - mean_r|^2 sum|p_l - mean_l|^2)``:
invariant to the disparity shift and to small scale changes, sensitive to shape.
The best candidate (>= ``min_correlation``) is the right thread; with ``snap_tip`` its
centreline tip is moved onto the epipolar curve (the true tip lies on it).

Key points (``match_ipdic``, III-C): W_1 = (left tip, right tip); for each next left key
point the plane of the current pair and the two virtual points of Update 1 gives the
affine map (Eq. 12) that predicts its right point; Update 2 refines it onto the right
thread's centreline with Algorithm 3 (prediction > ``update_distance_px`` from the
contour) or Algorithm 4 (on the contour), both from ``keypoints.py``; the refined pair is
the next W_k. ``variant = "paper"`` is exactly that. ``variant = "epipolar"`` (default)
adds these changes, because the paper's prediction error along the thread turns into
depth error after triangulation and accumulates from step to step:

1. the prediction is projected onto the left key point's epipolar line;
2. the nearest centreline crossing of that line with the right thread (chord midpoints
   of the outlines, ``baseline.ThreadOutline``) within ``snap_radius_widths`` thread
   widths of the prediction is taken as the right key point; only when there is none does
   Update 2 run (and its result is slid onto the line the same way if possible); matched
   points are finally refined to subpixel: the local centreline (three samples centred on
   the darkness profile across the thread, ``keypoints.profile_centres``) is intersected
   with the epipolar line;
3. a right key point still farther than ``max_epipolar_px`` from its line is dropped
   instead of corrupting the next plane (the iteration goes on from the prediction).

``triangle_plane = "virtual"`` takes the ``triangle_k`` V^C points nearest in 3D to the
triangulated current pair and uses them as they are (the paper's reading; V^C is a grid of
depth layers ~25 mm apart, so the plane through the key point and two points of a layer is
tilted and the prediction biased by a fraction of a pixel per step, which accumulates along
the thread). ``"anchor"`` (default) chooses among the ``triangle_k`` nearest in the left image
and slides them along their left viewing rays to the current pair's depth, so the virtual
plane is parallel to the image plane through the key point. Both use Eq. 13 to pick the pair.
With ``interpolate_depth`` (epipolar variant), key points whose epipolar line runs along the
thread (no usable crossing, depth locally unobservable) or that were dropped get their depth
interpolated linearly in left arc length between the crossing-matched key points (held
constant beyond the outermost ones) and their right point is re-projected from that depth,
instead of keeping the drifting prediction. A crossing is not used where the left thread meets
the key point's epipolar line at less than ``min_crossing_angle`` (``crossing_angles``): there an
error across the thread (outline jaggedness, a line grazing one side) moves the crossing
``1 / sin(angle)`` times as far along the line, e.g. a thread lying along the baseline.

Speed: the right image's darkness (``binarize.ImageDarkness``) is computed only on the
epipolar curve's bounding box and on one crop, the union of the left band shifted to each
sliding window (``_search_crop``): all windows are binarised on it (``_window_band``), and a window inside an
already traced band reuses it. In the matching loop everything that does not depend on the
previous right key point is computed for all key points at once (the centreline crossings of
every epipolar line - found through the pencil of epipolar lines, ``ThreadOutline.chords_of_lines``
-, the virtual point neighbours of every anchor and their left-image triangle terms). The
iteration itself stays sequential in effect: in the epipolar variant the remaining steps are
evaluated in one batch from guessed anchors, and only the leading steps whose anchor turned out
right are kept (the same results as one step after the other, in a few passes instead of G).
The undistorted right outlines and their search structures are kept on the ``RightThread`` for
the second key point set of a self-crossing thread.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.camera import distort
from ..geometry.outline import ThreadOutline
from ..geometry.calibration import StereoCalibration
from ..errors import NotFoundError
from ..geometry.rings import Rings
from ..left.grasp import on_edge_refinement, out_of_edge_refinement
from .right_tip import RightThread
from .rig_geometry import StereoGeometry, stereo_geometry
from .affine import _affine_points, _foot_on_line, _triangle_terms
from .depth_fill import (_centreline_on_lines, _depths_of_pairs, _interpolated_right, _ray_scales, _undistort_rings,
                         crossing_angles)
from .far_end import _thread_arc, far_end_pair


# ---------------------------------------------------------------------------------------
# III-C: iterative key point matching


class StepKind(Enum):
    """The update that placed a right key point."""

    START = "start"        # the right tip
    EPIPOLAR = "epipolar"  # the centreline crossing of its epipolar line nearest the prediction
    ALG3 = "alg3"          # Update 2 off the contour: Algorithm 3 (out-of-edge refinement)
    ALG4 = "alg4"          # Update 2 on the contour: Algorithm 4 (on-edge refinement)


@dataclass(frozen=True)
class MatchStep:
    """How one right key point was found; ``str`` gives its short form (``"alg3-failed+epipolar"``)."""

    kind: StepKind
    failed: bool = False   # Algorithm 3/4 found nothing: the prediction stands
    snapped: bool = False  # then slid onto the nearest centreline crossing (epipolar variant)
    dropped: bool = False  # off its epipolar line: not matched
    depth: bool = False    # its depth interpolated from its neighbours instead

    @property
    def on_crossing(self) -> bool:
        """Placed on a centreline crossing of its epipolar line."""
        return self.kind is StepKind.EPIPOLAR or self.snapped

    def __str__(self) -> str:
        flags = (("-failed", self.failed), ("+epipolar", self.snapped), ("+dropped", self.dropped),
                 ("+depth", self.depth))
        return self.kind.value + "".join(text for text, on in flags if on)


@dataclass
class KeypointMatch:
    """Right key points (original pixels, NaN where dropped) and how each one was found."""

    keypoints: np.ndarray      # (G, 2)
    predicted: np.ndarray      # (G, 2) affine predictions (Eq. 12), tip: the right tip
    steps: list                # per key point, a MatchStep


def match_ipdic(calib: StereoCalibration, keypoints_left: np.ndarray, thread: RightThread, params,
                geometry: StereoGeometry | None = None, start_right: np.ndarray | None = None,
                left=None) -> KeypointMatch:
    """III-C: right key points for the left ones (tip first), Updates 1-2 (see module docstring).

    The loop runs on undistorted pixels (the right outlines are undistorted once); Algorithms 3
    and 4 of ``keypoints.py`` are applied to the undistorted outlines. In the epipolar variant a
    centreline crossing of the epipolar line within ``snap_radius_widths`` of the prediction is
    taken directly (it already is a centreline point on the line); Update 2 runs when there is
    none, and its result is slid onto the line the same way. ``start_right`` is the right
    point of the first left key point (default: the right tip; the grasp for the second set
    of a self-crossing thread). ``left`` (the ``LeftDetection``) lets the depth interpolation
    use the thread's far end as a second anchor beyond the grasp (``far_end_pair``).
    """
    ip = params.ipdic
    geometry = geometry or stereo_geometry(calib, ip)
    epi = ip.variant == "epipolar"
    kl = np.asarray(keypoints_left, dtype=float)
    g = len(kl)
    kl_u = calib.left.undistort(kl)
    lines = calib.epipolar_lines_undistorted(kl_u)
    # per-thread data, shared by the calls for both key point sets of a self-crossing thread
    lazy = thread.cache.setdefault(id(calib), {})
    if "rings" not in lazy:
        lazy["rings"] = _undistort_rings(calib.right, [thread.contour] + list(thread.holes))
        lazy["outline"] = ThreadOutline(lazy["rings"])
    rings_u = lazy["rings"]
    near_tip_arc = 3.0 * params.keypoints.eta_2
    width = float(thread.width)
    snap = ip.snap_radius_widths * width
    max_chord = ip.max_chord_widths * width
    out_u = np.full((g, 2), np.nan)
    pred_u_all = np.full((g, 2), np.nan)
    start = thread.tip if start_right is None else np.asarray(start_right, dtype=float).reshape(2)
    out_u[0] = pred_u_all[0] = calib.right.undistort(start.reshape(1, 2))[0]
    steps = [MatchStep(StepKind.START)]
    snapped = np.zeros(g, bool)
    tangents = np.zeros((g, 2))
    n_tri = int(min(ip.triangle_k, len(geometry.vp)))
    anchor_plane = ip.triangle_plane == "anchor"
    k_inv = (np.linalg.inv(calib.left.K), np.linalg.inv(calib.right.K))
    if anchor_plane and g > 1:
        # the anchor of step k is always left key point k - 1 (matched or dropped): its virtual
        # point neighbours in the left image and their left-image triangle terms, in one batch
        idx_all = np.asarray(geometry.vp.tree.query(kl[:-1], k=n_tri)[1]).reshape(g - 1, n_tri)
        vl_all = geometry.vp_left_u[idx_all]
        left_terms = _triangle_terms(kl_u[:-1], vl_all, ip.min_triangle_shape)
        # right pixels of the neighbours at depth z: (z * proj + q)[:2] / (z * proj + q)[2]
        proj_all = (geometry.rays[idx_all] @ calib.R.T) @ calib.right.K.T
        q_right = calib.right.K @ calib.T
        # the anchors' left rays, for their depths (``_depths_of_pairs``) in every pass
        rays_anchor = kl_u[:-1] @ k_inv[0][:, :2].T + k_inv[0][:, 2]
        rot_anchor = rays_anchor @ calib.R.T

        def anchor_depths(a: np.ndarray, xr: np.ndarray) -> np.ndarray:
            """``_depths_of_pairs(calib, kl_u[a], xr)[:, 2]`` with the anchors' rays precomputed."""
            return rays_anchor[a, 2] * _ray_scales(calib, rot_anchor[a], xr, k_inv[1])

    def predict(ks: np.ndarray, anchor_r: np.ndarray) -> np.ndarray:
        """Update 1 and Eq. 12 for the steps ``ks`` from the right points ``anchor_r`` (n, 2) of
        their anchors (left key points ``ks - 1``), batched: the right key point predictions (on
        the epipolar line in the epipolar variant)."""
        a = ks - 1
        anchor_l = kl_u[a]
        if anchor_plane:  # nearest in the left image, slid along their rays to the anchor depth
            x = proj_all[a] * anchor_depths(a, anchor_r)[:, None, None] + q_right
            vl, vr = vl_all[a], x[..., :2] / x[..., 2:]
            cl, okl = left_terms[0][a], left_terms[1][a]
        else:  # the virtual points nearest to the current key point in 3D, as they are
            near = geometry.vp.tree_3d.query(_depths_of_pairs(calib, anchor_l, anchor_r, k_inv), k=n_tri)[1]
            near = np.asarray(near).reshape(len(ks), n_tri)
            vl, vr = geometry.vp_left_u[near], geometry.vp_right_u[near]
            cl, okl = _triangle_terms(anchor_l, vl, ip.min_triangle_shape)
        cr, okr = _triangle_terms(anchor_r, vr, ip.min_triangle_shape)
        alpha = cl * cr
        scored = np.where(okl & okr & (alpha > 0), alpha, -np.inf).reshape(len(ks), -1)
        best = np.argmax(scored, axis=1)  # Eq. 13; alpha is symmetric, the first maximum has i < j
        i, j = np.divmod(best, n_tri)
        rows = np.arange(len(ks))
        # Eq. 12: the affine of the virtual plane (its triangles passed the collinearity test)
        with np.errstate(divide="ignore", invalid="ignore"):  # rows without a triangle: replaced below
            pred = _affine_points((anchor_l, vl[rows, i], vl[rows, j]), (anchor_r, vr[rows, i], vr[rows, j]), kl_u[ks])
        none = ~np.isfinite(scored[rows, best])  # no admissible triangle (degenerate V^C): keep the disparity
        if none.any():
            pred[none] = kl_u[ks[none]] + (anchor_r[none] - anchor_l[none])
        return _foot_on_line(pred, lines[ks]) if epi else pred

    if epi:  # the centreline crossings of every key point's epipolar line, computed in one batch
        chords = lazy["outline"].chords_of_lines(lines, max_chord, calib.epipole_right)
        shallow = crossing_angles(calib, kl_u) < np.radians(ip.min_crossing_angle)
        chords = [np.zeros((0, 2)) if flat else c for c, flat in zip(chords, shallow)]
        chord_pts = np.vstack(chords)
        chord_bounds = np.cumsum([0] + [len(c) for c in chords])
        chord_line = np.repeat(np.arange(g), np.diff(chord_bounds))

    def nearest_crossings(k0: int, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For steps ``k0 .. k0 + n - 1`` (``pred`` (n, 2) their predictions): the centreline crossing
        of each epipolar line nearest to its prediction (NaN if none) and whether it lies within the
        snap radius."""
        sel = slice(chord_bounds[k0], chord_bounds[k0 + len(pred)])
        if sel.start == sel.stop:  # no crossings on these lines (e.g. along the thread)
            return np.full_like(pred, np.nan), np.zeros(len(pred), bool)
        c, own = chord_pts[sel], chord_line[sel] - k0
        dist = np.hypot(c[:, 0] - pred[own, 0], c[:, 1] - pred[own, 1])
        order = np.lexsort((dist, own))  # per line by distance; stable: ties keep the first
        first = order[np.concatenate([[True], own[order][1:] != own[order][:-1]])] if len(order) else order
        point = np.full_like(pred, np.nan)
        ok = np.zeros(len(pred), bool)
        point[own[first]] = c[first]
        ok[own[first]] = dist[first] <= snap
        return point, ok

    def update2_rings(which: str) -> Rings:
        """``keypoints.Rings`` for Algorithms 3/4, built on first use. Algorithm 3 ignores outline
        points near the outline's start (the tip, for the grasp click); near the tip the same
        outline started at its far side ("far") is used instead."""
        if which not in lazy:
            main = rings_u[0] if which == "tip" else np.roll(rings_u[0], -(len(rings_u[0]) // 2), axis=0)
            lazy[which] = Rings([main] + rings_u[1:])
        return lazy[which]

    def update2(k: int, pred: np.ndarray, last_r: np.ndarray) -> tuple[np.ndarray, MatchStep]:
        """Update 2 for step ``k``: Algorithm 3 off the contour, Algorithm 4 on it (the prediction
        when both fail); in the epipolar variant slid onto the nearest crossing where there is one."""
        tip = update2_rings("tip")
        n = len(tip[0])
        # nearest main outline point: a tree when every step runs Update 2
        if epi:  # a few queries per thread: cheaper without one (contiguous coordinate columns)
            d2 = (tip.x[:n] - pred[0]) ** 2 + (tip.y[:n] - pred[1]) ** 2
            near = int(np.argmin(d2))
            dist = float(np.sqrt(d2[near]))
        else:
            if "tree" not in lazy:
                lazy["tree"] = cKDTree(tip[0])
            dist, near = lazy["tree"].query(pred)
        if dist > ip.update_distance_px:
            kind = StepKind.ALG3
            a = tip.arc[int(near)]
            use = update2_rings("far") if min(a, tip.arc[-1] - a) < near_tip_arc else tip
            try:
                point = out_of_edge_refinement(pred, use, width, params).point
            except NotFoundError:
                point = None
        else:
            kind = StepKind.ALG4
            res = on_edge_refinement(tip, int(near), last_r, width, params)
            point = None if res is None else res[0]
        failed, snapped = point is None, False
        if failed:
            point = pred
        if epi:
            c, ok = nearest_crossings(k, point[None])
            if ok[0]:
                point, snapped = c[0], True
        return point, MatchStep(kind, failed=failed, snapped=snapped)

    # The iteration W_k -> W_{k+1} (Update 1, Eq. 12, Update 2). In the epipolar variant most steps
    # end on a centreline crossing, a discrete choice: all remaining steps are evaluated at once
    # from guessed anchors (the previous pass's crossings, at first those nearest to the tip's
    # disparity, else the disparity of the closest guess before); the leading
    # steps whose anchors were right are final, exactly as if run one by one. A step that needs
    # more (Update 2, or a drop) runs on its own; ``variant = "paper"`` runs every step on its own.
    anchor = np.full((g, 2), np.nan)  # the right point each step goes on from (matched or predicted)
    anchor[0] = last_r = out_u[0]
    crossing = np.zeros(g, bool)  # anchor[k] (k not final yet) is a crossing from the last pass
    if epi:  # first guesses: the crossings nearest to the tip's disparity
        first, crossing[:] = nearest_crossings(0, kl_u + (out_u[0] - kl_u[0]))
        anchor[1:][crossing[1:]] = first[1:][crossing[1:]]
        # a step's prediction depends only on its anchor's right point: kept from pass to pass
        pred_of, pred_from = np.full((g, 2), np.nan), np.full((g, 2), np.nan)
    k = 1
    while k < g:
        if epi:
            # all remaining steps, or only step k when the last pass found no crossing for it either
            ks = np.arange(k, g if crossing[k] else k + 1)
            if len(ks) > 1:  # guesses: the last pass's crossings, else the disparity of the closest one before
                src = np.maximum.accumulate(np.where(crossing[k - 1:], np.arange(k - 1, g), k - 1))
                anchor[k:] = np.where(crossing[k:, None], anchor[k:], anchor[src[1:]] + kl_u[k:] - kl_u[src[1:]])
            used = anchor[ks - 1]
            fresh = ~np.all(used == pred_from[ks], axis=1)
            if fresh.any():
                pred_of[ks[fresh]], pred_from[ks[fresh]] = predict(ks[fresh], used[fresh]), used[fresh]
            pred = pred_of[ks]
            point, ok = nearest_crossings(k, pred)
            on_line = np.abs(np.einsum("ij,ij->i", point, lines[ks, :2]) + lines[ks, 2])  # NaN: no crossing
            right_input = np.concatenate([[True], np.all(point[:-1] == used[1:], axis=1)])
            chain = ok & (on_line <= ip.max_epipolar_px) & right_input
            n_final = len(chain) if chain.all() else int(np.argmin(chain))
            if n_final:
                fin = ks[:n_final]
                out_u[fin], pred_u_all[fin], snapped[fin] = point[:n_final], pred[:n_final], True
                tangents[fin] = point[:n_final] - np.vstack([last_r, point[:n_final - 1]])
                steps.extend([MatchStep(StepKind.EPIPOLAR)] * n_final)
                anchor[fin] = point[:n_final]
                last_r = point[n_final - 1]
                k += n_final
            rest = ks[n_final:]  # the later steps' crossings: the next pass's guesses
            crossing[rest] = ok[n_final:]
            anchor[rest[ok[n_final:]]] = point[n_final:][ok[n_final:]]
            if n_final == len(ks) or not right_input[n_final]:
                continue
            # step k had its right anchor, but no crossing near the prediction (or one off its line)
            pred_k = pred[n_final]
            point, step = (point[n_final], MatchStep(StepKind.EPIPOLAR)) if ok[n_final] else update2(k, pred_k, last_r)
        else:
            pred_k = predict(np.array([k]), anchor[k - 1][None])[0]
            point, step = update2(k, pred_k, last_r)
        pred_u_all[k] = pred_k
        if epi:
            snapped[k] = step.on_crossing
            if abs(point @ lines[k][:2] + lines[k][2]) > ip.max_epipolar_px:
                steps.append(replace(step, dropped=True))
                anchor[k] = pred_k  # go on from the epipolar prediction
                k += 1
                continue
        out_u[k] = point
        tangents[k] = point - last_r
        steps.append(step)
        last_r = anchor[k] = point
        k += 1
    if snapped.any():  # subpixel: the local centreline on each snapped key point's epipolar line
        valid = np.flatnonzero(np.all(np.isfinite(out_u), axis=1))
        k = np.flatnonzero(snapped)
        pos = np.searchsorted(valid, k)
        prev = valid[np.clip(pos - 1, 0, len(valid) - 1)]
        nxt = valid[np.clip(pos + 1, 0, len(valid) - 1)]
        tang = out_u[nxt] - out_u[prev]  # central difference over the matched neighbours
        tang = np.where(np.linalg.norm(tang, axis=1, keepdims=True) > 1e-9, tang, tangents[snapped])
        refined = _centreline_on_lines(calib, out_u[snapped], lines[snapped], thread, tang)
        out_u[snapped] = calib.right.undistort(refined)  # the depths interpolated below start from these
    if epi and ip.interpolate_depth:
        good = snapped.copy()
        good[0] = True  # the tip: an end point, matched in both directions
        if (~good).any():
            fill = np.flatnonzero(~good & np.all(np.isfinite(kl_u), axis=1))
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kl_u, axis=0), axis=1))])
            far = None
            ends = far_end_pair(calib, left, thread, params) if left is not None else None
            if ends is not None:
                t = _thread_arc(np.asarray(left.contour, dtype=float), ends[0][0], kl)
                arc = t[:-1]
                far = (t[-1], ends[1][0], ends[1][1])
            out_u[fill] = _interpolated_right(calib, kl_u, out_u, good, fill, arc, far, k_inv)
            for k in fill:
                steps[k] = replace(steps[k], dropped=False, depth=True)
    ok = np.all(np.isfinite(out_u), axis=1)
    out = np.full((g, 2), np.nan)
    out[ok] = distort(calib.right, out_u[ok])
    if snapped.any():
        out[snapped] = refined
    out[0] = start
    pred_all = distort(calib.right, pred_u_all)
    return KeypointMatch(out, pred_all, steps)
