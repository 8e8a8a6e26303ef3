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

"""``CameraModel``: one camera's intrinsics and distortion, with the checks of a plausible model (its camera_info
files and messages: ``geometry.calibration_files``)."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from ..errors import InputError
from .calibration_files import camera_from_dict, camera_from_info, camera_to_dict, read_camera_yaml, write_camera_yaml


#: distortion model name -> number of coefficients
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}


_ORTHO_TOL = 1e-4        # |R^T R - I| accepted from files printed with ~6 decimals


_UNDISTORT_TOL_PX = 1e-9  # target of the undistortion refinement (pixels)


_MAX_RADIAL_STRETCH = 5.0  # the undistorted image corner at most this many times as far out (or in)


_RADIAL_SAMPLES = 2048     # radii sampled by the distortion's monotonicity check


_MAX_TANGENTIAL = 1.0      # |p1|, |p2| beyond this are no lens (real ones: < 0.01)


_MAX_FOCAL_SIZES = 1e4     # focal lengths beyond this many image sizes (a field of view < 0.006 deg)


def _points(a: Any, dim: int, what: str) -> np.ndarray:
    """``a`` as a float ``(N, dim)`` array (a single ``(dim,)`` point becomes ``(1, dim)``)."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 1 and a.shape[0] == dim:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != dim:
        raise InputError(f"{what} must have shape (N, {dim}), got {a.shape}")
    return a


def _points2(uv: Any, what: str = "points") -> np.ndarray:
    return _points(uv, 2, what)


def _points3(X: Any, what: str = "3D points") -> np.ndarray:
    return _points(X, 3, what)


def _check_rotation(R: np.ndarray, what: str) -> None:
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"{what} must be a finite 3x3 matrix")
    if np.abs(R.T @ R - np.eye(3)).max() > _ORTHO_TOL or np.linalg.det(R) < 0:
        raise InputError(f"{what} is not a rotation matrix (not orthonormal or det < 0)")


def distort_normalized(xy: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Apply the OpenCV radial-tangential(-rational) distortion to normalised coordinates.

    ``xy`` (N, 2) ideal normalised image coordinates ``(X/Z, Y/Z)``; ``D`` of length 5
    (plumb_bob) or 8 (rational_polynomial). Returns distorted normalised coordinates.
    """
    return np.stack(_distort_xy(xy[:, 0], xy[:, 1], D), axis=1)


def _distort_xy(x: np.ndarray, y: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``distort_normalized`` on separate coordinate arrays ``x, y`` (N,) -> ``(xd, yd)``."""
    k1, k2, p1, p2, k3 = D[:5]
    r2 = x * x + y * y
    r4 = r2 * r2
    r6 = r4 * r2
    radial = 1.0 + k1 * r2 + k2 * r4 + k3 * r6
    if D.shape[0] >= 8 and np.any(D[5:8]):  # the rational model's denominator (else exactly 1)
        k4, k5, k6 = D[5:8]
        radial = radial / (1.0 + k4 * r2 + k5 * r4 + k6 * r6)
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def _check_intrinsics(M: np.ndarray, size: tuple[int, int], what: str) -> None:
    """InputError unless the upper-left 3x3 of K or P is a camera a lens can make: the principal point
    within one image size of the image, the skew at most fx, fx/fy within 1/10..10 and the focal
    lengths at most ``_MAX_FOCAL_SIZES`` image sizes (the sizes and the work built on them stay bounded)."""
    w, h = size
    fx, s, cx, fy, cy = M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2]
    if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
        raise InputError(f"{what}: principal point ({cx:g}, {cy:g}) is far outside the {w}x{h} image")
    if abs(s) > fx or not 0.1 <= fx / fy <= 10.0 or max(fx, fy) > _MAX_FOCAL_SIZES * max(w, h):
        raise InputError(f"{what}: fx = {fx:g}, fy = {fy:g}, skew {s:g} are implausible for a {w}x{h} image")


def _check_radial_distortion(K: np.ndarray, D: np.ndarray, size: tuple[int, int], src: str) -> None:
    """InputError unless the radial distortion maps ``[0, r]`` one to one onto the radii out to the
    image's farthest corner (normalised), with ``r`` within ``_MAX_RADIAL_STRETCH`` times that
    corner's radius either way: a lens model that folds the image (``r_d(r)`` turning back before
    the corner) or blows it up has no inverse there, and the undistorted image, V^C's grid, would
    be unbounded. ``_RADIAL_SAMPLES`` radii: the same cost whatever the numbers."""
    w, h = size
    corners = np.array([[0.0, 0.0, 1.0], [w - 1.0, 0.0, 1.0], [0.0, h - 1.0, 1.0], [w - 1.0, h - 1.0, 1.0]])
    xy = corners @ np.linalg.inv(K).T
    corner = float(np.hypot(xy[:, 0], xy[:, 1]).max())
    if corner == 0.0:
        return
    radial = D.copy()
    radial[2:4] = 0.0  # tangential terms are small and do not fold the image
    r = np.linspace(0.0, _MAX_RADIAL_STRETCH * corner, _RADIAL_SAMPLES)
    with np.errstate(all="ignore"):
        rd = _distort_xy(r, np.zeros_like(r), radial)[0]
    reached = np.flatnonzero(~(rd < corner))  # the first radius at or beyond the corner (NaN stops too)
    end = int(reached[0]) if reached.size else len(r) - 1
    step = np.diff(rd[: end + 1])
    if not np.all(np.isfinite(rd[: end + 1])) or np.any(step <= 0.0):
        bad = int(np.argmax(~(step > 0.0))) if step.size else 0
        raise InputError(f"{src}: the radial distortion {tuple(float(v) for v in D)} folds the image: the "
                         f"distorted radius stops growing at r = {r[bad]:.3g} (normalised), before the image "
                         f"corner at {corner:.3g}")
    if not reached.size or r[end] < corner / _MAX_RADIAL_STRETCH:
        where = f"beyond {r[-1]:.3g}" if not reached.size else f"r = {r[end]:.3g}"
        raise InputError(f"{src}: the radial distortion {tuple(float(v) for v in D)} is implausible: the image "
                         f"corner (radius {corner:.3g}, normalised) comes from {where}, not within "
                         f"1/{_MAX_RADIAL_STRETCH:g}..{_MAX_RADIAL_STRETCH:g} times its radius")


@dataclass(eq=False)
class CameraModel:
    """One calibrated camera, the fields of sensor_msgs/CameraInfo (like image_geometry's
    ``PinholeCameraModel``).

    ``K`` intrinsics of the original image, ``D`` distortion coefficients, ``R`` the
    rectification rotation (rectified frame = ``R @`` camera frame), ``P`` the rectified
    projection matrix (Eq. 10 with ``C`` = ``P[:, :3]``). Validated on construction.
    """

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    distortion_model: str = "plumb_bob"
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None
    name: str = "camera"

    def __post_init__(self) -> None:
        src = f"camera {self.name!r}"
        try:
            self.width, self.height = int(self.width), int(self.height)
        except (TypeError, ValueError):
            raise InputError(f"{src}: image width/height must be integers") from None
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"{src}: image size must be positive, got {self.width}x{self.height}")
        if self.distortion_model not in DISTORTION_MODELS:
            raise InputError(
                f"{src}: unsupported distortion_model {self.distortion_model!r} "
                f"(supported: {', '.join(DISTORTION_MODELS)})"
            )
        self.K = np.asarray(self.K, dtype=float).reshape(-1)
        if self.K.size != 9:
            raise InputError(f"{src}: camera matrix K must have 9 values, got {self.K.size}")
        self.K = self.K.reshape(3, 3)
        if not np.all(np.isfinite(self.K)):
            raise InputError(f"{src}: camera matrix K has non-finite values")
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise InputError(f"{src}: focal lengths must be positive, got fx={self.K[0, 0]}, fy={self.K[1, 1]}")
        if np.abs(self.K[2] - [0.0, 0.0, 1.0]).max() > 1e-9 or self.K[1, 0] != 0.0:
            raise InputError(f"{src}: camera matrix K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        n = DISTORTION_MODELS[self.distortion_model]
        D = np.asarray(self.D, dtype=float).reshape(-1)
        if D.size == 0 or (self.distortion_model == "plumb_bob" and D.size == 4):
            D = np.concatenate([D, np.zeros(n - D.size)])  # no distortion / k3 omitted
        if D.size != n:
            raise InputError(f"{src}: {self.distortion_model} needs {n} distortion coefficients, got {D.size}")
        if not np.all(np.isfinite(D)):
            raise InputError(f"{src}: distortion coefficients have non-finite values")
        self.D = D
        self.R = np.asarray(self.R, dtype=float).reshape(-1)
        if self.R.size != 9:
            raise InputError(f"{src}: rectification matrix R must have 9 values")
        self.R = self.R.reshape(3, 3)
        _check_rotation(self.R, f"{src}: rectification matrix R")
        if self.P is None:
            self.P = np.hstack([self.K, np.zeros((3, 1))])
        self.P = np.asarray(self.P, dtype=float).reshape(-1)
        if self.P.size != 12:
            raise InputError(f"{src}: projection matrix P must have 12 values, got {self.P.size}")
        self.P = self.P.reshape(3, 4)
        if not np.all(np.isfinite(self.P)) or self.P[0, 0] <= 0 or self.P[1, 1] <= 0:
            raise InputError(f"{src}: projection matrix P must be finite with positive focal lengths")
        if np.abs(self.P[2, :3] - [0.0, 0.0, 1.0]).max() > 1e-6 or self.P[1, 0] != 0.0:
            raise InputError(f"{src}: projection matrix P must be [[fx', s, cx', Tx], [0, fy', cy', Ty], "
                             f"[0, 0, 1, 0]] (a singular or non-rectified projection)")
        _check_intrinsics(self.K, (self.width, self.height), f"{src}: camera matrix K")
        _check_intrinsics(self.P[:, :3], (self.width, self.height), f"{src}: projection matrix P")
        if np.abs(self.D[2:4]).max() > _MAX_TANGENTIAL:
            raise InputError(f"{src}: tangential distortion p1, p2 = {self.D[2]:g}, {self.D[3]:g} is implausible "
                             f"(|p| > {_MAX_TANGENTIAL:g})")
        _check_radial_distortion(self.K, self.D, (self.width, self.height), src)
        self.name = str(self.name)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return (self.size == other.size and self.name == other.name
                and self.distortion_model == other.distortion_model
                and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in ("K", "D", "R", "P")))

    __hash__ = None  # mutable arrays

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "camera calibration") -> "CameraModel":
        """From the ROS camera_calibration YAML mapping; ``source`` names the file in errors
        (``calibration_files.camera_from_dict``)."""
        return camera_from_dict(cls, d, source)

    def to_dict(self) -> dict[str, Any]:
        """The ROS camera_calibration YAML mapping (full float precision; ``calibration_files.camera_to_dict``)."""
        return camera_to_dict(self)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "CameraModel":
        """Read a ROS camera_calibration YAML file (``calibration_files.read_camera_yaml``)."""
        return read_camera_yaml(cls, path)

    def to_yaml(self, path: str | os.PathLike) -> None:
        """Write a ROS camera_calibration YAML file, readable by camera_info_manager
        (``calibration_files.write_camera_yaml``)."""
        write_camera_yaml(self, path)

    @classmethod
    def from_camera_info(cls, msg: Any, name: str | None = None) -> "CameraModel":
        """From a sensor_msgs/CameraInfo, duck-typed (``calibration_files.camera_from_info``)."""
        return camera_from_info(cls, msg, name)

    # ------------------------------------------------------------------ geometry
    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return self.width, self.height

    def project(self, X_cam: Any) -> np.ndarray:
        """Eq. 10 plus lens distortion: 3D points of this camera's (unrectified) optical frame
        -> ``(N, 2)`` original distorted pixels. Points with ``Z <= 0`` give NaN."""
        X = _points3(X_cam)
        z = X[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = X[:, 0] / z, X[:, 1] / z
        behind = z <= 0
        x[behind] = np.nan
        y[behind] = np.nan
        return self._distorted_pixels_xy(x, y)

    def distorted_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Ideal normalised coordinates ``(N, 2)`` -> original distorted pixels."""
        xy = np.asarray(xy, dtype=float)
        return self._distorted_pixels_xy(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]))

    def _distorted_pixels_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``distorted_pixels`` of separate coordinate arrays ``x, y`` (N,)."""
        xd, yd = _distort_xy(x, y, self.D)
        K = self.K
        out = np.empty((len(xd), 2))
        out[:, 0] = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        out[:, 1] = K[1, 1] * yd + K[1, 2]
        return out

    def undistort_normalized(self, uv: Any) -> np.ndarray:
        """Original pixels -> ideal normalised coordinates ``(X/Z, Y/Z)``, ``(N, 2)``.

        ``cv2.undistortPointsIter`` gives the start; a vectorised Newton refinement on the
        exact forward model then brings the residual below ~1e-9 px (also for strong
        rational distortion, where the fixed-point iteration converges slowly).
        """
        pts = _points2(uv)
        finite = np.isfinite(pts)
        if len(pts) and finite.all():  # the usual case: no rows to leave out
            return self._undistort_finite(pts)
        out = np.full_like(pts, np.nan)
        ok = finite[:, 0] & finite[:, 1]
        if ok.any():
            out[ok] = self._undistort_finite(pts[ok])
        return out

    def _undistort_finite(self, p: np.ndarray) -> np.ndarray:
        """``undistort_normalized`` of finite pixels ``p`` (N, 2)."""
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        xy = cv2.undistortPointsIter(p.reshape(-1, 1, 2), self.K, self.D, None, None, crit).reshape(-1, 2)
        h = 1e-7
        for _ in range(8):
            r = self.distorted_pixels(xy) - p
            if not (np.abs(r) >= _UNDISTORT_TOL_PX).any():  # converged; NaN rows (Newton leaves them) do not count
                break
            jx = (self.distorted_pixels(xy + [h, 0.0]) - self.distorted_pixels(xy - [h, 0.0])) / (2 * h)
            jy = (self.distorted_pixels(xy + [0.0, h]) - self.distorted_pixels(xy - [0.0, h])) / (2 * h)
            J = np.stack([jx, jy], axis=2)  # (N, 2, 2): d(pixel)/d(xy)
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            good = np.abs(det) > 1e-12
            dx = np.zeros_like(xy)
            dx[good, 0] = (J[good, 1, 1] * r[good, 0] - J[good, 0, 1] * r[good, 1]) / det[good]
            dx[good, 1] = (-J[good, 1, 0] * r[good, 0] + J[good, 0, 0] * r[good, 1]) / det[good]
            xy = xy - dx
        return xy

    def undistort(self, uv: Any) -> np.ndarray:
        """Original pixels -> ideal (undistorted, unrectified) pixels with the same ``K``."""
        xy = self.undistort_normalized(uv)
        K = self.K
        out = np.empty_like(xy)
        out[:, 0] = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
        out[:, 1] = K[1, 1] * xy[:, 1] + K[1, 2]
        return out

    def distort(self, uv_ideal: Any) -> np.ndarray:
        """Inverse of ``undistort``: ideal pixels (same ``K``) -> original distorted pixels."""
        p = _points2(uv_ideal)
        K = self.K
        y = (p[:, 1] - K[1, 2]) / K[1, 1]
        x = (p[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return self.distorted_pixels(np.column_stack([x, y]))

    def ray(self, uv: Any) -> np.ndarray:
        """Unit viewing directions ``(N, 3)`` through original pixels (camera frame)."""
        xy = self.undistort_normalized(uv)
        d = np.column_stack([xy, np.ones(len(xy))])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def inside(self, uv: Any, margin: float = 0.0) -> np.ndarray:
        """Boolean ``(N,)``: pixel inside the image (pixel centres at integers, edges at -0.5)."""
        p = _points2(uv)
        with np.errstate(invalid="ignore"):
            return (
                (p[:, 0] >= -0.5 + margin) & (p[:, 0] <= self.width - 0.5 - margin)
                & (p[:, 1] >= -0.5 + margin) & (p[:, 1] <= self.height - 0.5 - margin)
            )


def distort(camera: CameraModel, uv_ideal: np.ndarray) -> np.ndarray:
    """Inverse of ``CameraModel.undistort``: ideal pixels (same K) -> original pixels."""
    uv = np.atleast_2d(np.asarray(uv_ideal, dtype=float))
    xy = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(camera.K).T
    return camera.distorted_pixels(xy[:, :2] / xy[:, 2:])
