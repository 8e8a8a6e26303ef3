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
The best candidate (>= ``min_correlation``) is the right thread; its centreline tip follows the
thread across glints that cut off its last pixels (``gaps.tip_across_gaps``), and with
``snap_tip`` it is moved onto the epipolar curve (the true tip lies on it): the foot of the end, or
where the right end reaches past the line, the crossing of the centreline (``tip_on_line``).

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
``1 / sin(angle)`` times as far along the line, e.g. a thread lying along the baseline. With
``second_look`` the interpolated key points are matched again: the chained prediction drifts over a stretch
no crossing measures (a lift along the epipolar lines), the depth interpolated from both sides of it does
not, and a crossing within the snap radius of a key point's interpolated right point is its match.

Speed: the right image's darkness (``darkness.ImageDarkness``) is computed only on the epipolar curve's
bounding box and on one crop, the union of the left band shifted to each sliding window
(``tip_windows._search_crop``): all windows are binarised on it (``tip_windows._window_band``), and a window
inside an already traced band reuses it. In the matching loop everything that does not depend on the previous
right key point is computed for all key points at once (the centreline crossings of every epipolar line -
found through the pencil of epipolar lines, ``ThreadOutline.chords_of_lines`` -, the virtual point neighbours
of every anchor and their left-image triangle terms). The iteration itself stays sequential in effect: in the
epipolar variant the remaining steps are evaluated in one batch from guessed anchors, and only the leading
steps whose anchor turned out right are kept (the same results as one step after the other, in a few passes
instead of G). The undistorted right outlines and their search structures are kept on the ``RightThread`` for
the second key point set of a self-crossing thread.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..geometry.camera import distort
from ..geometry.calibration import StereoCalibration
from .right_tip import RightThread
from .rig_geometry import StereoGeometry, _pinhole, stereo_geometry
from .depth_fill import _centreline_on_lines, _depths_of_pairs, _interpolated_right
from .far_end import _thread_arc, far_end_pair
from . import depth_fit
from .past_grasp import consistent_pairs, past_grasp_pairs
from .ipdic_steps import (MatchConfigs, MatchContext, MatchStep, StepKind, match_context, nearest_crossings, predict,
                          update2)

__all__ = ["KeypointMatch", "MatchConfigs", "MatchStep", "StepKind", "match_ipdic"]


# ---------------------------------------------------------------------------------------
# III-C: iterative key point matching


@dataclass
class KeypointMatch:
    """Right key points (original pixels, NaN where dropped) and how each one was found."""

    keypoints: np.ndarray      # (G, 2)
    predicted: np.ndarray      # (G, 2) affine predictions (Eq. 12), tip: the right tip
    steps: list                # per key point, a MatchStep


@dataclass
class _MatchState:
    """The matching loop's state (undistorted right pixels)."""

    out_u: np.ndarray       # (G, 2) right key points, NaN until matched
    pred_u: np.ndarray      # (G, 2) their predictions
    steps: list             # MatchStep per final key point
    snapped: np.ndarray     # (G,) on a centreline crossing of its epipolar line
    tangents: np.ndarray    # (G, 2) right key point minus the previous one
    anchor: np.ndarray      # (G, 2) the right point each step goes on from (matched or predicted)
    crossing: np.ndarray    # (G,) anchor[k] (k not final yet) is a crossing from the last pass
    last_r: np.ndarray      # the right key point of the last step placed (at first the start)
    pred_of: np.ndarray     # (G, 2) a step's prediction depends only on its anchor's right point:
    pred_from: np.ndarray   # kept from pass to pass with the anchor it came from


def _start_state(ctx: MatchContext, start: np.ndarray) -> _MatchState:
    g = len(ctx.kl)
    out_u = np.full((g, 2), np.nan)
    pred_u_all = np.full((g, 2), np.nan)
    out_u[0] = pred_u_all[0] = ctx.calib.right.undistort(start.reshape(1, 2))[0]
    anchor = np.full((g, 2), np.nan)
    anchor[0] = last_r = out_u[0]
    st = _MatchState(out_u, pred_u_all, [MatchStep(StepKind.START)], np.zeros(g, bool), np.zeros((g, 2)), anchor,
                     np.zeros(g, bool), last_r, np.full((g, 2), np.nan), np.full((g, 2), np.nan))
    if ctx.epi:  # first guesses: the crossings nearest to the tip's disparity
        first, st.crossing[:] = nearest_crossings(ctx, 0, ctx.kl_u + (out_u[0] - ctx.kl_u[0]))
        anchor[1:][st.crossing[1:]] = first[1:][st.crossing[1:]]
    return st


def _epipolar_pass(ctx: MatchContext, st: _MatchState, k: int) -> tuple[int, tuple | None]:
    """One batched pass from step ``k``: the leading steps whose anchors were right are final; returns
    the next step and, when that step needs to be placed on its own, (its prediction, point, MatchStep)."""
    g, kl_u, lines, anchor, crossing = len(ctx.kl), ctx.kl_u, ctx.lines, st.anchor, st.crossing
    # all remaining steps, or only step k when the last pass found no crossing for it either
    ks = np.arange(k, g if crossing[k] else k + 1)
    if len(ks) > 1:  # guesses: the last pass's crossings, else the disparity of the closest one before
        src = np.maximum.accumulate(np.where(crossing[k - 1:], np.arange(k - 1, g), k - 1))
        anchor[k:] = np.where(crossing[k:, None], anchor[k:], anchor[src[1:]] + kl_u[k:] - kl_u[src[1:]])
    used = anchor[ks - 1]
    fresh = ~np.all(used == st.pred_from[ks], axis=1)
    if fresh.any():
        st.pred_of[ks[fresh]], st.pred_from[ks[fresh]] = predict(ctx, ks[fresh], used[fresh]), used[fresh]
    pred = st.pred_of[ks]
    point, ok = nearest_crossings(ctx, k, pred)
    on_line = np.abs(np.einsum("ij,ij->i", point, lines[ks, :2]) + lines[ks, 2])  # NaN: no crossing
    right_input = np.concatenate([[True], np.all(point[:-1] == used[1:], axis=1)])
    chain = ok & (on_line <= ctx.cfg.ipdic.max_epipolar_px) & right_input
    n_final = len(chain) if chain.all() else int(np.argmin(chain))
    if n_final:
        fin = ks[:n_final]
        st.out_u[fin], st.pred_u[fin], st.snapped[fin] = point[:n_final], pred[:n_final], True
        st.tangents[fin] = point[:n_final] - np.vstack([st.last_r, point[:n_final - 1]])
        st.steps.extend([MatchStep(StepKind.EPIPOLAR)] * n_final)
        anchor[fin] = point[:n_final]
        st.last_r = point[n_final - 1]
        k += n_final
    rest = ks[n_final:]  # the later steps' crossings: the next pass's guesses
    crossing[rest] = ok[n_final:]
    anchor[rest[ok[n_final:]]] = point[n_final:][ok[n_final:]]
    if n_final == len(ks) or not right_input[n_final]:
        return k, None
    # step k had its right anchor, but no crossing near the prediction (or one off its line)
    pred_k = pred[n_final]
    point, step = (point[n_final], MatchStep(StepKind.EPIPOLAR)) if ok[n_final] else update2(ctx, k, pred_k, st.last_r)
    return k, (pred_k, point, step)


def _place(ctx: MatchContext, st: _MatchState, k: int, pred_k: np.ndarray, point: np.ndarray,
           step: MatchStep) -> None:
    """Step ``k`` on its own: its right key point, or (epipolar variant, off its line) dropped."""
    st.pred_u[k] = pred_k
    if ctx.epi:
        st.snapped[k] = step.on_crossing
        if abs(point @ ctx.lines[k][:2] + ctx.lines[k][2]) > ctx.cfg.ipdic.max_epipolar_px:
            st.steps.append(replace(step, dropped=True))
            st.anchor[k] = pred_k  # go on from the epipolar prediction
            return
    st.out_u[k] = point
    st.tangents[k] = point - st.last_r
    st.steps.append(step)
    st.last_r = st.anchor[k] = point


def _iterate(ctx: MatchContext, st: _MatchState) -> None:
    """The iteration W_k -> W_{k+1} (Update 1, Eq. 12, Update 2). In the epipolar variant most steps
    end on a centreline crossing, a discrete choice: all remaining steps are evaluated at once
    from guessed anchors (the previous pass's crossings, at first those nearest to the tip's
    disparity, else the disparity of the closest guess before); the leading
    steps whose anchors were right are final, exactly as if run one by one. A step that needs
    more (Update 2, or a drop) runs on its own; ``variant = "paper"`` runs every step on its own."""
    k = 1
    while k < len(ctx.kl):
        if ctx.epi:
            k, single = _epipolar_pass(ctx, st, k)
            if single is None:
                continue
            pred_k, point, step = single
        else:
            pred_k = predict(ctx, np.array([k]), st.anchor[k - 1][None])[0]
            point, step = update2(ctx, k, pred_k, st.last_r)
        _place(ctx, st, k, pred_k, point, step)
        k += 1


def _neighbour_tangents(out_u: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """Central differences of the right points ``out_u`` at the rows ``ks`` over their matched (finite)
    neighbours."""
    valid = np.flatnonzero(np.all(np.isfinite(out_u), axis=1))
    pos = np.searchsorted(valid, ks)
    return out_u[valid[np.clip(pos + 1, 0, len(valid) - 1)]] - out_u[valid[np.clip(pos - 1, 0, len(valid) - 1)]]


def _subpixel(ctx: MatchContext, st: _MatchState) -> np.ndarray:
    """The local centreline on each snapped key point's epipolar line (original right pixels); the
    undistorted ones replace ``st.out_u`` (the depths interpolated after start from these)."""
    out_u, snapped = st.out_u, st.snapped
    tang = _neighbour_tangents(out_u, np.flatnonzero(snapped))
    tang = np.where(np.linalg.norm(tang, axis=1, keepdims=True) > 1e-9, tang, st.tangents[snapped])
    refined = _centreline_on_lines(ctx.calib, out_u[snapped], ctx.lines[snapped], ctx.thread, tang,
                                   ctx.cfg.ipdic.subpixel_min_sine, ctx.cfg.ipdic.pale_core_widths)
    out_u[snapped] = ctx.calib.right.undistort(refined)
    return refined


def _fill_depths(ctx: MatchContext, st: _MatchState, left) -> dict:
    """``interpolate_depth``: key points not on a crossing get their depth from the crossing-matched
    ones (and the thread's far end, given ``left``), their right point re-projected from it; then the
    second look (``_second_look``). Returns the right points (original pixels) of the key points the
    second look matched, by index."""
    good = st.snapped.copy()
    good[0] = True  # the tip: an end point, matched in both directions
    if not (~good).any():
        return {}
    kl, kl_u = ctx.kl, ctx.kl_u
    fill = np.flatnonzero(~good & np.all(np.isfinite(kl_u), axis=1))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kl_u, axis=0), axis=1))])
    far = None
    ends = far_end_pair(ctx.calib, left, ctx.thread, ctx.cfg.ccic, ctx.cfg.ipdic) if left is not None else None
    if ends is not None:
        t = _thread_arc(np.asarray(left.contour, dtype=float), ends[0][0], kl)
        arc = t[:-1]
        far = (t[-1], ends[1][0], ends[1][1])
    st.out_u[fill] = _interpolated_right(ctx.calib, kl_u, st.out_u, good, fill, arc, far, ctx.k_inv)
    anchors = _past_grasp(ctx, st, left, arc, far) if left is not None and not good[-1] else None
    if anchors is not None:  # the thread past the grasp measured: the grasp's depth from both sides
        st.out_u[fill] = _interpolated_right(ctx.calib, kl_u, st.out_u, good, fill, arc, anchors, ctx.k_inv)
    seen = _second_look(ctx, st, fill)
    if seen:
        good[list(seen)] = True
        fill = np.array([k for k in fill if k not in seen], int)
        if len(fill):
            st.out_u[fill] = _interpolated_right(ctx.calib, kl_u, st.out_u, good, fill, arc,
                                                 far if anchors is None else anchors, ctx.k_inv)
    for k in fill:
        st.steps[k] = replace(st.steps[k], dropped=False, depth=True)
    return seen


def nearest_crossings_of(ctx: MatchContext, ks: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``nearest_crossings`` for the steps ``ks`` (any indices; ``pred`` (n, 2) their right points): the
    crossing of each one's epipolar line nearest to it (NaN if none) and whether it lies within the snap radius."""
    point = np.full((len(ks), 2), np.nan)
    ok = np.zeros(len(ks), bool)
    for i, k in enumerate(ks):
        (point[i],), (ok[i],) = nearest_crossings(ctx, int(k), pred[i:i + 1])
    return point, ok


def _second_look(ctx: MatchContext, st: _MatchState, fill: np.ndarray) -> dict:
    """Key points ``fill`` at their interpolated depths (``st.out_u``) matched again (``ipdic.second_look``):
    the chained prediction drifts over a stretch the matching could not measure (a lift along the epipolar
    lines), the depth interpolated from the measured key points on both sides of it, the far end and the
    thread past the grasp does not; a centreline crossing of a key point's epipolar line within the snap
    radius of its interpolated right point is its match, refined to subpixel like the others. Returns
    those right points (original pixels) by index; ``st`` updated (undistorted, snapped)."""
    if not ctx.cfg.ipdic.second_look or not len(fill):
        return {}
    point, ok = nearest_crossings_of(ctx, fill, st.out_u[fill])
    if not ok.any():
        return {}
    ks = fill[ok]
    tang = _neighbour_tangents(st.out_u, ks)
    refined = _centreline_on_lines(ctx.calib, point[ok], ctx.lines[ks], ctx.thread, tang,
                                   ctx.cfg.ipdic.subpixel_min_sine, ctx.cfg.ipdic.pale_core_widths)
    st.out_u[ks] = ctx.calib.right.undistort(refined)
    st.snapped[ks] = True
    for k in ks:
        st.steps[k] = MatchStep(StepKind.EPIPOLAR)
    return dict(zip(ks.tolist(), refined))


def _past_grasp(ctx: MatchContext, st: _MatchState, left, arc: np.ndarray, far) -> tuple | None:
    """Anchors for the depth interpolation of a grasp without a crossing: the ``past_grasp`` pairs
    (searched around the right points the grasp's interpolated depth gives, those following one smooth
    depth) at their arcs past the grasp's ``arc[-1]``, with the far end ``far``; None when there are
    none, ``ipdic.past_grasp_widths`` is 0 or the depth fit runs on this thread (``depth_fit.fits``:
    it traces past the grasp itself)."""
    calib, ip, rec = ctx.calib, ctx.cfg.ipdic, ctx.cfg.reconstruction
    z = _depths_of_pairs(calib, ctx.kl_u[-1:], st.out_u[-1:], ctx.k_inv)[0, 2]
    if ip.past_grasp_widths <= 0 or not z > 0 or depth_fit.fits(calib, z, rec):
        return None  # off, or the depth fit will measure past the grasp itself (few pixels of disparity)

    def predict_right(xl_u: np.ndarray) -> np.ndarray:
        rays = xl_u @ ctx.k_inv[0][:, :2].T + ctx.k_inv[0][:, 2]
        return _pinhole(calib.right.K, calib.to_right(rays * z))

    a, xl, xr = past_grasp_pairs(calib, left, ctx.lazy["outline"], ctx.width, predict_right, ip, rec, ctx.snap)
    a, xl, xr = consistent_pairs(calib, (arc[-1] + a, xl, xr), rec)
    if len(a) == 0:
        return None
    if far is None:
        return a, xl, xr
    return np.append(a, far[0]), np.vstack([xl, far[1]]), np.vstack([xr, far[2]])


def match_ipdic(calib: StereoCalibration, keypoints_left: np.ndarray, thread: RightThread, cfg: MatchConfigs,
                geometry: StereoGeometry | None = None, start_right: np.ndarray | None = None,
                left=None) -> KeypointMatch:
    """III-C: right key points for the left ones (tip first), Updates 1-2 (see module docstring), with the
    sections ``cfg`` (``MatchConfigs.of(params)``).

    The loop runs on undistorted pixels (the right outlines are undistorted once); Algorithms 3
    and 4 of ``keypoints.py`` are applied to the undistorted outlines. In the epipolar variant a
    centreline crossing of the epipolar line within ``snap_radius_widths`` of the prediction is
    taken directly (it already is a centreline point on the line); Update 2 runs when there is
    none, and its result is slid onto the line the same way. ``start_right`` is the right
    point of the first left key point (default: the right tip; the grasp for the second set
    of a self-crossing thread). ``left`` (the ``LeftDetection``) lets the depth interpolation
    use the thread's far end as a second anchor beyond the grasp (``far_end_pair``).
    """
    ip = cfg.ipdic
    ctx = match_context(calib, keypoints_left, thread, cfg, geometry or stereo_geometry(calib, ip))
    start = thread.tip if start_right is None else np.asarray(start_right, dtype=float).reshape(2)
    st = _start_state(ctx, start)
    _iterate(ctx, st)
    snapped = st.snapped
    refined = _subpixel(ctx, st) if snapped.any() else None
    seen = _fill_depths(ctx, st, left) if ctx.epi and ip.interpolate_depth else {}
    ok = np.all(np.isfinite(st.out_u), axis=1)
    out = np.full((len(ctx.kl), 2), np.nan)
    out[ok] = distort(calib.right, st.out_u[ok])
    if refined is not None:
        out[np.flatnonzero(snapped)[~np.isin(np.flatnonzero(snapped), list(seen))]] = refined
    for k, p in seen.items():
        out[k] = p
    out[0] = start
    return KeypointMatch(out, distort(calib.right, st.pred_u), st.steps)
