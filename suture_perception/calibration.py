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

"""Stereo camera calibration: camera models, undistortion, epipolar geometry, triangulation.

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
  ``K1, D1, K2, D2, R, T`` (or ``M1, M2`` / ``cameraMatrix1, distCoeffs1, ...``) and the image
  size as ``image_width``/``image_height`` or a ``size``/``imageSize`` node.

Distortion models: ``plumb_bob`` (k1, k2, p1, p2, k3) and ``rational_polynomial``
(k1, k2, p1, p2, k3, k4, k5, k6), both as defined by OpenCV.
"""
from __future__ import annotations

import math
import os
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import cv2
import numpy as np
import yaml

from .errors import InputError
from .yaml_io import read_yaml

#: distortion model name -> number of coefficients
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}

_ORTHO_TOL = 1e-4        # |R^T R - I| accepted from files printed with ~6 decimals
_RECT_TOL = 1e-6         # relative tolerance on rectified projection matrices
_UNDISTORT_TOL_PX = 1e-9  # target of the undistortion refinement (pixels)
_MAX_BASELINE_M = 10.0   # a larger |T| almost surely means millimetres, not metres
_MAX_RADIAL_STRETCH = 5.0  # the undistorted image corner at most this many times as far out (or in)
_RADIAL_SAMPLES = 2048     # radii sampled by the distortion's monotonicity check
_MAX_TANGENTIAL = 1.0      # |p1|, |p2| beyond this are no lens (real ones: < 0.01)
_MAX_FOCAL_SIZES = 1e4     # focal lengths beyond this many image sizes (a field of view < 0.006 deg)

#: OpenCV FileStorage names of the stereo calibration entries (first found wins)
_OPENCV_KEYS = {
    "K1": ("K1", "M1", "cameraMatrix1", "camera_matrix_1"),
    "K2": ("K2", "M2", "cameraMatrix2", "camera_matrix_2"),
    "D1": ("D1", "distCoeffs1", "dist_coeffs_1"),
    "D2": ("D2", "distCoeffs2", "dist_coeffs_2"),
    "size": ("size", "imageSize", "image_size"),
}


def _open_filestorage(path: Path) -> "cv2.FileStorage":
    """A ``cv2.FileStorage`` opened for reading, or ``InputError`` (missing file, parse error)."""
    if not path.is_file():
        raise InputError(f"cannot read stereo calibration {path}: no such file")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # cv2 parse errors surface as SystemError
        cause = exc.__cause__ or exc.__context__ or exc
        detail = (str(cause).strip().splitlines() or ["parse error"])[-1]
        raise InputError(f"stereo calibration {path} is not a valid OpenCV YAML/XML file: {detail}") from None
    if not fs.isOpened():
        raise InputError(f"stereo calibration {path} is not an OpenCV YAML/XML file")
    return fs


class CalibrationCache:
    """Values derived from a calibration object, one per object and key, for at most ``size``
    calibrations (least recently used dropped first; entries of calibrations gone are dropped on
    the next build). A value may hold its calibration (a ``StereoGeometry`` does): the bound, not
    the weak reference, is what lets such a calibration go."""

    def __init__(self, size: int = 4) -> None:
        self.size = int(size)
        self._entries: OrderedDict[int, tuple[weakref.ref, Any, Any]] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, calib: Any, key: Any, build) -> Any:
        """The value for ``calib`` and ``key``; ``build()`` makes it when there is none yet."""
        with self._lock:
            hit = self._entries.get(id(calib))
            if hit is not None and hit[0]() is calib and hit[1] == key:
                self._entries.move_to_end(id(calib))
                return hit[2]
        value = build()
        with self._lock:
            for k in [k for k, (ref, _, _) in self._entries.items() if ref() is None]:
                del self._entries[k]
            self._entries[id(calib)] = (weakref.ref(calib), key, value)
            self._entries.move_to_end(id(calib))
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


_DEPTH_RANGES = CalibrationCache()  # ``StereoCalibration.depth_range`` per calibration object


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


def _extrinsics(R: Any, T: Any) -> tuple[np.ndarray, np.ndarray]:
    """Checked right-from-left rotation (3x3 matrix or Rodrigues vector) and translation (3,)."""
    R = np.asarray(R, dtype=float)
    if R.size == 3:  # Rodrigues vector
        R = cv2.Rodrigues(R.reshape(3, 1))[0]
    R = R.reshape(3, 3) if R.size == 9 else R
    _check_rotation(R, "stereo rotation R")
    T = np.asarray(T, dtype=float).reshape(-1)
    if T.size != 3 or not np.all(np.isfinite(T)):
        raise InputError("stereo translation T must be 3 finite values")
    return R, T


def _check_rotation(R: np.ndarray, what: str) -> None:
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"{what} must be a finite 3x3 matrix")
    if np.abs(R.T @ R - np.eye(3)).max() > _ORTHO_TOL or np.linalg.det(R) < 0:
        raise InputError(f"{what} is not a rotation matrix (not orthonormal or det < 0)")


def _nearest_rotation(R: np.ndarray) -> np.ndarray:
    """Closest proper rotation to ``R`` (Frobenius norm): removes file rounding."""
    u, _, vt = np.linalg.svd(R)
    Q = u @ vt
    if np.linalg.det(Q) < 0:
        u[:, -1] *= -1
        Q = u @ vt
    return Q


def _skew(t: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])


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


def _matrix_from_yaml(d: Mapping[str, Any], key: str, shape: tuple[int, ...], source: str) -> np.ndarray:
    node = d.get(key)
    if node is None:
        raise InputError(f"{source}: missing key {key!r}")
    data = node.get("data") if isinstance(node, Mapping) else node
    try:
        arr = np.asarray(data, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{source}: {key} must hold numbers") from None
    if isinstance(node, Mapping) and "rows" in node and "cols" in node:
        try:
            rows, cols = int(node["rows"]), int(node["cols"])
        except (TypeError, ValueError):
            raise InputError(f"{source}: {key} rows/cols must be integers") from None
        if rows * cols != arr.size:
            raise InputError(f"{source}: {key} has {arr.size} values, rows x cols = {rows}x{cols}")
    if shape and arr.size != int(np.prod(shape)):
        raise InputError(f"{source}: {key} must have {int(np.prod(shape))} values, got {arr.size}")
    return arr.reshape(shape) if shape else arr


TRANSLATION_UNITS = ("auto", "m", "mm")
_AUTO_MM_ABOVE = 1.0  # translation_unit auto: a baseline longer than this (in the file's unit) is millimetres


def resolve_translation_unit(baseline: float, unit: str = "auto") -> str:
    """The unit ("m" or "mm") of a stereo translation whose length is ``baseline`` in its file:
    ``unit`` itself, or for ``auto`` millimetres when the baseline exceeds 1 (no stereo endoscope
    or surgical microscope has a baseline of a metre; one of 1 mm or more written in millimetres
    reads above 1)."""
    if unit not in TRANSLATION_UNITS:
        raise InputError(f"translation unit must be one of {', '.join(TRANSLATION_UNITS)}, got {unit!r}")
    if unit != "auto":
        return unit
    return "mm" if baseline > _AUTO_MM_ABOVE else "m"


def describe_translation_unit(calib: "StereoCalibration") -> str:
    """One log line: which unit the calibration's translation was read in."""
    mm = calib.translation_unit == "mm"
    return (f"calibration: translation T read in {'millimetres' if mm else 'metres'} "
            f"(baseline {calib.baseline:g} m), 3D output in metres")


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
        """From the ROS camera_calibration YAML mapping; ``source`` names the file in errors."""
        if not isinstance(d, Mapping):
            raise InputError(f"{source}: must be a YAML mapping")
        for key in ("image_width", "image_height", "camera_matrix", "distortion_coefficients"):
            if key not in d:
                raise InputError(f"{source}: missing key {key!r}")
        K = _matrix_from_yaml(d, "camera_matrix", (3, 3), source)
        D = _matrix_from_yaml(d, "distortion_coefficients", (), source)
        R = _matrix_from_yaml(d, "rectification_matrix", (3, 3), source) if "rectification_matrix" in d else np.eye(3)
        P = _matrix_from_yaml(d, "projection_matrix", (3, 4), source) if "projection_matrix" in d else None
        try:
            return cls(
                width=d["image_width"], height=d["image_height"], K=K, D=D,
                distortion_model=str(d.get("distortion_model", "plumb_bob")), R=R, P=P,
                name=str(d.get("camera_name", "camera")),
            )
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The ROS camera_calibration YAML mapping (full float precision)."""

        def mat(a: np.ndarray) -> dict[str, Any]:
            a2 = np.atleast_2d(a)
            return {"rows": int(a2.shape[0]), "cols": int(a2.shape[1]), "data": [float(v) for v in a2.ravel()]}

        return {
            "image_width": self.width,
            "image_height": self.height,
            "camera_name": self.name,
            "camera_matrix": mat(self.K),
            "distortion_model": self.distortion_model,
            "distortion_coefficients": mat(self.D[None, :]),
            "rectification_matrix": mat(self.R),
            "projection_matrix": mat(self.P),
        }

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "CameraModel":
        """Read a ROS camera_calibration YAML file."""
        path = Path(path)
        doc = read_yaml(path, "camera calibration")
        return cls.from_dict(doc, source=str(path))

    def to_yaml(self, path: str | os.PathLike) -> None:
        """Write a ROS camera_calibration YAML file (readable by camera_info_manager)."""
        with open(path, "w", encoding="utf-8") as fh:
            yaml.safe_dump(self.to_dict(), fh, sort_keys=False, default_flow_style=None)

    @classmethod
    def from_camera_info(cls, msg: Any, name: str | None = None) -> "CameraModel":
        """From a sensor_msgs/CameraInfo (duck-typed: ``width, height, distortion_model, d, k, r, p``;
        ROS 1 upper-case ``D, K, R, P`` also accepted). The name defaults to ``header.frame_id``."""

        def get(field_name: str) -> Any:
            for attr in (field_name, field_name.upper()):
                if hasattr(msg, attr):
                    return getattr(msg, attr)
            raise InputError(f"CameraInfo message has no field {field_name!r}")

        if name is None:
            name = getattr(getattr(msg, "header", None), "frame_id", "") or "camera"
        try:
            K = np.asarray(get("k"), dtype=float)
            D = np.asarray(get("d"), dtype=float)
            R = np.asarray(get("r"), dtype=float)
            P = np.asarray(get("p"), dtype=float)
        except (TypeError, ValueError):
            raise InputError("CameraInfo message: k, d, r, p must be numeric arrays") from None
        if not K.any():
            raise InputError("CameraInfo message is uncalibrated (K is all zeros)")
        if not R.any():  # an all-zero R means "no rectification" in some drivers
            R = np.eye(3)
        if not P.any():
            P = None
        try:
            return cls(width=get("width"), height=get("height"), K=K, D=D,
                       distortion_model=str(get("distortion_model") or "plumb_bob"), R=R, P=P, name=name)
        except InputError as exc:
            raise InputError(f"CameraInfo message: {exc}") from None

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


def _rectified_translation(right: CameraModel) -> np.ndarray:
    """``t = Kr^-1 P2[:, 3]`` of the right camera's rectified projection (ROS: ``Tx = -fx' B``):
    along x (a horizontal rig) or y (a vertical one) and negative, the right camera lying at +x
    (+y) of the left in the rectified frame; InputError naming the calibration otherwise."""
    P2 = right.P
    t = np.linalg.solve(P2[:, :3], P2[:, 3])  # P2[:, :3] is upper triangular with fx', fy' > 0
    axis = int(abs(t[1]) > abs(t[0]))  # 0: a horizontal rig (Tx), 1: a vertical one (Ty)
    name = f"right camera {right.name!r}: projection matrix P[{axis},3] = {P2[axis, 3]:g}"
    if abs(t[axis]) < 1e-9:
        raise InputError("right projection matrix has no baseline (P[0,3] = P[1,3] = 0): not a stereo pair")
    if math.hypot(t[1 - axis], t[2]) > 1e-6 * abs(t[axis]) + 1e-9:
        raise InputError("rectified translation is neither along x nor along y: not a rectified stereo pair")
    if t[axis] > 0:
        raise InputError(f"stereo calibration: {name} is positive, the baseline has the wrong sign (it puts the "
                         f"right camera {'left of' if axis == 0 else 'above'} the left one: swapped cameras "
                         f"or a sign error in the calibration; ROS wants {'Tx' if axis == 0 else 'Ty'} = -f' * "
                         "baseline)")
    return t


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
        storages = []
        try:
            for p in paths:
                storages.append(_open_filestorage(p))

            def node(key: str):
                for k in _OPENCV_KEYS.get(key, (key,)):
                    for fs in storages:
                        n = fs.getNode(k)
                        if not (n.empty() or n.isNone()):
                            return n
                return None

            def mat(key: str) -> np.ndarray:
                n = node(key)
                if n is None:
                    raise InputError(f"stereo calibration {name}: missing key {key!r}")
                if n.isSeq():
                    return np.asarray([n.at(i).real() for i in range(n.size())], dtype=float)
                m = n.mat()
                if m is None:
                    raise InputError(f"stereo calibration {name}: {key} is not a matrix")
                return np.asarray(m, dtype=float)

            K1, D1, K2, D2, R, T = (mat(k) for k in ("K1", "D1", "K2", "D2", "R", "T"))
            wn, hn = node("image_width"), node("image_height")
            w, h = (None, None) if wn is None or hn is None else (wn.real(), hn.real())
            if w is None:
                if node("size") is not None:
                    size = mat("size").ravel()
                    if size.size != 2:
                        raise InputError(f"stereo calibration {name}: the image size must be [width, height]")
                    w, h = size
                elif image_size is not None:
                    w, h = image_size
                else:
                    raise InputError(f"stereo calibration {name}: missing key 'image_width'/'image_height' "
                                     "(or 'size')")
            model_node = node("distortion_model")
            model = model_node.string() if model_node is not None and model_node.isString() else None
        finally:
            for fs in storages:
                fs.release()
        if model is None:
            n = max(D1.size, D2.size)
            model = "rational_polynomial" if n == 8 else "plumb_bob"
        try:
            return cls.from_extrinsics(K1, D1, K2, D2, R, T, (int(w), int(h)), model,
                                       translation_unit=translation_unit)
        except InputError as exc:
            raise InputError(f"stereo calibration {name}: {exc}") from None

    def to_opencv_yaml(self, path: str | os.PathLike) -> None:
        """Write an OpenCV FileStorage file (YAML or XML by extension) readable by
        ``from_opencv_yaml`` (plus R1, R2, P1, P2 of the rectification)."""
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise InputError(f"cannot write stereo calibration {path}")
        try:
            fs.write("image_width", self.left.width)
            fs.write("image_height", self.left.height)
            fs.write("distortion_model", self.left.distortion_model)
            fs.write("K1", self.left.K)
            fs.write("D1", self.left.D[None, :])
            fs.write("K2", self.right.K)
            fs.write("D2", self.right.D[None, :])
            fs.write("R", self.R)
            fs.write("T", self.T.reshape(3, 1))
            fs.write("R1", self.left.R)
            fs.write("R2", self.right.R)
            fs.write("P1", self.left.P)
            fs.write("P2", self.right.P)
        finally:
            fs.release()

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
