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

"""Depth fill: right points of unmatched key points from the depths of matched neighbours."""
from __future__ import annotations

import numpy as np

from ..geometry.camera import distort
from ..geometry.calibration import StereoCalibration
from ..left.grasp import profile_centres
from .right_tip import RightThread
from .rig_geometry import _pinhole


def _centreline_on_lines(calib: StereoCalibration, points_u: np.ndarray, lines: np.ndarray, thread: RightThread,
                         tangents_u: np.ndarray, min_sine: float, pale_core: float = 0.0) -> np.ndarray:
    """Subpixel right key points: the local centreline intersected with each epipolar line.

    Around each point (undistorted, on its line) three samples one width apart along the thread
    tangent are centred across the thread on the darkness profile (``keypoints.profile_centres``,
    the same refinement as the left key points); the line through them is intersected with the
    epipolar line. This fixes the disparity to subpixel without a long profile along an oblique
    line. Points whose line meets the local centreline at an angle whose sine is below ``min_sine``
    (``ipdic.subpixel_min_sine``), or whose intersection falls beyond the samples, keep their crossing.
    ``pale_core``: ``ipdic.pale_core_widths`` (a pale-cored thread's two dark edges centred as one).
    Returns original right pixels.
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
    centred = profile_centres(s_o, d_o, band.darkness, np.array([band.x0, band.y0], float), w, band.threshold,
                              pale_core)
    c = calib.right.undistort(centred).reshape(n, 3, 2)
    m = c.mean(axis=1)
    u = c[:, 2] - c[:, 0]
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    den = np.einsum("ij,ij->i", lines[:, :2], u)
    ok = np.abs(den) >= min_sine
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


def _interpolated_right(calib: StereoCalibration, kl_u: np.ndarray, kr_u: np.ndarray, good: np.ndarray,
                        fill: np.ndarray, arc: np.ndarray, far: tuple[float, np.ndarray, np.ndarray] | None,
                        k_inv: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Right points (undistorted) of key points ``fill`` from depths interpolated between ``good`` ones.

    Depth is interpolated linearly in the thread arc length ``arc`` of the key points (held
    constant beyond the outermost good points); ``far`` = (arc, left, right undistorted pixels)
    of the thread's far end adds one more good point beyond the grasp (or several: arcs (M,),
    left and right (M, 2), e.g. the thread's crossings past the grasp, ``past_grasp``). The left ray at the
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
    return np.arcsin(np.clip(crossing_sine(calib, kl_u, tangent), 0.0, 1.0))


def crossing_sine(calib: StereoCalibration, x_u: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Sine of the angle between the left thread's direction ``tangent`` at ``x_u`` (undistorted, (N, 2) each)
    and the epipolar line through it (through the left epipole)."""
    e = calib.epipole_left
    along = e[2] * x_u - e[:2]  # direction of each point's epipolar line
    cross = np.abs(tangent[:, 0] * along[:, 1] - tangent[:, 1] * along[:, 0])
    norm = np.linalg.norm(tangent, axis=1) * np.linalg.norm(along, axis=1)
    return cross / np.maximum(norm, 1e-12)
