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

"""3D reconstruction: triangulated key point pairs -> smooth curve, length, poses.

Paper Section III-C (end): the key point correspondences W^{S,l}_{1,G} <-> W^{S,r}_{1,G} are
triangulated with the calibration and "connected and smoothed in sequence" into the thread's
spatial shape; Section IV-C measures the tip-to-grasp length along it.

Smoothing (``smoothing: depth_spline``): the left key points lie on the thread's centreline
to a fraction of a pixel, whereas a right-image error along the epipolar line moves the
triangulated point along the left viewing ray (depth error ~ Z^2 / (f B) per pixel of
disparity, often a few tenths of a millimetre, which zig-zags the curve and lengthens it).
So only the depth is smoothed: each key point keeps its left viewing ray, and its depth
along that ray is fitted, as a function of the left-image arc length, with a penalised cubic
smoothing spline (weights 1 / sigma_Z^2, sigma_Z = Z^2 / (f B) * ``disparity_noise_px``, less where the
thread crosses the epipolar lines steeply: ``across_noise_px / sin(angle)``, ``depth_sigmas``;
smoothing strength by generalised cross-validation, capped so the fit stays within the
expected noise; key points beyond ``outlier_sigma`` sigmas of their neighbours' prediction are refitted
without them, softly: a weight falling from 1 to 0 over 3/4 to 5/4 of it, so results vary continuously). An
interpolating cubic spline (chord-length parameter) through the corrected points gives the
curve. Curvature in the image is untouched, so curved threads are not shortened.
``smoothing: none`` interpolates the raw triangulated points (the paper's plain version).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from ..geometry.calibration import StereoCalibration
from ..errors import InputError, NotFoundError
from ..geometry.pose import Pose
from ..params import ReconstructionConfig
from .depth_fill import crossing_angles
from .depth_weights import _depth_weights, _refill


#: samples of the spline per key point interval for its length and the arc-length resampling: a quadrature
#: resolution (the length converges far below the thread's own error), no tuning choice
_LENGTH_SAMPLES_PER_SEGMENT = 64


_GCV_LAMBDAS = np.logspace(-14, 4, 91)  # ``_smooth_depths``: the log grid of smoothing weights, ascending


class ReconstructionError(NotFoundError):
    """The key point pairs do not give a trustworthy 3D curve (reprojection error too large)."""


@dataclass
class Reconstruction:
    """3D thread from tip to grasp (metres, left optical frame)."""

    points: np.ndarray             # (N, 3) smoothed curve samples, tip first, grasp last
    raw_points: np.ndarray         # (G, 3) triangulated key point pairs (after merging duplicates)
    keypoints_3d: np.ndarray       # (G, 3) the key points on the smoothed curve
    length: float                  # metres along the smoothed curve, tip to grasp
    tip_pose: Pose
    grasp_pose: Pose
    path_orientations: np.ndarray  # (N, 4) quaternions x, y, z, w, same convention as the poses
    reprojection_error: float      # mean over key point pairs (original pixels)
    point_errors: np.ndarray       # (G,) per pair reprojection error (px)


def _quaternions(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(N, 4)`` (x, y, z, w) of rotation matrices ``(N, 3, 3)``.

    A matrix gives its quaternion, up to scale, in four ways: led by ``4 w^2 = 1 + trace`` or by
    ``4 q_i^2 = 1 - trace + 2 m_ii``, the other components being sums and differences of opposite
    off-diagonal elements. The one with the largest leading term (the best conditioned) is taken
    per matrix and normalised: the choice and arithmetic of scipy's ``Rotation.from_matrix`` (the
    same values, checked bit for bit with scipy 1.17), without its per-call overhead."""
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    trace = m00 + m11 + m22
    cases = np.stack([  # (4 cases, 4 components, N)
        [1.0 - trace + 2.0 * m00, m10 + m01, m20 + m02, m21 - m12],
        [m01 + m10, 1.0 - trace + 2.0 * m11, m21 + m12, m02 - m20],
        [m02 + m20, m12 + m21, 1.0 - trace + 2.0 * m22, m10 - m01],
        [m21 - m12, m02 - m20, m10 - m01, 1.0 + trace],
    ])
    choice = np.argmax(np.stack([m00, m11, m22, trace]), axis=0)
    q = cases[choice, :, np.arange(len(m))]  # (N, 4)
    return q / np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3])[:, None]


#: ``reconstruction.pose_z``: where the z axis of the poses points (x is along the thread)
POSE_Z_AXES = ("towards_camera", "into_scene")


def orientations(points: np.ndarray, tangents: np.ndarray, z_axis: str = "towards_camera") -> np.ndarray:
    """Quaternions ``(N, 4)`` (x, y, z, w): x axis along ``tangents``, z axis towards the
    camera (``-points``, the reversed viewing ray) made orthogonal to x, y = z cross x.
    ``z_axis="into_scene"``: z along the viewing ray instead (a gripper's approach axis), y
    reversed with it so that the frame stays right-handed."""
    if z_axis not in POSE_Z_AXES:
        raise InputError(f"pose z axis must be one of {POSE_Z_AXES}, got {z_axis!r}")
    x = tangents / np.linalg.norm(tangents, axis=1, keepdims=True)
    view = (-1.0 if z_axis == "towards_camera" else 1.0) * points / np.linalg.norm(points, axis=1, keepdims=True)
    z = view - np.einsum("ij,ij->i", view, x)[:, None] * x
    nz = np.linalg.norm(z, axis=1)
    degenerate = nz < 1e-6  # tangent along the viewing ray: use "up" (-y of the camera) instead
    if degenerate.any():
        for fallback in (np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])):
            zf = fallback - (x[degenerate] @ fallback)[:, None] * x[degenerate]
            nf = np.linalg.norm(zf, axis=1)
            ok = nf > 1e-6
            idx = np.flatnonzero(degenerate)[ok]
            z[idx], nz[idx] = zf[ok], nf[ok]
            degenerate[idx] = False
    z /= nz[:, None]
    y = np.cross(z, x)
    return _quaternions(np.stack([x, y, z], axis=2))


def _check_pairs(kp_left: Any, kp_right: Any) -> tuple[np.ndarray, np.ndarray]:
    kl = np.asarray(kp_left, dtype=float)
    kr = np.asarray(kp_right, dtype=float)
    if kl.ndim != 2 or kl.shape[1] != 2 or kr.shape != kl.shape:
        raise InputError(f"key points must be two (G, 2) arrays of equal shape, got {kl.shape} and {kr.shape}")
    if len(kl) < 2:
        raise InputError(f"need at least 2 key point pairs (tip and grasp), got {len(kl)}")
    if not (np.all(np.isfinite(kl)) and np.all(np.isfinite(kr))):
        raise InputError("key points contain NaN or infinite values")
    return kl, kr


def _merge_duplicates(kl: np.ndarray, kr: np.ndarray, min_spacing_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Drop key points closer than ``min_spacing_px`` (left image) to the previous kept one.
    The tip (first) and the grasp (last) are always kept; inner points too close to the grasp
    are dropped instead."""
    sp = max(min_spacing_px, 1e-9)
    if np.all(np.linalg.norm(np.diff(kl, axis=0), axis=1) >= sp):
        return kl, kr  # every point is far enough from its predecessor: nothing to merge
    keep = [0]
    for i in range(1, len(kl) - 1):
        if np.linalg.norm(kl[i] - kl[keep[-1]]) >= sp:
            keep.append(i)
    last = len(kl) - 1
    while len(keep) > 1 and np.linalg.norm(kl[last] - kl[keep[-1]]) < sp:
        keep.pop()
    if np.linalg.norm(kl[last] - kl[keep[-1]]) < sp:
        raise InputError("tip and grasp key points coincide: no thread to reconstruct")
    keep.append(last)
    return kl[keep], kr[keep]


def _second_difference(t: np.ndarray) -> np.ndarray:
    """``(N-2, N)`` operator: second derivative at the inner nodes of the non-uniform grid
    ``t``, rows scaled by sqrt of their interval so ``||D f||^2 ~ integral f''^2 dt``."""
    n = len(t)
    h = np.diff(t)
    h1, h2 = h[:-1], h[1:]
    D = np.zeros((n - 2, n))
    rows = np.arange(n - 2)
    scale = np.sqrt(0.5 * (h1 + h2)) * 2.0 / (h1 + h2)
    D[rows, rows] = scale / h1
    D[rows, rows + 1] = -scale * (1.0 / h1 + 1.0 / h2)
    D[rows, rows + 2] = scale / h2
    return D


def _smooth_depths(t: np.ndarray, depth: np.ndarray, sigma: np.ndarray, outlier_sigma: float,
                   refuted=None, measured: np.ndarray | None = None, gamma: float = 1.0,
                   weights: np.ndarray | None = None) -> np.ndarray:
    """Penalised smoothing of ``depth(t)``: minimise ``sum(((f - z)/sigma)^2) + lam ||D f||^2``
    (``D`` the second derivative, the discrete form of a cubic smoothing spline).

    ``lam`` is chosen on a log grid by generalised cross-validation (exact data -> almost no
    smoothing, noisy data -> smoother) and capped by the discrepancy principle
    (``sum(((f - z)/sigma)^2) <= N``), so a coarsely sampled depth profile is not flattened as if
    it were noise. All ``lam`` at once through one eigendecomposition. Depth outliers
    (``_depth_weights``, with ``refuted``) are left out, doubtful ones weighed softly. ``measured`` (optional): only
    those samples are data. The samples without data (and the outliers) take the curve that bends least through the
    fit (3D continuity): a cubic across a gap, a straight line past the data's ends. ``gamma``: the GCV's cost per
    degree of freedom (``_gcv_fit``; > 1 where neighbouring samples' errors are correlated: plain GCV takes that for
    signal and follows it). ``weights`` (optional, one per sample): the data's weights already known (``_refill``),
    no outlier test here.
    """
    data = np.ones(len(t), bool) if measured is None else np.asarray(measured, bool).copy()
    if data.sum() < 2 or (measured is None and len(t) < 4):  # a penalty needs a few points: keep the measurements
        return depth
    span = max(t[data][-1] - t[data][0], 1e-12)
    tn = (t - t[data][0]) / span
    idx = np.flatnonzero(data)
    w = np.ones(len(t))
    if weights is not None:
        w = np.asarray(weights, float)
    elif len(idx) >= 4:
        w[idx] = _depth_weights(tn[idx], depth[idx], sigma[idx], outlier_sigma,
                                None if refuted is None else lambda i, z: refuted(int(idx[i]), z))
    D = _second_difference(tn)
    P = D.T @ D
    fit = _penalised_fit(P, depth, sigma, data & (w >= 1.0), gamma)
    part = data & (w > 0.0) & (w < 1.0)
    if not part.any():
        return fit
    # a point of weight w: its depth moved towards the others' curve by 1 - w (at w = 1 the fit of all the
    # data, as if it were not set aside; towards w = 0 it lies on the others' curve, which it hardly changes)
    blended = depth.copy()
    blended[part] = w[part] * depth[part] + (1.0 - w[part]) * fit[part]
    return _penalised_fit(P, blended, sigma, data & (w > 0.0), gamma)


def _penalised_fit(P: np.ndarray, depth: np.ndarray, sigma: np.ndarray, data: np.ndarray, gamma: float
                   ) -> np.ndarray:
    """The smoothing of ``_smooth_depths`` for the penalty ``P = D'D``: the samples ``data`` are the data
    (sigmas ``sigma``), the others free (the least bent curve through the fit); returns the fit at every
    sample."""
    free = ~data
    S = P[np.ix_(data, data)]
    if free.any():  # the samples without data minimise the penalty given the others: its Schur complement
        solve = np.linalg.solve(P[np.ix_(free, free)], P[np.ix_(free, data)])
        S = S - P[np.ix_(data, free)] @ solve
    s_k = sigma[data]
    fit = np.empty(len(depth))
    fit[data] = _gcv_fit(depth[data] / s_k, S * s_k[:, None] * s_k[None, :], gamma) * s_k
    if free.any():
        fit[free] = -solve @ fit[data]
    return fit


def _gcv_fit(y: np.ndarray, M: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    """The whitened fit ``g = (I + lam M)^-1 y`` (``M`` the penalty in sigma units), ``lam`` by GCV capped
    by the discrepancy principle (``_smooth_depths``); ``M = U diag(mu) U'`` gives every ``lam`` at once.
    ``gamma`` > 1: modified GCV (each degree of freedom of the fit costs ``gamma``), smoother."""
    m = len(y)
    if m < 4:  # too few for cross-validation: the least bent curve through them
        return y
    mu, U = np.linalg.eigh(M)
    mu = np.clip(mu, 0.0, None)
    c = U.T @ y
    shrink = 1.0 / (1.0 + _GCV_LAMBDAS[:, None] * mu[None, :])  # (L, m)
    rss = np.sum(((1.0 - shrink) * c[None, :]) ** 2, axis=1)  # weighted residual, in sigmas^2
    dof = m - gamma * shrink.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        gcv = np.where(dof > 1e-9, m * rss / dof**2, np.inf)
    best = int(np.argmin(gcv))
    allowed = np.flatnonzero(rss <= m)  # discrepancy principle (weights ascending)
    best = min(best, int(allowed.max())) if allowed.size else 0
    return U @ (shrink[best] * c)


def key_sines(calib: StereoCalibration, kl: np.ndarray) -> np.ndarray:
    """Sine of the angle at which the left thread through the key points ``kl`` (original pixels) crosses
    each key point's epipolar line (``depth_fill.crossing_angles``)."""
    return np.sin(crossing_angles(calib, calib.left.undistort(np.asarray(kl, float))))


def depth_sigmas(calib: StereoCalibration, kl: np.ndarray, depth: np.ndarray, rec: ReconstructionConfig,
                 sine: np.ndarray | None = None) -> np.ndarray:
    """The depth error of each key point pair: ``Z^2 / (f B)`` times
    the right point's error along its epipolar line, ``disparity_noise_px``. Where the left thread crosses the
    key point's epipolar line at an angle (``depth_fill.crossing_angles``), the centreline's error across the
    thread, ``across_noise_px``, is ``1 / sin`` of it along the line: the smaller of the two counts, so a pair
    where the thread crosses the lines well is held to its measurement and a mismatch there stands out
    (``across_noise_px`` 0: ``disparity_noise_px`` everywhere). ``sine``: ``key_sines`` when already known."""
    along = np.full(len(depth), float(rec.disparity_noise_px))
    noise = float(rec.across_noise_px)
    if noise > 0.0 and len(kl) >= 2:
        sine = key_sines(calib, kl) if sine is None else sine
        along = np.minimum(along, noise / np.maximum(sine, 1e-6))
    return np.maximum(calib.depth_error(depth, along), 1e-9)


def _right_refutes(calib: StereoCalibration, sine: np.ndarray, rays: np.ndarray, on_right_thread, min_sine: float):
    """``refuted(i, z)`` of ``_depth_weights``: the right image of the left ray ``rays[i]`` (Z = 1)
    at depth ``z`` is off the right thread. Only where the left thread crosses the key point's epipolar
    line with a sine (``key_sines``) of at least ``min_sine``: nearer the lines a depth
    change moves the right image along the thread, hardly across it, and the left key point's own
    centring error (a share of a thick, braided or frayed thread's width) decides whether it lands on
    the right thread, not the depth."""
    def refuted(i: int, z: float) -> bool:
        if sine[i] < min_sine:
            return False
        return not bool(on_right_thread(calib.project(rays[i:i + 1] * z)[1])[0])
    return refuted


def _depth_spline_nodes(calib: StereoCalibration, kl: np.ndarray, xl: np.ndarray, depth: np.ndarray,
                        rec: ReconstructionConfig, on_right_thread, filled: np.ndarray | None = None) -> np.ndarray:
    """``reconstruction.smoothing: depth_spline``: the triangulated ``depth`` of each key point ``kl``
    (``xl`` its normalised left ray) smoothed along the left arc, outliers refitted (``_smooth_depths``;
    ``on_right_thread`` and ``filled`` as in ``reconstruct``); the 3D nodes on the left viewing rays."""
    rays = np.column_stack([xl, np.ones(len(xl))])  # left viewing rays, Z = 1 (``point_at_depth``)
    sine = key_sines(calib, kl) if on_right_thread is not None or float(rec.across_noise_px) > 0.0 else None
    sigma = depth_sigmas(calib, kl, depth, rec, sine)
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kl, axis=0), axis=1))])  # left arc length
    refuted = None if on_right_thread is None else _right_refutes(calib, sine, rays, on_right_thread,
                                                                  float(rec.refute_min_sine))
    weights = None
    if filled is not None:
        depth, weights = _refill(t, depth, sigma, float(rec.outlier_sigma), refuted, filled)
    return rays * _smooth_depths(t, depth, sigma, float(rec.outlier_sigma), refuted, weights=weights)[:, None]


def reconstruct(calib: StereoCalibration, kp_left: Any, kp_right: Any,
                rec: ReconstructionConfig, on_right_thread=None, filled=None) -> Reconstruction:
    """Key point pairs (original pixels, tip first, grasp last) -> ``Reconstruction``.

    ``on_right_thread(uv (N, 2)) -> (N,) bool`` (optional): whether original right pixels lie on
    the right thread; a key point is then not taken for a depth outlier when the depth its
    neighbours give it would put its right image off the thread (``_depth_weights``, ``refute_min_sine``).
    ``filled`` (optional, ``(G,)`` bool): the key points whose depth IPdIC interpolated (``depth_filled``);
    they follow the measured depths' outliers (``_refill``).

    ``rec`` the ``reconstruction`` parameters. Raises ``InputError`` for malformed key points
    and ``ReconstructionError`` (a ``NotFoundError``) when the mean reprojection error of the
    triangulated pairs exceeds ``max_reprojection_error_px`` or a point lies behind a camera.
    """
    kl, kr = _check_pairs(kp_left, kp_right)
    kl, kr = _merge_duplicates(kl, kr, float(rec.min_keypoint_spacing_px))
    xl = calib.left.undistort_normalized(kl)
    raw, err = calib.triangulate(kl, kr, left_normalized=xl)
    if not np.all(np.isfinite(err)):
        raise ReconstructionError(f"{int((~np.isfinite(err)).sum())} key point pair(s) triangulate behind a camera")
    mean_err = float(err.mean())
    limit = float(rec.max_reprojection_error_px)
    if mean_err > limit:
        raise ReconstructionError(f"mean reprojection error {mean_err:.2f} px exceeds {limit:g} px: "
                                  "left and right key points do not match")

    if filled is not None and len(filled) != len(kl):  # merged duplicates: no interpolated depths told apart
        filled = None
    nodes = _depth_spline_nodes(calib, kl, xl, raw[:, 2], rec, on_right_thread, filled) \
        if rec.smoothing == "depth_spline" else raw.copy()
    return curve_through(nodes, rec, raw, err)


def curve_through(nodes: np.ndarray, rec: ReconstructionConfig, raw: np.ndarray, err: np.ndarray) -> Reconstruction:
    """The ``Reconstruction`` whose curve interpolates the 3D ``nodes`` (tip first, grasp last; a cubic spline,
    chord-length parameter): its length, equally spaced samples and poses. ``raw`` the triangulated pairs and
    ``err`` their reprojection errors (px), kept in the result."""
    seg = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    if np.any(seg < 1e-12):
        raise InputError("consecutive key points triangulate to the same 3D point")
    u = np.concatenate([[0.0], np.cumsum(seg)])
    curve = make_interp_spline(u, nodes, k=min(3, len(u) - 1))
    frac = np.arange(_LENGTH_SAMPLES_PER_SEGMENT) / _LENGTH_SAMPLES_PER_SEGMENT
    dense_u = np.append((u[:-1, None] + np.diff(u)[:, None] * frac[None, :]).ravel(), u[-1])
    dense = curve(dense_u)
    step = np.diff(dense, axis=0)  # segment lengths: np.linalg.norm(step, axis=1), ~5x faster
    cum = np.concatenate([[0.0], np.cumsum(np.sqrt(step[:, 0] ** 2 + step[:, 1] ** 2 + step[:, 2] ** 2))])
    length = float(cum[-1])

    n_out = max(2, int(np.ceil(length / float(rec.sample_spacing_m))) + 1)
    u_out = np.interp(np.linspace(0.0, length, n_out), cum, dense_u)  # equal arc length spacing
    points = curve(u_out)
    points[0], points[-1] = nodes[0], nodes[-1]
    tangents = curve.derivative()(u_out)
    quats = orientations(points, tangents, rec.pose_z)
    return Reconstruction(
        points=points, raw_points=raw, keypoints_3d=nodes, length=length,
        tip_pose=Pose(points[0].copy(), quats[0].copy()),
        grasp_pose=Pose(points[-1].copy(), quats[-1].copy()),
        path_orientations=quats, reprojection_error=float(err.mean()), point_errors=err,
    )
