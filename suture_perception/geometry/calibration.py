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

"""Stereo camera calibration: epipolar geometry, triangulation (camera models: ``geometry.camera``; file
readers: ``geometry.calibration_files``; checks of R, T and the rectified baseline: ``geometry.stereo_extrinsics``).

Paper Section III-B (Eq. 8, the fundamental matrix and the epipolar line of the left tip)
and III-C (Eq. 10, the perspective projection ``s [x, 1]^T = C [R, T] [X, 1]^T`` of a
calibrated camera, and the triangulation of key point pairs).

Conventions (docs/architecture.md): 3D points in metres, in the *unrectified* left camera
optical frame; 2D points in pixels of the original (distorted, unrectified) images, arrays
``(N, 2)`` of ``(u, v)``. ``StereoCalibration.R, T`` map left to right:
``X_right = R @ X_left + T``.

File formats:

* ROS ``camera_calibration`` YAML (one file per camera, the layout of
  ``camera_info_manager``): ``image_width``, ``image_height``, ``camera_name``,
  ``camera_matrix``, ``distortion_model``, ``distortion_coefficients``,
  ``rectification_matrix``, ``projection_matrix`` (each matrix ``{rows, cols, data}``).
* OpenCV ``cv2.FileStorage`` YAML/XML (one file for the rig, or several read as one):
  ``geometry.opencv_calibration``.

Distortion models: ``plumb_bob`` (k1, k2, p1, p2, k3) and ``rational_polynomial``
(k1, k2, p1, p2, k3, k4, k5, k6), both as defined by OpenCV.
"""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from ..errors import InputError
from .camera import CameraModel, _points2, _points3
from .calibration_cache import CalibrationCache
from .calibration_files import resolve_translation_unit
from .opencv_calibration import read_opencv_rig, write_opencv_rig
from .stereo_extrinsics import _MAX_BASELINE_M, _RECT_TOL, _extrinsics, _nearest_rotation, _rectified_translation


_DEPTH_RANGES = CalibrationCache()  # ``StereoCalibration.depth_range`` per calibration object


def _skew(t: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])


class StereoCalibration:
    """A calibrated stereo pair: ``X_right = R @ X_left + T`` (metres).

    Provides the fundamental matrix of Eq. 8, epipolar lines/curves, projection of left-frame
    3D points into both original images, and triangulation of pixel pairs.
    """

    def __init__(self, left: CameraModel, right: CameraModel, R: Any, T: Any, translation_unit: str = "m"):
        if not isinstance(left, CameraModel) or not isinstance(right, CameraModel):
            raise InputError("stereo calibration needs two CameraModel objects")
        if left.size != right.size:
            raise InputError(f"stereo cameras have different image sizes: {left.size} vs {right.size}")
        R, T = _extrinsics(R, T)
        baseline = float(np.linalg.norm(T))
        if baseline < 1e-9:
            raise InputError("stereo translation T is zero: not a stereo rig")
        # the unit T (and the right P's translation column) came in; everything is kept in metres
        self.translation_unit = resolve_translation_unit(baseline, translation_unit)
        if self.translation_unit == "mm":
            T, baseline = T * 1e-3, baseline * 1e-3
            P = right.P.copy()
            P[:, 3] *= 1e-3
            right = replace(right, P=P)
        if baseline > _MAX_BASELINE_M:
            raise InputError(f"stereo baseline {baseline:g} m is implausible: T must be in metres "
                             "(or set calibration.translation_unit: mm)")
        self.left = left
        self.right = right
        self.R = _nearest_rotation(R)
        self.T = T
        self.fundamental = self._fundamental()

    def __repr__(self) -> str:
        return (f"StereoCalibration({self.left.name!r}, {self.right.name!r}, size={self.left.size}, "
                f"baseline={self.baseline * 1e3:.3f} mm)")

    @property
    def baseline(self) -> float:
        """Distance between the optical centres (metres)."""
        return float(np.linalg.norm(self.T))

    @property
    def focal_baseline(self) -> float:
        """f B: the right camera's focal length (px) times the baseline; a point at depth Z has a
        disparity of about f B / Z px."""
        return float(self.right.K[0, 0] * self.baseline)

    def depth_error(self, depth, disparity_px: float):
        """The depth change ``Z^2 / (f B)`` times ``disparity_px`` that an error of ``disparity_px``
        pixels of disparity makes at ``depth`` (scalar or array, the unit of the calibration)."""
        return depth ** 2 / self.focal_baseline * disparity_px

    @property
    def image_size(self) -> tuple[int, int]:
        return self.left.size

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_models(cls, left: CameraModel, right: CameraModel, translation_unit: str = "m") -> "StereoCalibration":
        """Recover ``R, T`` from the rectification of a ROS stereo pair.

        With the rectified frames ``Xr1 = R1 X_left``, ``Xr2 = R2 X_right`` and
        ``P2 = Kr [I | t]`` (``t = Kr^-1 P2[:, 3]``, for a horizontal rig ``t = (Tx/fx', 0, 0)``,
        ``Tx = -fx' B``, for a vertical one ``t = (0, Ty/fy', 0)``): ``Xr2 = Xr1 + t``, hence
        ``X_right = R2^T R1 X_left + R2^T t``, i.e.
        ``R = R2^T R1`` and ``T = R2^T t``. The left ``P1`` must have no translation, and both
        P's must share the rectified focal lengths, skew and cy.
        """
        if left.size != right.size:
            raise InputError(f"stereo cameras have different image sizes: {left.size} vs {right.size}")
        P1, P2 = left.P, right.P
        scale = max(abs(P1[0, 0]), 1.0)
        if np.abs(P1[:, 3]).max() > _RECT_TOL * scale:
            raise InputError(f"left camera {left.name!r}: projection matrix has a translation column; "
                             "is it the right camera?")
        same = [(0, 0), (0, 1), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)]
        if any(abs(P1[i, j] - P2[i, j]) > _RECT_TOL * scale for i, j in same) or P1[1, 0] or P2[1, 0]:
            raise InputError("rectified projection matrices of the two cameras are not consistent "
                             "(different rectified fx, fy, skew or cy)")
        t = _rectified_translation(right)
        R1 = _nearest_rotation(left.R)
        R2 = _nearest_rotation(right.R)
        return cls(left, right, R2.T @ R1, R2.T @ t, translation_unit)

    @classmethod
    def from_extrinsics(cls, K1: Any, D1: Any, K2: Any, D2: Any, R: Any, T: Any,
                        image_size: Sequence[int], distortion_model: str = "plumb_bob",
                        names: tuple[str, str] = ("left", "right"), translation_unit: str = "m") -> "StereoCalibration":
        """Build both camera models (R, P via ``cv2.stereoRectify``, alpha 0, zero disparity)
        from intrinsics and the left->right extrinsics. ``image_size`` is ``(width, height)``."""
        try:
            w, h = (int(v) for v in image_size)
        except (TypeError, ValueError):
            raise InputError(f"image_size must be (width, height), got {image_size!r}") from None
        R, T = _extrinsics(R, T)
        # validate intrinsics before handing them to OpenCV
        left = CameraModel(w, h, K1, D1, distortion_model, name=names[0])
        right = CameraModel(w, h, K2, D2, distortion_model, name=names[1])
        if np.linalg.norm(T) < 1e-9:
            raise InputError("stereo translation T is zero: not a stereo rig")
        R1, R2, P1, P2, *_ = cv2.stereoRectify(left.K, left.D, right.K, right.D, (w, h), R, T,
                                               flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
        left = CameraModel(w, h, left.K, left.D, distortion_model, R1, P1, names[0])
        right = CameraModel(w, h, right.K, right.D, distortion_model, R2, P2, names[1])
        _rectified_translation(right)
        return cls(left, right, R, T, translation_unit)

    @classmethod
    def from_yaml_files(cls, left_path: str | os.PathLike, right_path: str | os.PathLike,
                        translation_unit: str = "m") -> "StereoCalibration":
        """Two ROS camera_calibration YAML files (e.g. written by ``camera_calibration``)."""
        return cls.from_models(CameraModel.from_yaml(left_path), CameraModel.from_yaml(right_path), translation_unit)

    @classmethod
    def from_opencv_yaml(cls, path: str | os.PathLike | Sequence[str | os.PathLike],
                         image_size: Sequence[int] | None = None, translation_unit: str = "m") -> "StereoCalibration":
        """OpenCV FileStorage YAML/XML with ``K1, D1, K2, D2, R, T`` (R may be a Rodrigues vector)
        and ``image_width``/``image_height`` or ``size``/``imageSize`` ``[w, h]``. Optional string
        ``distortion_model``; otherwise inferred from the length of D (4 or 5: plumb_bob, 8:
        rational_polynomial).

        ``path`` may be several files read as one (OpenCV's stereo_calib sample writes
        ``intrinsics.yml`` and ``extrinsics.yml``); the camera matrices may also be named ``M1``/``M2``
        or ``cameraMatrix1``/``cameraMatrix2``, the distortion ``distCoeffs1``/``distCoeffs2``
        (``_OPENCV_KEYS``). ``image_size`` (w, h) is used when the files hold no size.
        ``translation_unit`` (m, mm or auto: ``resolve_translation_unit``) is the unit of ``T``;
        the calibration is kept in metres.
        """
        paths = [Path(path)] if isinstance(path, (str, os.PathLike)) else [Path(p) for p in path]
        if not paths:
            raise InputError("stereo calibration: no file given")
        name = ", ".join(str(p) for p in paths)
        m, (w, h), model = read_opencv_rig(paths, name, image_size)
        try:
            return cls.from_extrinsics(m["K1"], m["D1"], m["K2"], m["D2"], m["R"], m["T"], (int(w), int(h)), model,
                                       translation_unit=translation_unit)
        except InputError as exc:
            raise InputError(f"stereo calibration {name}: {exc}") from None

    def to_opencv_yaml(self, path: str | os.PathLike) -> None:
        """Write an OpenCV FileStorage file (YAML or XML by extension) readable by
        ``from_opencv_yaml`` (plus R1, R2, P1, P2 of the rectification)."""
        write_opencv_rig(self, path)

    def to_yaml_files(self, left_path: str | os.PathLike, right_path: str | os.PathLike) -> None:
        """Write both ROS camera_calibration YAML files."""
        self.left.to_yaml(left_path)
        self.right.to_yaml(right_path)

    # ------------------------------------------------------------------ geometry
    def to_right(self, X_left: Any) -> np.ndarray:
        """Left-frame 3D points -> right camera frame."""
        return _points3(X_left) @ self.R.T + self.T

    def project(self, X_left: Any) -> tuple[np.ndarray, np.ndarray]:
        """Left-frame 3D points ``(N, 3)`` -> ``(uv_left, uv_right)`` original pixels (Eq. 10)."""
        X = _points3(X_left)
        return self.left.project(X), self.right.project(self.to_right(X))

    def _fundamental(self) -> np.ndarray:
        """Eq. 8's F for *undistorted* pixels: ``F = K2^-T [T]x R K1^-1``, ``||F|| = 1``."""
        F = np.linalg.inv(self.right.K).T @ _skew(self.T) @ self.R @ np.linalg.inv(self.left.K)
        F /= np.linalg.norm(F)
        if F[2, 2] < 0:
            F = -F
        return F

    def epipolar_line(self, uv_left: Any) -> np.ndarray:
        """Eq. 8: ``l2 = F x_left`` in undistorted right pixels, scaled so ``a^2 + b^2 = 1``
        (then ``a u + b v + c`` is a signed distance in pixels). ``(3,)`` for one point,
        ``(N, 3)`` for ``(N, 2)`` input; ``uv_left`` in original left pixels."""
        single = np.asarray(uv_left).ndim == 1
        lines = self.epipolar_lines_undistorted(self.left.undistort(uv_left))
        return lines[0] if single else lines

    def epipolar_lines_undistorted(self, x_left: np.ndarray) -> np.ndarray:
        """``epipolar_line`` for left points already undistorted (ideal pixels, ``(N, 2)``) -> ``(N, 3)``."""
        lines = np.column_stack([x_left, np.ones(len(x_left))]) @ self.fundamental.T
        lines /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
        return lines

    @property
    def epipole_left(self) -> np.ndarray:
        """The left epipole (image of the right optical centre, ``-K1 R^T T``), homogeneous undistorted
        left pixels ``(3,)``: every left epipolar line passes through it."""
        return -self.left.K @ (self.R.T @ self.T)

    @property
    def epipole_right(self) -> np.ndarray:
        """The right epipole (image of the left optical centre, ``K2 T``), homogeneous undistorted
        right pixels ``(3,)``: every epipolar line passes through it (last entry 0: at infinity)."""
        return self.right.K @ self.T

    def epipolar_distance(self, uv_left: Any, uv_right: Any) -> np.ndarray:
        """Distance (undistorted right pixels) of each right point from its left point's epipolar line."""
        lines = np.atleast_2d(self.epipolar_line(_points2(uv_left)))
        xr = self.right.undistort(uv_right)
        return np.abs(np.einsum("ij,ij->i", lines[:, :2], xr) + lines[:, 2])

    def epipolar_curve(self, uv_left: Any, depths: Any) -> np.ndarray:
        """The (distorted) epipolar curve of one left pixel: the points of its viewing ray at
        depths ``Z`` = ``depths`` (metres, left frame) projected into the original right image,
        ``(M, 2)``; NaN where behind the right camera."""
        x = self.left.undistort_normalized(_points2(uv_left, "uv_left")[:1])[0]
        z = np.asarray(depths, dtype=float).reshape(-1)
        X = np.column_stack([x[0] * z, x[1] * z, z])
        return self.right.project(self.to_right(X))

    def point_at_depth(self, uv_left: Any, depth: Any) -> np.ndarray:
        """Left-frame 3D points on the viewing rays of original left pixels at depths ``Z``."""
        xy = self.left.undistort_normalized(uv_left)
        z = np.broadcast_to(np.asarray(depth, dtype=float), (len(xy),))
        return np.column_stack([xy * z[:, None], z])

    def depth_range(self, min_disparity_px: float = 1.0) -> tuple[float, float]:
        """Depth interval (metres, left Z, 1 mm to 100 m, about 1 % steps) over which the viewing
        rays of the left image's centre, corners and edge midpoints are seen in the right image with
        at least ``min_disparity_px`` of parallax (each ray for a part of the interval): where the
        two views overlap, the working volume of searches along epipolar curves on a rig of any
        size. Computed once per calibration object."""
        return _DEPTH_RANGES.get(self, float(min_disparity_px), lambda: self._depth_range(float(min_disparity_px)))

    def _depth_range(self, min_disparity_px: float) -> tuple[float, float]:
        w, h = self.left.width - 1.0, self.left.height - 1.0
        rays = self.left.undistort_normalized(np.array([[u, v] for v in (0.0, h / 2.0, h) for u in (0.0, w / 2.0, w)]))
        z = np.geomspace(1e-3, 100.0, 1000)
        X = np.concatenate([np.column_stack([x * z, y * z, z]) for x, y in rays]
                           + [np.array([[x * 1e6, y * 1e6, 1e6] for x, y in rays])])
        uv = self.right.project(self.to_right(X))
        far = uv[-len(rays):]
        uv = uv[:-len(rays)].reshape(len(rays), len(z), 2)
        ok = self.right.inside(np.nan_to_num(uv.reshape(-1, 2), nan=-1e9)).reshape(len(rays), len(z))
        ok &= np.linalg.norm(uv - far[:, None, :], axis=2) >= min_disparity_px
        if not ok.any():
            raise InputError("the left image is not visible in the right image at any depth")
        seen = z[ok.any(axis=0)]
        return float(seen.min()), float(seen.max())

    def triangulate(self, uv_left: Any, uv_right: Any, refine: bool = True,
                    left_normalized: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixel pairs (original pixels, ``(N, 2)`` each) -> ``(X (N, 3), err (N,))``.

        Undistorts both points, solves the linear (DLT) triangulation in normalised coordinates
        (batched SVD), then Gauss-Newton refines each point on the reprojection error in ideal
        pixels. ``X`` is in the left (unrectified) optical frame; ``err`` is the mean of the left
        and right reprojection distances in original pixels (``inf`` for points behind a camera).
        ``left_normalized`` may pass ``left.undistort_normalized(uv_left)`` if already computed.
        """
        pl = _points2(uv_left, "uv_left")
        pr = _points2(uv_right, "uv_right")
        if len(pl) != len(pr):
            raise InputError(f"uv_left and uv_right differ in length: {len(pl)} vs {len(pr)}")
        n = len(pl)
        if n == 0:
            return np.zeros((0, 3)), np.zeros(0)
        xl = self.left.undistort_normalized(pl) if left_normalized is None else _points2(left_normalized)
        xr = self.right.undistort_normalized(pr)
        P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
        P2 = np.hstack([self.R, self.T[:, None]])
        A = np.empty((n, 4, 4))
        A[:, 0] = xl[:, :1] * P1[2] - P1[0]
        A[:, 1] = xl[:, 1:] * P1[2] - P1[1]
        A[:, 2] = xr[:, :1] * P2[2] - P2[0]
        A[:, 3] = xr[:, 1:] * P2[2] - P2[1]
        finite = np.all(np.isfinite(A.reshape(n, -1)), axis=1)
        A[~finite] = 0.0
        _, _, vt = np.linalg.svd(A)
        Xh = vt[:, -1, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            X = Xh[:, :3] / Xh[:, 3:]
        X[~finite | (np.abs(Xh[:, 3]) < 1e-12)] = np.nan
        if refine:
            X = self._refine(X, xl, xr)
        Xr = self.to_right(X)
        uvl, uvr = self.left.project(X), self.right.project(Xr)
        err = 0.5 * (np.linalg.norm(uvl - pl, axis=1) + np.linalg.norm(uvr - pr, axis=1))
        err[~np.isfinite(err) | (X[:, 2] <= 0) | (Xr[:, 2] <= 0)] = np.inf
        return X, err

    def _refine(self, X: np.ndarray, xl: np.ndarray, xr: np.ndarray, iterations: int = 5) -> np.ndarray:
        """Gauss-Newton on the 4 reprojection residuals (normalised coords weighted by the focal
        lengths, i.e. ideal pixels) of each point, vectorised over points."""
        fl = np.array([self.left.K[0, 0], self.left.K[1, 1]])
        fr = np.array([self.right.K[0, 0], self.right.K[1, 1]])
        ok = np.all(np.isfinite(X), axis=1) & (X[:, 2] > 0)
        Xo = X[ok]
        xl, xr = xl[ok], xr[ok]
        Rm, T = self.R, self.T
        for _ in range(iterations):
            Xc = [Xo, Xo @ Rm.T + T]
            Rs = [np.eye(3), Rm]
            res, jac = [], []
            for Xi, Ri, obs, f in zip(Xc, Rs, (xl, xr), (fl, fr)):
                z = Xi[:, 2:3]
                proj = Xi[:, :2] / z
                res.append((proj - obs) * f)
                # d(proj)/d(Xcam) = [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]
                d = np.zeros((len(Xi), 2, 3))
                d[:, 0, 0] = 1.0 / z[:, 0]
                d[:, 1, 1] = 1.0 / z[:, 0]
                d[:, :, 2] = -proj / z
                jac.append((d @ Ri) * f[None, :, None])
            r = np.concatenate(res, axis=1)           # (M, 4)
            J = np.concatenate(jac, axis=1)           # (M, 4, 3)
            JtJ = np.einsum("mki,mkj->mij", J, J)
            Jtr = np.einsum("mki,mk->mi", J, r)
            cond_ok = np.abs(np.linalg.det(JtJ)) > 1e-300
            step = np.zeros_like(Xo)
            if cond_ok.any():
                step[cond_ok] = np.linalg.solve(JtJ[cond_ok], Jtr[cond_ok][..., None])[..., 0]
            Xn = Xo - step
            bad = ~np.all(np.isfinite(Xn), axis=1) | (Xn[:, 2] <= 0) | ((Xn @ Rm.T + T)[:, 2] <= 0)
            Xn[bad] = Xo[bad]
            Xo = Xn
            if np.abs(step).max(initial=0.0) < 1e-13:
                break
        out = X.copy()
        out[ok] = Xo
        return out
