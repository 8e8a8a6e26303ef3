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

"""The steps of IPdIC key point matching (III-C) behind ``ipdic.match_ipdic``.

``MatchContext`` holds what one call computes once (undistorted left key points, their epipolar
lines, the thread width and snap radius, the batched anchor neighbours and centreline crossings,
the per-thread caches); ``predict`` is Update 1 with Eq. 12, ``nearest_crossings`` picks the
centreline crossing of each epipolar line nearest to its prediction, ``update2`` is Update 2
(Algorithm 3 off the contour, Algorithm 4 on it). ``MatchStep`` records how each right key
point was found.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.spatial import cKDTree

from ..errors import NotFoundError
from ..geometry.calibration import StereoCalibration
from ..geometry.outline import ThreadOutline
from ..geometry.rings import Rings
from ..left.grasp import on_edge_refinement, out_of_edge_refinement
from ..params import CcicConfig, IpdicConfig, KeypointsConfig, ReconstructionConfig
from .affine import _affine_points, _foot_on_line, _triangle_terms
from .depth_fill import _depths_of_pairs, _ray_scales, _undistort_rings, crossing_angles
from .right_tip import RightThread
from .rig_geometry import StereoGeometry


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


@dataclass(frozen=True)
class AnchorBatch:
    """``triangle_plane = "anchor"``: the anchor of step k is always left key point k - 1 (matched or
    dropped), so its virtual point neighbours in the left image are known for every step at once."""

    vl: np.ndarray          # (G - 1, n, 2) the neighbours' undistorted left pixels
    left_terms: tuple       # their ``_triangle_terms`` with the anchors
    proj: np.ndarray        # right pixels of the neighbours at depth z: (z * proj + q)[:2] / (z * proj + q)[2]
    q: np.ndarray
    rays: np.ndarray        # the anchors' left rays, for their depths (``_depths_of_pairs``) in every pass
    rays_rot: np.ndarray    # the same rotated into the right camera


@dataclass(frozen=True)
class Crossings:
    """The centreline crossings of every key point's epipolar line, stacked: line ``k`` owns
    ``pts[bounds[k]:bounds[k + 1]]``; ``line`` is each point's line."""

    pts: np.ndarray
    bounds: np.ndarray
    line: np.ndarray


@dataclass(frozen=True)
class MatchConfigs:
    """The sections key point matching reads: IPdIC, key points (Algorithms 3-4), CCIC (the far end's tip)
    and reconstruction (the depth fit). ``of(params)`` takes them from a ``Params`` tree."""

    ipdic: IpdicConfig
    keypoints: KeypointsConfig
    ccic: CcicConfig
    reconstruction: ReconstructionConfig

    @classmethod
    def of(cls, params) -> "MatchConfigs":
        """The sections of the tree ``params``."""
        return cls(params.ipdic, params.keypoints, params.ccic, params.reconstruction)


@dataclass(frozen=True)
class MatchContext:
    """What one ``match_ipdic`` call computes once, shared by its steps."""

    calib: StereoCalibration
    cfg: MatchConfigs
    geometry: StereoGeometry
    thread: RightThread
    kl: np.ndarray          # (G, 2) left key points, original pixels
    kl_u: np.ndarray        # the same undistorted
    lines: np.ndarray       # (G, 3) their epipolar lines in undistorted right pixels
    lazy: dict              # per-thread caches (``RightThread.cache``): undistorted rings, outline, Rings, tree
    width: float            # the right thread's width
    snap: float             # the snap radius (``snap_radius_widths`` widths)
    n_tri: int              # virtual point neighbours per anchor (``triangle_k``)
    k_inv: tuple            # inverse intrinsics (left, right)
    anchors: AnchorBatch | None
    crossings: Crossings | None

    @property
    def epi(self) -> bool:
        """``variant = "epipolar"``."""
        return self.cfg.ipdic.variant == "epipolar"


def match_context(calib: StereoCalibration, keypoints_left: np.ndarray, thread: RightThread, cfg: MatchConfigs,
                  geometry: StereoGeometry) -> MatchContext:
    """The context of one call; the per-thread data are shared by the calls for both key point sets
    of a self-crossing thread."""
    ip = cfg.ipdic
    kl = np.asarray(keypoints_left, dtype=float)
    kl_u = calib.left.undistort(kl)
    lines = calib.epipolar_lines_undistorted(kl_u)
    lazy = thread.cache.setdefault(id(calib), {})
    if "rings" not in lazy:
        lazy["rings"] = _undistort_rings(calib.right, [thread.contour] + list(thread.holes))
        lazy["outline"] = ThreadOutline(lazy["rings"])
    width = float(thread.width)
    n_tri = int(min(ip.triangle_k, len(geometry.vp)))
    k_inv = (np.linalg.inv(calib.left.K), np.linalg.inv(calib.right.K))
    anchors = None
    if ip.triangle_plane == "anchor" and len(kl) > 1:
        anchors = _anchor_batch(calib, geometry, kl, kl_u, n_tri, k_inv, ip.min_triangle_shape)
    crossings = None
    if ip.variant == "epipolar":
        crossings = _crossings(calib, lazy["outline"], kl_u, lines, ip, ip.max_chord_widths * width)
    return MatchContext(calib, cfg, geometry, thread, kl, kl_u, lines, lazy, width, ip.snap_radius_widths * width,
                        n_tri, k_inv, anchors, crossings)


def _anchor_batch(calib, geometry, kl, kl_u, n_tri, k_inv, min_shape) -> AnchorBatch:
    g = len(kl)
    idx_all = np.asarray(geometry.vp.tree.query(kl[:-1], k=n_tri)[1]).reshape(g - 1, n_tri)
    vl_all = geometry.vp_left_u[idx_all]
    left_terms = _triangle_terms(kl_u[:-1], vl_all, min_shape)
    proj_all = (geometry.rays[idx_all] @ calib.R.T) @ calib.right.K.T
    q_right = calib.right.K @ calib.T
    rays_anchor = kl_u[:-1] @ k_inv[0][:, :2].T + k_inv[0][:, 2]
    rot_anchor = rays_anchor @ calib.R.T
    return AnchorBatch(vl_all, left_terms, proj_all, q_right, rays_anchor, rot_anchor)


def _crossings(calib, outline, kl_u, lines, ip, max_chord) -> Crossings:
    """The centreline crossings of every key point's epipolar line, computed in one batch (none on
    lines meeting the left thread at less than ``min_crossing_angle``)."""
    chords = outline.chords_of_lines(lines, max_chord, calib.epipole_right)
    shallow = crossing_angles(calib, kl_u) < np.radians(ip.min_crossing_angle)
    chords = [np.zeros((0, 2)) if flat else c for c, flat in zip(chords, shallow)]
    chord_pts = np.vstack(chords)
    chord_bounds = np.cumsum([0] + [len(c) for c in chords])
    chord_line = np.repeat(np.arange(len(kl_u)), np.diff(chord_bounds))
    return Crossings(chord_pts, chord_bounds, chord_line)


def predict(ctx: MatchContext, ks: np.ndarray, anchor_r: np.ndarray) -> np.ndarray:
    """Update 1 and Eq. 12 for the steps ``ks`` from the right points ``anchor_r`` (n, 2) of
    their anchors (left key points ``ks - 1``), batched: the right key point predictions (on
    the epipolar line in the epipolar variant)."""
    ip, geometry, kl_u, n_tri = ctx.cfg.ipdic, ctx.geometry, ctx.kl_u, ctx.n_tri
    a = ks - 1
    anchor_l = kl_u[a]
    if ctx.anchors is not None:  # nearest in the left image, slid along their rays to the anchor depth
        ab = ctx.anchors
        depths = ab.rays[a, 2] * _ray_scales(ctx.calib, ab.rays_rot[a], anchor_r, ctx.k_inv[1])
        x = ab.proj[a] * depths[:, None, None] + ab.q
        vl, vr = ab.vl[a], x[..., :2] / x[..., 2:]
        cl, okl = ab.left_terms[0][a], ab.left_terms[1][a]
    else:  # the virtual points nearest to the current key point in 3D, as they are
        near = geometry.vp.tree_3d.query(_depths_of_pairs(ctx.calib, anchor_l, anchor_r, ctx.k_inv), k=n_tri)[1]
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
    return _foot_on_line(pred, ctx.lines[ks]) if ctx.epi else pred


def nearest_crossings(ctx: MatchContext, k0: int, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For steps ``k0 .. k0 + n - 1`` (``pred`` (n, 2) their predictions): the centreline crossing
    of each epipolar line nearest to its prediction (NaN if none) and whether it lies within the
    snap radius."""
    cx = ctx.crossings
    sel = slice(cx.bounds[k0], cx.bounds[k0 + len(pred)])
    if sel.start == sel.stop:  # no crossings on these lines (e.g. along the thread)
        return np.full_like(pred, np.nan), np.zeros(len(pred), bool)
    c, own = cx.pts[sel], cx.line[sel] - k0
    dist = np.hypot(c[:, 0] - pred[own, 0], c[:, 1] - pred[own, 1])
    order = np.lexsort((dist, own))  # per line by distance; stable: ties keep the first
    first = order[np.concatenate([[True], own[order][1:] != own[order][:-1]])] if len(order) else order
    point = np.full_like(pred, np.nan)
    ok = np.zeros(len(pred), bool)
    point[own[first]] = c[first]
    ok[own[first]] = dist[first] <= ctx.snap
    return point, ok


def update2_rings(ctx: MatchContext, which: str) -> Rings:
    """``keypoints.Rings`` for Algorithms 3/4, built on first use. Algorithm 3 ignores outline
    points near the outline's start (the tip, for the grasp click); near the tip the same
    outline started at its far side ("far") is used instead."""
    lazy = ctx.lazy
    if which not in lazy:
        rings_u = lazy["rings"]
        main = rings_u[0] if which == "tip" else np.roll(rings_u[0], -(len(rings_u[0]) // 2), axis=0)
        lazy[which] = Rings([main] + rings_u[1:])
    return lazy[which]


def update2(ctx: MatchContext, k: int, pred: np.ndarray, last_r: np.ndarray) -> tuple[np.ndarray, MatchStep]:
    """Update 2 for step ``k``: Algorithm 3 off the contour, Algorithm 4 on it (the prediction
    when both fail); in the epipolar variant slid onto the nearest crossing where there is one."""
    kp, ip, width = ctx.cfg.keypoints, ctx.cfg.ipdic, ctx.width
    tip = update2_rings(ctx, "tip")
    n = len(tip[0])
    # nearest main outline point: a tree when every step runs Update 2
    if ctx.epi:  # a few queries per thread: cheaper without one (contiguous coordinate columns)
        d2 = (tip.x[:n] - pred[0]) ** 2 + (tip.y[:n] - pred[1]) ** 2
        near = int(np.argmin(d2))
        dist = float(np.sqrt(d2[near]))
    else:
        if "tree" not in ctx.lazy:
            ctx.lazy["tree"] = cKDTree(tip[0])
        dist, near = ctx.lazy["tree"].query(pred)
    if dist > ip.update_distance_px:
        kind = StepKind.ALG3
        a = tip.arc[int(near)]
        use = update2_rings(ctx, "far") if min(a, tip.arc[-1] - a) < 3.0 * kp.eta_2 else tip
        try:
            point = out_of_edge_refinement(pred, use, width, kp, ip).point
        except NotFoundError:
            point = None
    else:
        kind = StepKind.ALG4
        res = on_edge_refinement(tip, int(near), last_r, width, kp)
        point = None if res is None else res[0]
    failed, snapped = point is None, False
    if failed:
        point = pred
    if ctx.epi:
        c, ok = nearest_crossings(ctx, k, point[None])
        if ok[0]:
            point, snapped = c[0], True
    return point, MatchStep(kind, failed=failed, snapped=snapped)
