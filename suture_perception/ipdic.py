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

from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import cv2
import numpy as np
from scipy.spatial import cKDTree

from . import ccic as ccic_mod
from .baseline import ThreadOutline, distort
from .binarize import Band, ImageDarkness, band_extent, band_mask
from .calibration import CalibrationCache, StereoCalibration
from .contour import three_layer_contour, trace_contours
from .errors import InputError, NotFoundError
from .keypoints import Rings, bridge_gaps, on_edge_refinement, out_of_edge_refinement, profile_centres
from .virtual_points import VirtualPoints, working_volume

# Shape ratio doubled-area / longest-edge^2 of an equilateral triangle is sqrt(3)/2;
# below this a triangle is treated as collinear (Update 1: "non-collinear").
DEFAULT_MIN_SHAPE = 0.05


def _as_points(a: np.ndarray, n: int | None, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 2)" if n is not None else "(N, 2)"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains non-finite values")
    return arr


def triangle_shape(p: np.ndarray) -> float:
    """Doubled area of triangle ``p`` (3, 2) divided by its longest edge squared.

    0 for collinear points, sqrt(3)/2 for an equilateral triangle; scale invariant.
    """
    e = p[[1, 2, 0]] - p
    longest = float(np.max(np.einsum("ij,ij->i", e, e)))
    if longest <= 0.0:
        return 0.0
    cross = abs(float(e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]))
    return cross / longest


def affine_from_pairs(left3: np.ndarray, right3: np.ndarray, min_shape: float = DEFAULT_MIN_SHAPE) -> np.ndarray:
    """2x3 affine ``H`` with ``right = H @ [left, 1]`` from three pairs (Eq. 12, Corollary).

    Six unknowns, six equations; solved exactly. Raises ``InputError`` when either
    triangle is nearly collinear (``triangle_shape < min_shape``): the system is then
    ill-conditioned and the prediction of the next key point would be unreliable.
    """
    lp = _as_points(left3, 3, "left3")
    rp = _as_points(right3, 3, "right3")
    for name, tri in (("left", lp), ("right", rp)):
        if triangle_shape(tri) < min_shape:
            raise InputError(f"{name} triangle is nearly collinear (shape {triangle_shape(tri):.2g} < {min_shape})")
    return _affine_exact(lp, rp)


def _affine_exact(lp: np.ndarray, rp: np.ndarray) -> np.ndarray:
    """The 2x3 affine through three pairs, unchecked: rows [u, v, 1] @ H^T = right."""
    a = np.ones((3, 3))
    a[:, :2] = lp
    return np.linalg.solve(a, rp).T


def _affine_points(left3: tuple, right3: tuple, p: np.ndarray) -> np.ndarray:
    """``apply_affine(_affine_exact(left3[:, n], right3[:, n]), p[n])`` for a batch: ``left3`` and
    ``right3`` are three ``(n, 2)`` arrays (the triangles' corners), ``p`` is ``(n, 2)``. The
    barycentric coordinates of ``p`` in each left triangle applied to the right one."""
    o, r0 = left3[0], right3[0]
    u, v, q = left3[1] - o, left3[2] - o, p - o
    det = u[:, 0] * v[:, 1] - v[:, 0] * u[:, 1]
    b1 = (q[:, 0] * v[:, 1] - v[:, 0] * q[:, 1]) / det
    b2 = (u[:, 0] * q[:, 1] - q[:, 0] * u[:, 1]) / det
    return r0 + b1[:, None] * (right3[1] - r0) + b2[:, None] * (right3[2] - r0)


def apply_affine(h: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``H @ [uv, 1]`` for ``uv`` (N, 2) or (2,)."""
    uv = np.asarray(uv, dtype=float)
    return uv @ h[:, :2].T + h[:, 2]


def max_virtual_triangle(
    w_left: np.ndarray,
    w_right: np.ndarray,
    v_left: np.ndarray,
    v_right: np.ndarray,
    min_shape: float = DEFAULT_MIN_SHAPE,
) -> tuple[int, int, float]:
    """Update 1: indices (i, j) into the candidate virtual points maximising Eq. 13.

    Pairs whose triangle is nearly collinear in either image (shape ratio below
    ``min_shape``) are excluded, so a long thin sliver never wins by its size.
    Raises ``InputError`` when fewer than two candidates or no admissible pair exist.
    """
    vl = _as_points(v_left, None, "v_left")
    vr = _as_points(v_right, vl.shape[0], "v_right")
    if vl.shape[0] < 2:
        raise InputError("max_virtual_triangle needs at least two virtual points")
    best = _best_pair(np.asarray(w_left, float).reshape(2), np.asarray(w_right, float).reshape(2), vl, vr, min_shape)
    if best is None:
        raise InputError("no non-collinear virtual triangle around the key point")
    return best


def _triangle_terms(w: np.ndarray, v: np.ndarray, min_shape: float) -> tuple[np.ndarray, np.ndarray]:
    """Doubled signed areas ``c[i, j]`` of the triangles (w, v_i, v_j) and their admissibility
    (shape ratio >= ``min_shape``), for ``w`` (..., 2) and ``v`` (..., n, 2) (batched over ``...``)."""
    d = v - w[..., None, :]
    c = d[..., :, None, 0] * d[..., None, :, 1]
    c = c - np.swapaxes(c, -1, -2)
    gram = d @ np.swapaxes(d, -1, -2)
    n2 = np.diagonal(gram, axis1=-2, axis2=-1)
    e2 = np.maximum(np.maximum(n2[..., :, None], n2[..., None, :]), n2[..., :, None] + n2[..., None, :] - 2.0 * gram)
    return c, np.abs(c) >= min_shape * e2


def _best_pair(wl: np.ndarray, wr: np.ndarray, vl: np.ndarray, vr: np.ndarray,
               min_shape: float, left_terms: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[int, int, float] | None:
    """``max_virtual_triangle`` on trusted arrays (the iteration's hot path); None if no pair.
    ``left_terms`` may pass ``_triangle_terms(wl, vl, min_shape)`` computed beforehand.

    The cross products are antisymmetric, so alpha and the admissibility mask are symmetric
    with a zero diagonal: the argmax over the full matrix is a pair i != j.
    """
    cl, okl = _triangle_terms(wl, vl, min_shape) if left_terms is None else left_terms
    cr, okr = _triangle_terms(wr, vr, min_shape)
    alpha = cl * cr
    scored = np.where(okl & okr & (alpha > 0), alpha, -np.inf)
    k = int(np.argmax(scored))
    i, j = divmod(k, len(vl))
    if not np.isfinite(scored.flat[k]):
        return None
    return (i, j, float(alpha[i, j])) if i < j else (j, i, float(alpha[i, j]))


# ---------------------------------------------------------------------------------------
# helpers on undistorted pixels


def _foot_on_line(p: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Orthogonal projections of points ``p`` (N, 2) onto their ``lines`` (N, 3) (a, b, c), a^2 + b^2 = 1."""
    return p - (np.einsum("ij,ij->i", p, lines[:, :2]) + lines[:, 2])[:, None] * lines[:, :2]


@dataclass
class StereoGeometry:
    """Per-calibration data of the matcher: the virtual points V^C and their undistorted pixels
    (all of V^C, or the part ``vp.box`` of it: ``stereo_geometry``), and the working volume
    ``depth_range`` that the right-tip search walks first (``search_stages``)."""

    calib: StereoCalibration
    vp: VirtualPoints
    vp_left_u: np.ndarray
    depth_range: tuple[float, float]

    rays: np.ndarray = field(init=False, repr=False)  # (N, 3) left viewing rays with z = 1

    def __post_init__(self) -> None:
        self.rays = self.vp.X / self.vp.X[:, 2:]

    @cached_property
    def vp_right_u(self) -> np.ndarray:
        """Undistorted right pixels of the virtual points, made on first use (only
        ``triangle_plane: virtual`` takes them as they are)."""
        return _pinhole(self.calib.right.K, self.calib.to_right(self.vp.X))

    @classmethod
    def build(cls, calib: StereoCalibration, ipdic, box: tuple[float, float, float, float] | None = None
              ) -> "StereoGeometry":
        """V^C from the calibration (``virtual_points``; only the part around the left ``box``
        if given); its undistorted pixels are the pinhole projections (Eq. 10 without distortion)
        of the points, in closed form. The k-d tree of Update 1's neighbour queries (left pixels
        for ``triangle_plane: anchor``, else 3D) is built here too: it belongs to the calibration,
        not to a frame."""
        vp = VirtualPoints.from_params(calib, ipdic, box)
        _ = vp.tree if ipdic.triangle_plane == "anchor" else vp.tree_3d
        return cls(calib, vp, _pinhole(calib.left.K, vp.X), working_volume(calib, ipdic))

    def search_stages(self):
        """The depth ranges of the right-tip search, stage by stage (a generator: each stage is
        made only when the one before found nothing): the working volume, then the rest of the
        depths at which the views overlap (``StereoCalibration.depth_range``, made once per
        calibration). The paper walks the whole epipolar line; the working volume first saves the
        windows beyond it, and a rig of another size still finds its thread."""
        lo, hi = self.depth_range
        yield ((lo, hi),)
        try:
            near, far = self.calib.depth_range()
        except InputError:  # the views do not overlap at the sampled rays: nothing more to search
            return
        rest = tuple(r for r in ((near, min(lo, far)), (max(hi, near), far)) if r[1] > r[0])
        if rest:
            yield rest


def _pinhole(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Undistorted pixels ``(N, 2)`` of camera-frame points ``X`` ``(N, 3)`` (Eq. 10)."""
    x = X @ K.T
    return np.column_stack([x[:, 0] / x[:, 2], x[:, 1] / x[:, 2]])


_GEOMETRY_CACHE = CalibrationCache()


def stereo_geometry(calib: StereoCalibration, ipdic, near: np.ndarray | None = None) -> StereoGeometry:
    """``StereoGeometry`` for ``calib``, built once per calibration object and vp_* values.

    ``near`` (M, 2), the left key points of a frame: while no full geometry of the calibration
    exists and ``triangle_plane`` is ``anchor`` (Update 1 then only needs the ``triangle_k``
    nearest virtual points of each key point in the left image), a first call builds V^C only
    around them (a margin of ``vp_grid_step_px * sqrt(triangle_k / vp_depth_layers)``, ~1.8 times
    the radius holding ``triangle_k`` points at the grid's density): a one-pair process such as
    the CLI saves most of the build. That part serves a frame only if it gives each of its key
    points the same neighbours as the full set (``VirtualPoints.covers``); otherwise, and for any
    call without ``near``, the full geometry is built, kept and used from then on.
    """
    key = tuple(sorted((k, v) for k, v in ipdic.items() if k.startswith("vp_")))
    built = _GEOMETRY_CACHE.get(calib, key, dict)  # "full" and/or "part" of this calibration
    if "full" not in built and near is not None and len(near) and ipdic.triangle_plane == "anchor":
        near = np.asarray(near, dtype=float).reshape(-1, 2)
        if "part" not in built:
            margin = ipdic.vp_grid_step_px * np.sqrt(ipdic.triangle_k / ipdic.vp_depth_layers)
            (u0, v0), (u1, v1) = near.min(axis=0) - margin, near.max(axis=0) + margin
            try:
                built["part"] = StereoGeometry.build(calib, ipdic, (u0, v0, u1, v1))
            except InputError:  # fewer than 3 points around them: the full set decides
                built["part"] = None
        if built["part"] is not None and built["part"].vp.covers(near, ipdic.triangle_k):
            return built["part"]
    if "full" not in built:
        built["full"] = StereoGeometry.build(calib, ipdic)
        built.pop("part", None)
    return built["full"]


# ---------------------------------------------------------------------------------------
# III-B: the right-image tip


def contour_signature(closed: np.ndarray, arc: float, samples: int) -> np.ndarray:
    """Tip-anchored signature of a closed contour for Eq. 9: ``(2 * samples + 1, 2)``.

    ``closed`` starts at the tip. The contour is oriented counter-clockwise in image
    coordinates (positive shoelace area), then ``arc`` px (at most 45 % of its length) on each
    side of the tip are resampled at equal arc-length steps, from the backward side through the
    tip to the forward side.
    """
    pts = np.asarray(closed, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
        pts = np.roll(pts[::-1], 1, axis=0)  # reverse, keep the tip first
    ring = np.vstack([pts, pts[:1]])
    s = ccic_mod.arc_length(ring)
    total = s[-1]
    a = min(float(arc), 0.45 * total)
    fwd = np.linspace(0.0, a, samples + 1)
    bwd = total - np.linspace(a, 0.0, samples + 1)[:-1]
    q = np.concatenate([bwd, fwd]) % total
    return np.column_stack([np.interp(q, s, ring[:, 0]), np.interp(q, s, ring[:, 1])])


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Eq. 9 for two equally long point sequences ``(E, 2)`` (vector-valued Pearson correlation)."""
    da = a - a.mean(axis=0)
    db = b - b.mean(axis=0)
    den = np.sqrt(np.sum(da * da) * np.sum(db * db))
    return float(np.sum(da * db) / den) if den > 0 else 0.0


@dataclass
class RightThread:
    """The matched right thread (original right pixels)."""

    tip: np.ndarray                 # (2,) centreline tip (on the epipolar curve with ``snap_tip``)
    tip_contour: np.ndarray         # (2,) the contour's sharpest point (Eq. 5)
    contour: np.ndarray             # (E, 2) closed outline from the tip
    holes: list                     # outlines inside it (loops)
    width: float                    # thread width (px)
    band: Band
    correlation: float              # Eq. 9 with the left contour
    epipolar: np.ndarray            # (M, 2) the tip's epipolar curve over the working depths
    windows: list = field(default_factory=list)   # centres of the evaluated sliding windows
    candidates: int = 0             # candidates compared by Eq. 9
    scores: list = field(default_factory=list)    # (centreline tip (2,), Eq. 9 correlation) of each candidate
    cache: dict = field(default_factory=dict, repr=False)  # match_ipdic's per-calibration outline data
    gaps: list = field(default_factory=list)      # (2, 2) apexes of the mask gaps bridged in its band


def epipolar_path(calib: StereoCalibration, uv_left: np.ndarray, depth_range: tuple[float, float],
                  spacing: float = 1.0) -> np.ndarray:
    """The left pixel's epipolar curve inside the right image, about ``spacing`` px apart, ordered by depth."""
    z0, z1 = depth_range
    coarse = np.geomspace(z0, z1, 256)
    uv = calib.epipolar_curve(uv_left, coarse)
    ok = np.all(np.isfinite(uv), axis=1) & calib.right.inside(np.nan_to_num(uv, nan=-1e9))
    if ok.sum() < 2:
        raise NotFoundError("the tip's epipolar line does not cross the right image in the working depth range")
    zk = coarse[ok]
    seg = np.linalg.norm(np.diff(uv[ok], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(s[-1] / spacing) + 1, 2)
    z = np.interp(np.linspace(0.0, s[-1], n), s, np.log(zk))
    return calib.epipolar_curve(uv_left, np.exp(z))


def _window_centres(path: np.ndarray, source: ImageDarkness, level: float, tol: float, step: float) -> np.ndarray:
    """Sliding-window positions along ``path`` where it passes dark thin structure.

    The darkness (of the path's bounding box) is sampled on segments of +-``tol`` px across the
    path; path samples whose maximum exceeds ``level`` form runs; a window is placed at the
    centre of each run and every ``step`` px along long runs.
    """
    pad = int(np.ceil(tol)) + 2
    lo = np.maximum(np.floor(path.min(axis=0)).astype(int) - pad, 0)
    hi = np.minimum(np.ceil(path.max(axis=0)).astype(int) + pad + 1, source.shape[::-1])
    r = source.box((int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])))
    d = np.gradient(path, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    offs = np.arange(-np.ceil(tol), np.ceil(tol) + 1.0)
    mx, my = ((path[:, k, None] + offs * normal[:, k, None] - lo[k]).astype(np.float32) for k in (0, 1))
    diff = cv2.remap(r.diff, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    closed = cv2.remap(r.closed, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = diff.astype(np.float32) / (closed.astype(np.float32) + np.float32(r.eps))
    hot = prof.max(axis=1) > level
    edges = np.diff(np.concatenate([[0], hot.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    centres = []
    for a, b in zip(starts, ends):
        n = max(int(np.ceil((b - a) / step)), 1)
        for c in np.linspace(a, b - 1, n + 2)[1:-1] if n > 1 else [(a + b - 1) / 2.0]:
            centres.append(path[int(round(c))])
    return np.array(centres).reshape(-1, 2)


def _search_crop(centres: np.ndarray, left, window: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """The crop of the right image (x0, y0, x1, y1) that should hold the band of every sliding window.

    A window either holds the right thread's tip or crosses the thread elsewhere, so the right
    thread spans about the left band shifted by the offset of one of the windows from the left
    tip: the crop is the union of those shifted bands and of the windows, plus a margin of
    10 % + 32 px (the whole image without a left band). Its corner is on even pixels, so the
    half-resolution stage of ``binarize`` (2x2 blocks) has the blocks of the whole image and the
    band is the one the whole image would give.
    """
    h, w = shape
    if left.band is None:
        return 0, 0, w, h
    x0, y0, x1, y1 = left.band.box
    m = 0.1 * max(x1 - x0, y1 - y0) + 32.0
    half = window / 2.0 + 1.0
    shift = centres - left.tip
    lo = np.minimum(np.array([x0, y0]) + shift, centres - half).min(axis=0) - m
    hi = np.maximum(np.array([x1, y1]) + shift, centres + half).max(axis=0) + m
    return int(max(lo[0], 0)) & ~1, int(max(lo[1], 0)) & ~1, int(min(hi[0], w)), int(min(hi[1], h))


def _window_band(source: ImageDarkness, crop: ImageDarkness, params, centre: np.ndarray,
                 window: int, reach: np.ndarray | None = None) -> Band | None:
    """``binarize`` for one sliding window, on the crop ``crop`` (a view of ``source``) where possible;
    ``reach``: a second point whose box's pieces join the band (as the grasp click's in ``binarize``).

    Binarising (connected pieces, contours) the crop instead of the whole image is several times
    faster; the windows share the crop's grey channel and coarse darkness. If the band reaches a
    crop edge that is not an image edge (thread cut off), the whole image is used instead: only the
    band's extent (``binarize.band_extent``) has then been computed in vain.
    """
    h, w = source.shape
    for r in (crop, source) if crop is not source else (source,):
        bx0, by0, bx1, by1 = r.region
        try:
            t, floor, extent = band_extent(r, params, centre - (bx0, by0), None if reach is None else reach - (bx0,
                                                                                                               by0),
                                           roi_size=window)
        except NotFoundError:
            return None
        ex0, ey0, ex1, ey1 = extent
        cut = ((ex0 <= 0 < bx0) or (ey0 <= 0 < by0) or (ex1 >= bx1 - bx0 and bx1 < w)
               or (ey1 >= by1 - by0 and by1 < h))
        if not cut or r is source:
            try:
                band = band_mask(r, params, t, floor, extent)
            except NotFoundError:  # texture in this window
                return None
            return replace(band, x0=band.x0 + bx0, y0=band.y0 + by0)
    return None


def _inside(box: tuple[int, int, int, int], roi: tuple[float, float, float, float]) -> bool:
    return box[0] <= roi[0] and box[1] <= roi[1] and roi[2] <= box[2] and roi[3] <= box[3]


def _touches_border(extent: np.ndarray, box: tuple[int, int, int, int], shape: tuple[int, int]) -> bool:
    """An outline whose bounding box ``extent`` (u_min, v_min, u_max, v_max: ``ccic.contour_boxes``) comes
    within 1.5 px of a band edge that is not an image edge (so it was cut off there)."""
    x0, y0, x1, y1 = box
    h, w = shape
    u0, v0, u1, v1 = extent
    return bool((x0 > 0 and u0 < x0 + 1.5) or (y0 > 0 and v0 < y0 + 1.5)
                or (x1 < w and u1 > x1 - 2.5) or (y1 < h and v1 > y1 - 2.5))


class _PointSet:
    """Points seen so far, with a vectorised nearness test (texture: thousands of tip candidates)."""

    def __init__(self) -> None:
        self._pts = np.empty((64, 2))
        self._n = 0

    def near(self, p: np.ndarray, radius: float) -> bool:
        d = self._pts[:self._n] - p
        return bool(np.any(np.einsum("ij,ij->i", d, d) < radius * radius))

    def add(self, p: np.ndarray) -> None:
        if self._n == len(self._pts):
            self._pts = np.vstack([self._pts, np.empty_like(self._pts)])
        self._pts[self._n] = p
        self._n += 1


def find_right_tip(right: np.ndarray, left, calib: StereoCalibration, params,
                   geometry: StereoGeometry | None = None, reach: bool = False) -> RightThread:
    """III-B: the right thread and its tip for a ``LeftDetection`` ``left`` (Eq. 8-9).

    ``reach``: every window's band also holds the pieces near the left grasp shifted by the window's
    disparity (a right thread broken by a gap, whose pieces beyond it the window's band cut off).

    The epipolar curve is walked over the depths of ``geometry.search_stages``, stage by stage:
    the next stage only when nothing in the last one matches (``_right_tip_along``).

    Raises ``NotFoundError`` (of the first search of the right image; that the curve misses the
    image only when no stage reaches it) when no candidate along the epipolar curve
    correlates with the left thread by at least ``ipdic.min_correlation`` in the working volume,
    ``ipdic.min_correlation_beyond`` in the later stages.
    """
    geometry = geometry or stereo_geometry(calib, params.ipdic)
    source = ImageDarkness(right, params)
    outside, failure = None, None  # the curve outside the right image; the first search that failed
    # windows where the curve passes the left threshold's darkness first; a fainter crossing
    # (``ipdic.window_level_frac``) only when none of those matches (texture would take the windows)
    for frac in dict.fromkeys((1.0, min(1.0, params.ipdic.window_level_frac))):
        for stage, ranges in enumerate(geometry.search_stages()):
            paths = []
            for depths in ranges:
                try:
                    paths.append(epipolar_path(calib, left.tip, depths))
                except NotFoundError as exc:  # this stretch of the curve lies outside the right image
                    outside = outside or exc
            # beyond the working volume a match must be surer: it is where a thread is not expected
            least = params.ipdic.min_correlation if stage == 0 else params.ipdic.min_correlation_beyond
            try:
                if paths:
                    return _right_tip_along(paths, source, left, calib, params, least, frac, reach)
            except NotFoundError as exc:
                failure = failure or exc
    raise failure or outside


def _right_tip_along(paths: list[np.ndarray], source: ImageDarkness, left, calib: StereoCalibration, params,
                     min_correlation: float, level_frac: float = 1.0, reach: bool = False) -> RightThread:
    """``find_right_tip`` along the stretches ``paths`` of the epipolar curve (original right pixels),
    the best candidate of Eq. 9 at least ``min_correlation``; windows where the curve passes
    ``level_frac`` times the left threshold's darkness.

    The sliding windows are taken in order along the curve, at most ``ipdic.max_windows`` of them
    (a thread gives one to six; texture crossing the curve gives dozens, each costing a pass over
    the image); a window inside a band already traced reuses it.
    """
    ip = params.ipdic
    level = (level_frac * float(left.band.threshold) if left.band is not None
             else float(params.binarize.min_contrast))
    # at most max_windows: more means texture along the curve, and each window costs a pass
    centres = np.vstack([_window_centres(p, source, level, ip.tip_epipolar_px, ip.search_step_px)
                         for p in paths])[:ip.max_windows]
    if not len(centres):
        raise NotFoundError("nothing dark crosses the tip's epipolar line in the right image")
    path = np.vstack(paths)
    left_arc = min(float(ip.corr_arc_px), 0.45 * ccic_mod.closed_length(left.contour))
    sig_left = lru_cache(maxsize=None)(lambda a: contour_signature(left.contour, a, ip.corr_samples))
    line = calib.epipolar_line(left.tip)
    half = ip.search_window_px / 2.0
    best: tuple[float, RightThread] | None = None
    seen_tips = _PointSet()
    bands_done: list[tuple[Band, list[np.ndarray], np.ndarray, list]] = []
    scores: list = []
    shape = source.shape
    box = _search_crop(centres, left, int(ip.search_window_px), shape)
    crop = source if box == (0, 0, shape[1], shape[0]) else source.view(box)
    for c in centres:
        roi = (c[0] - half, c[1] - half, c[0] + half, c[1] + half)
        # a window inside an already traced band reuses it, unless a candidate there is cut off
        # by that band's border (dark structure not connected to the band's seed)
        # (a last attempt: the band reaching the left grasp shifted by this window's disparity, for a
        # candidate bridged across a gap to a piece the window's band cut off)
        reuse = [bc for bc in bands_done if _inside(bc[0].box, roi)]
        shifted = left.grasp + (c - left.tip)
        for attempt in ((reuse[:1], [shifted]) if reach else (reuse[:1], [None], [shifted])):
            if not attempt:
                continue
            band_contours = attempt[0]
            if band_contours is None or isinstance(band_contours, np.ndarray):
                towards = band_contours
                band = _window_band(source, crop if towards is None else source, params, c,
                                    int(ip.search_window_px), towards)
                if band is None:
                    break
                thin = three_layer_contour(band.mask, params.contour.max_iterations)
                gaps: list = []
                band, traced = bridge_gaps(band, [band.to_original(q) for q in trace_contours(thin)], params, gaps)
                band_contours = (band, traced, ccic_mod.contour_boxes(traced), gaps)
                bands_done.append(band_contours)
            band, contours, boxes, gaps = band_contours
            cut_off = False
            for cand in ccic_mod.roi_candidates(contours, roi, c, params, band.scale, boxes):
                if not cand.valid:
                    continue
                if _touches_border(boxes[cand.contour], band.box, shape):
                    cut_off = True
                    continue
                tip_c = contours[cand.contour][cand.tip_index]
                if seen_tips.near(tip_c, 2.0):
                    continue
                seen_tips.add(tip_c)
                closed = ccic_mod.close_from_tip(contours[cand.contour], cand.tip_index)
                tip, width, _ = ccic_mod.centreline_tip(closed, band.scale, params.ccic.tip_offset,
                                                        params.ccic.fibre_ratio)
                tip_u = calib.right.undistort(tip.reshape(1, 2))[0]
                if abs(tip_u @ line[:2] + line[2]) > ip.tip_epipolar_px:
                    continue
                # Eq. 9 over the same arc on both sides: a right outline shorter than the left one
                # (its mask broke further along) is compared over the arc it has, down to
                # corr_min_arc_share of the left's (a short blob does not match over a few px)
                arc = max(min(left_arc, 0.45 * ccic_mod.closed_length(closed)), ip.corr_min_arc_share * left_arc)
                cor = pearson(contour_signature(closed, arc, ip.corr_samples), sig_left(arc))
                scores.append((tip.copy(), cor))
                if best is None or cor > best[0]:
                    holes = ccic_mod.holes_of(contours, cand.contour, closed)
                    if ip.snap_tip:
                        tip = distort(calib.right, _foot_on_line(tip_u[None], line[None]))[0]
                    best = (cor, RightThread(tip, closed[0].copy(), closed, holes, width, band, cor, path, gaps=gaps))
            if not cut_off:
                break
    if best is None or best[0] < min_correlation:
        got = "no candidate" if best is None else f"best correlation {best[0]:.2f}"
        raise NotFoundError(f"no right-image thread matches the left one along the epipolar line ({got})")
    thread = best[1]
    thread.windows = [tuple(c) for c in centres]
    thread.candidates = len(scores)
    thread.scores = scores
    return thread


# ---------------------------------------------------------------------------------------
# III-C: iterative key point matching


@dataclass
class KeypointMatch:
    """Right key points (original pixels, NaN where dropped) and how each one was found."""

    keypoints: np.ndarray      # (G, 2)
    predicted: np.ndarray      # (G, 2) affine predictions (Eq. 12), tip: the right tip
    steps: list                # per key point: "start", "epipolar", "alg3", "alg4", "+epipolar", "+depth"...


def _centreline_on_lines(calib: StereoCalibration, points_u: np.ndarray, lines: np.ndarray, thread: RightThread,
                         tangents_u: np.ndarray) -> np.ndarray:
    """Subpixel right key points: the local centreline intersected with each epipolar line.

    Around each point (undistorted, on its line) three samples one width apart along the thread
    tangent are centred across the thread on the darkness profile (``keypoints.profile_centres``,
    the same refinement as the left key points); the line through them is intersected with the
    epipolar line. This fixes the disparity to subpixel without a long profile along an oblique
    line. Points whose line meets the local centreline at less than ~9 deg, or whose
    intersection falls beyond the samples, keep their crossing. Returns original right pixels.
    """
    n = len(points_u)
    w = float(thread.width)
    t = tangents_u / np.maximum(np.linalg.norm(tangents_u, axis=1, keepdims=True), 1e-12)
    nrm = np.column_stack([-t[:, 1], t[:, 0]])
    offs = np.array([-w, 0.0, w])
    samples = (points_u[:, None, :] + offs[None, :, None] * t[:, None, :]).reshape(-1, 2)
    q = distort(calib.right, np.vstack([samples, samples + np.repeat(nrm, 3, axis=0)]))
    s_o, d_o = q[:3 * n], q[3 * n:] - q[:3 * n]
    d_o /= np.maximum(np.linalg.norm(d_o, axis=1, keepdims=True), 1e-12)
    band = thread.band
    centred = profile_centres(s_o, d_o, band.darkness, np.array([band.x0, band.y0], float), w, band.threshold)
    c = calib.right.undistort(centred).reshape(n, 3, 2)
    m = c.mean(axis=1)
    u = c[:, 2] - c[:, 0]
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    den = np.einsum("ij,ij->i", lines[:, :2], u)
    ok = np.abs(den) >= 0.15
    step = -(np.einsum("ij,ij->i", lines[:, :2], m) + lines[:, 2]) / np.where(ok, den, 1.0)
    ok &= np.abs(step) <= 1.5 * w
    out_u = np.where(ok[:, None], m + step[:, None] * u, points_u)
    return distort(calib.right, out_u)


def _undistort_rings(camera, rings: list[np.ndarray]) -> list[np.ndarray]:
    """``camera.undistort`` of several outlines in one batch."""
    pts = camera.undistort(np.vstack(rings).astype(float))
    return np.split(pts, np.cumsum([len(q) for q in rings])[:-1])


def _depths_of_pairs(calib: StereoCalibration, xl: np.ndarray, xr: np.ndarray,
                     k_inv: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Left-frame 3D points of undistorted pixel pairs ``(N, 2)``: least-squares depth on the left ray.

    With ``X = z r`` (left ray ``r``, z = 1) and the right normalised point ``n``:
    ``(z a + T)_xy = n (z a + T)_z`` for ``a = R r`` is linear in ``z``. ``k_inv`` may pass the
    inverses of the left and right ``K``.
    """
    kl_inv, kr_inv = k_inv or (np.linalg.inv(calib.left.K), np.linalg.inv(calib.right.K))
    rays = xl @ kl_inv[:, :2].T + kl_inv[:, 2]
    return rays * _ray_scales(calib, rays @ calib.R.T, xr, kr_inv)[:, None]


def _ray_scales(calib: StereoCalibration, a: np.ndarray, xr: np.ndarray, kr_inv: np.ndarray) -> np.ndarray:
    """The ``z`` of ``_depths_of_pairs`` for left rays already rotated into the right frame
    (``a = R r``, (N, 3)) and undistorted right pixels ``xr`` (N, 2); ``kr_inv`` the right ``K^-1``."""
    n = (xr @ kr_inv[:, :2].T + kr_inv[:, 2])
    n = n[:, :2] / n[:, 2:]
    coef = a[:, :2] - n * a[:, 2:3]
    rhs = n * calib.T[2] - calib.T[:2]
    return np.einsum("ij,ij->i", coef, rhs) / np.maximum(np.einsum("ij,ij->i", coef, coef), 1e-18)


# ``far_end``: outline arc (px) kept on either side of the far end for ``ccic.centreline_tip``, whose
# width and axis windows reach at most 40 px or 6 widths from the end (a wider thread: whole outline)
_END_WINDOW_PX = 64.0


def far_end(closed: np.ndarray, scale: int, params) -> np.ndarray | None:
    """Centreline end of the thread's other end (where it enters the tissue), original pixels.

    ``closed`` starts at the tip; the other end is the sharpest convex turn (Eq. 5, signed) of
    the outline between 30 % and 70 % of its arc length, moved onto the centreline like the tip
    (``ccic.centreline_tip``, given only the outline within ``_END_WINDOW_PX`` of arc of the turn:
    it selects the same outline points as on the whole outline - barring an arc length that equals
    one of its window bounds to the last bit - at a fraction of the cost on long threads). None
    when no turn there reaches ``ccic.min_tip_angle``.
    """
    pts = np.asarray(closed, dtype=float)
    s = ccic_mod.arc_length(pts)
    # Eq. 5 needs eta_1 of arc on both sides: evaluate it on the middle part plus that margin only
    reach = 2.0 * params.ccic.eta_1 + 2.0
    lo = int(np.searchsorted(s, 0.3 * s[-1] - reach))
    hi = int(np.searchsorted(s, 0.7 * s[-1] + reach, side="right"))
    part, s_part = pts[lo:hi], s[lo:hi]
    if len(part) < 3:
        return None
    ang = ccic_mod.angle_change(part, params.ccic.eta_1, signed=True)
    mid = (s_part > 0.3 * s[-1]) & (s_part < 0.7 * s[-1]) & np.isfinite(ang)
    if not mid.any():
        return None
    convex = ang * _convex_sign(pts)  # > 0 at convex turns
    j = int(np.flatnonzero(mid)[np.argmax(convex[mid])])
    if np.degrees(convex[j]) < params.ccic.min_tip_angle:
        return None
    i = lo + j
    w = _END_WINDOW_PX
    if 0.3 * s[-1] > 2.0 * w:  # the window does not wrap round the outline's start
        head = int(np.searchsorted(s, s[i] + w, side="right"))
        tail = int(np.searchsorted(s, s[i] - w, side="left"))
        end, width, _ = ccic_mod.centreline_tip(np.vstack([pts[i:head], pts[tail:i]]), scale, params.ccic.tip_offset)
        if 6.0 * width < w - 2.0:
            return end
    end, _, _ = ccic_mod.centreline_tip(np.roll(pts, -int(i), axis=0), scale, params.ccic.tip_offset)
    return end


def _convex_sign(pts: np.ndarray) -> float:
    """+1 if convex turns of this outline have a positive signed ``angle_change``, else -1."""
    x, y = pts[:, 0], pts[:, 1]
    area = x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]
    return 1.0 if area > 0 else -1.0


def far_end_pair(calib: StereoCalibration, left, thread: "RightThread", params
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Left/right pixels of the thread's far end, ``(2, 2)`` original and ``(2, 2)`` undistorted, if
    both views show it consistently (within ``ipdic.tip_epipolar_px`` of each other's epipolar line),
    else None."""
    if left.band is None:
        return None
    fl = far_end(left.contour, left.band.scale, params)
    fr = None if fl is None else far_end(thread.contour, thread.band.scale, params)
    if fr is None:
        return None
    pair_u = np.vstack([calib.left.undistort(fl.reshape(1, 2)), calib.right.undistort(fr.reshape(1, 2))])
    line = calib.epipolar_lines_undistorted(pair_u[:1])[0]
    if abs(line[:2] @ pair_u[1] + line[2]) > params.ipdic.tip_epipolar_px:
        return None
    return np.array([fl, fr]), pair_u


def _thread_arc(outline: np.ndarray, far_point: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Arc position along the thread (tip = 0) of points near a closed outline starting at the tip.

    Each point takes the arc length of its nearest outline vertex; vertices past the one nearest
    to ``far_point`` (the other side of the thread, walked back) are mapped onto the first side's
    scale. The last entry is ``far_point``'s own position.
    """
    s = ccic_mod.arc_length(outline)
    total = ccic_mod.closed_length(outline, s)
    _, j = cKDTree(outline).query(np.vstack([points, far_point]))
    far_index = j[-1]
    sf = s[far_index]
    return np.where(j <= far_index, s[j], sf * (total - s[j]) / max(total - sf, 1e-9))


def _interpolated_right(calib: StereoCalibration, kl_u: np.ndarray, kr_u: np.ndarray, good: np.ndarray,
                        fill: np.ndarray, arc: np.ndarray, far: tuple[float, np.ndarray, np.ndarray] | None,
                        k_inv: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Right points (undistorted) of key points ``fill`` from depths interpolated between ``good`` ones.

    Depth is interpolated linearly in the thread arc length ``arc`` of the key points (held
    constant beyond the outermost good points); ``far`` = (arc, left, right undistorted pixels)
    of the thread's far end adds one more good point beyond the grasp. The left ray at the
    interpolated depth is projected into the right camera. ``k_inv`` as in ``_depths_of_pairs``.
    """
    a_good, xl, xr = arc[good], kl_u[good], kr_u[good]
    if far is not None:
        a_good = np.append(a_good, far[0])
        xl, xr = np.vstack([xl, far[1]]), np.vstack([xr, far[2]])
    order = np.argsort(a_good)
    z_good = _depths_of_pairs(calib, xl, xr, k_inv)[:, 2]
    z = np.interp(arc[fill], a_good[order], z_good[order])
    rays = np.linalg.solve(calib.left.K, np.column_stack([kl_u[fill], np.ones(len(fill))]).T).T
    return _pinhole(calib.right.K, calib.to_right(rays * z[:, None]))


def crossing_angles(calib: StereoCalibration, kl_u: np.ndarray) -> np.ndarray:
    """Angle (rad, 0..pi/2) at which the left thread, through its key points ``kl_u`` (undistorted,
    in thread order), meets each key point's epipolar line (through the left epipole); the thread's
    direction at a key point is the chord from the one before, so a step's angle does not depend on
    the key points after it.

    Where the thread runs almost along the epipolar lines, the crossing of the line with the right
    thread is ill-conditioned: an error ``e`` across the thread moves it by ``e / sin(angle)``
    along the line (and the depth with it).
    """
    if len(kl_u) < 2:
        return np.full(len(kl_u), np.pi / 2)
    tangent = np.diff(kl_u, axis=0)
    tangent = np.vstack([tangent[:1], tangent])  # from the key point before (the first: to the next)
    e = calib.epipole_left
    along = e[2] * kl_u - e[:2]  # direction of each key point's epipolar line
    cross = np.abs(tangent[:, 0] * along[:, 1] - tangent[:, 1] * along[:, 0])
    norm = np.linalg.norm(tangent, axis=1) * np.linalg.norm(along, axis=1)
    return np.arcsin(np.clip(cross / np.maximum(norm, 1e-12), 0.0, 1.0))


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
    steps = ["start"]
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

    def update2(k: int, pred: np.ndarray, last_r: np.ndarray) -> tuple[np.ndarray, str]:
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
            step = "alg3"
            a = tip.arc[int(near)]
            use = update2_rings("far") if min(a, tip.arc[-1] - a) < near_tip_arc else tip
            try:
                point = out_of_edge_refinement(pred, use, width, params).point
            except NotFoundError:
                point = None
        else:
            step = "alg4"
            res = on_edge_refinement(tip, int(near), last_r, width, params)
            point = None if res is None else res[0]
        if point is None:
            point, step = pred, step + "-failed"
        if epi:
            c, ok = nearest_crossings(k, point[None])
            if ok[0]:
                point, step = c[0], step + "+epipolar"
        return point, step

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
                steps.extend(["epipolar"] * n_final)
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
            point, step = (point[n_final], "epipolar") if ok[n_final] else update2(k, pred_k, last_r)
        else:
            pred_k = predict(np.array([k]), anchor[k - 1][None])[0]
            point, step = update2(k, pred_k, last_r)
        pred_u_all[k] = pred_k
        if epi:
            snapped[k] = step.endswith("epipolar")
            if abs(point @ lines[k][:2] + lines[k][2]) > ip.max_epipolar_px:
                steps.append(step + "+dropped")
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
                steps[k] = steps[k].replace("+dropped", "") + "+depth"
    ok = np.all(np.isfinite(out_u), axis=1)
    out = np.full((g, 2), np.nan)
    out[ok] = distort(calib.right, out_u[ok])
    if snapped.any():
        out[snapped] = refined
    out[0] = start
    pred_all = distort(calib.right, pred_u_all)
    return KeypointMatch(out, pred_all, steps)
