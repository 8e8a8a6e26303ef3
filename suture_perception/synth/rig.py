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

"""Random microscope-like stereo rig, tissue plane and light for a synthetic scene.

Geometry (paper Section IV, Fig. 7: a stereo microscope mounted at a tilt over the
manipulation plane): two converging 1536x1024 cameras with a 20-40 mm baseline, toed in
towards a common point at the working distance; plumb_bob lenses with small distortion and
slightly different intrinsics; the magnification fixes the pixels per millimetre on the
surface (1X: 10-12 px/mm, 2X: 20-24 px/mm). The mount frame ``M`` has its origin midway
between the optical centres, z along the mount axis. All returned geometry is expressed in
the *left camera optical frame* (metres), the project's 3D convention.

The mount looks down at the table at 20-45 deg; the tissue is placed facing the mount, so
the surface plane is near-fronto-parallel to the mount axis (tilted on purpose only in the
``tilted`` scenario). The tilt defines where "up" is, and the lamp hangs above the table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry.calibration import StereoCalibration

WIDTH, HEIGHT = 1536, 1024


@dataclass
class Plane:
    """Surface plane: ``point`` on it, unit ``normal`` pointing towards the cameras, in-plane
    orthonormal axes ``e1`` (about image right) and ``e2`` (about image down)."""

    point: np.ndarray
    normal: np.ndarray
    e1: np.ndarray
    e2: np.ndarray

    def to_3d(self, ab: np.ndarray, height: np.ndarray | float = 0.0) -> np.ndarray:
        """Plane coordinates ``(N, 2)`` (metres) and height above the plane -> 3D points."""
        ab = np.asarray(ab, dtype=float)
        h = np.broadcast_to(np.asarray(height, dtype=float), (len(ab),))
        return self.point + ab[:, :1] * self.e1 + ab[:, 1:2] * self.e2 + h[:, None] * self.normal

    def to_plane(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """3D points -> (plane coordinates (N, 2), height (N,))."""
        d = np.asarray(X, dtype=float) - self.point
        return np.stack([d @ self.e1, d @ self.e2], axis=1), d @ self.normal

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Ray parameter ``t`` with ``origin + t dirs`` on the plane (``dirs`` (..., 3))."""
        denom = dirs @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            return ((self.point - origin) @ self.normal) / denom


@dataclass
class Rig:
    """A stereo rig with its scene context (everything in the left optical frame)."""

    calib: StereoCalibration
    plane: Plane
    centres: tuple[np.ndarray, np.ndarray]   # optical centres of left / right camera
    light_pos: np.ndarray                    # point light position
    light_radius: float                      # lamp radius (penumbra of shadows), metres
    px_per_mm: float                         # nominal magnification on the surface
    magnification: int
    working_distance: float                  # metres, along the mount axis
    baseline: float
    mount_tilt_deg: float
    surface_tilt_deg: float

    def to_camera(self, X_left: np.ndarray, cam: int) -> np.ndarray:
        """Left-frame points into camera ``cam`` (0 left, 1 right)."""
        return X_left if cam == 0 else self.calib.to_right(X_left)

    def model(self, cam: int):
        return self.calib.left if cam == 0 else self.calib.right

    @property
    def size(self) -> tuple[int, int]:
        """Image (width, height) of both cameras."""
        return self.calib.left.size


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    return cv2.Rodrigues((axis / np.linalg.norm(axis) * angle).reshape(3, 1))[0]


def _lens(rng: np.random.Generator, f: float, jitter: float, size: tuple[int, int] = (WIDTH, HEIGHT)
          ) -> tuple[np.ndarray, np.ndarray]:
    """Intrinsics and a small monotonic plumb_bob distortion for one camera of ``size`` (w, h)."""
    w, h = size
    shift = w / WIDTH  # the principal point's offset scales with the sensor
    fx = f * (1.0 + rng.uniform(-jitter, jitter))
    fy = fx * (1.0 + rng.uniform(-0.003, 0.003))
    cx = (w - 1) / 2.0 + rng.uniform(-25.0 * shift, 25.0 * shift)
    cy = (h - 1) / 2.0 + rng.uniform(-20.0 * shift, 20.0 * shift)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    r_max = 1.15 * math.hypot(w, h) / 2.0 / fx
    r = np.linspace(0.0, r_max, 200)
    while True:
        D = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.10, 0.10),
                      rng.uniform(-5e-4, 5e-4), rng.uniform(-5e-4, 5e-4), rng.uniform(-0.05, 0.05)])
        radial = r * (1 + D[0] * r**2 + D[1] * r**4 + D[4] * r**6)
        if np.all(np.diff(radial) > 0):
            return K, D


def make_rig(rng: np.random.Generator, magnification: int, surface_tilt_deg: tuple[float, float],
             size: tuple[int, int] = (WIDTH, HEIGHT), depth_baselines: tuple[float, float] | None = None) -> Rig:
    """Draw a rig: lenses, converging stereo pair, tissue plane and lamp. Images of ``size``
    (w, h); ``depth_baselines``: the working distance this many baselines (default: a 20-40 mm
    baseline, 4-15 baselines)."""
    px_per_mm = rng.uniform(10.0, 12.0) * magnification
    z_work = rng.uniform(0.15, 0.30)
    f = px_per_mm * 1000.0 * z_work
    baseline = rng.uniform(0.020, 0.040)
    if depth_baselines is not None:
        baseline = z_work / rng.uniform(*depth_baselines)
    z_conv = z_work * (1.0 + rng.uniform(-0.05, 0.05))
    toe = math.atan2(baseline / 2.0, z_conv)
    # camera -> mount rotations (columns: camera axes in M) and centres in M
    poses = []
    for side in (-1.0, 1.0):
        R_cm = _rot([0, 1, 0], -side * toe)                       # toe in towards the mount axis
        R_cm = R_cm @ _rot(rng.normal(size=3), math.radians(rng.uniform(0.0, 0.4)))  # assembly error
        C = np.array([side * baseline / 2.0, rng.uniform(-2e-4, 2e-4), rng.uniform(-3e-4, 3e-4)])
        poses.append((R_cm, C))
    (R_l, C_l), (R_r, C_r) = poses
    K1, D1 = _lens(rng, f, 0.01, size)
    K2, D2 = _lens(rng, f, 0.02, size)
    R = R_r.T @ R_l
    T = R_r.T @ (C_l - C_r)
    calib = StereoCalibration.from_extrinsics(K1, D1, K2, D2, R, T, tuple(size), "plumb_bob")

    def m_to_left(X_m: np.ndarray) -> np.ndarray:
        return R_l.T @ (X_m - C_l)

    # surface plane, facing the mount (normal towards the cameras), tilted about an in-plane axis
    tilt = math.radians(rng.uniform(*surface_tilt_deg))
    az = rng.uniform(0.0, 2.0 * math.pi)
    n_m = _rot([math.cos(az), math.sin(az), 0.0], tilt) @ np.array([0.0, 0.0, -1.0])
    p_m = np.array([rng.uniform(-2e-3, 2e-3), rng.uniform(-2e-3, 2e-3), z_work])
    normal = R_l.T @ n_m
    point = m_to_left(p_m)
    x = np.array([1.0, 0.0, 0.0])
    e1 = x - (x @ normal) * normal
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e1, normal)
    plane = Plane(point, normal, e1, e2)

    # lamp: above the table; with the mount tilted by `mount_tilt` and rolled about its axis,
    # "up" is mount_tilt away from the (reversed) mount axis, at a random image azimuth.
    mount_tilt = rng.uniform(20.0, 45.0)
    roll = rng.uniform(0.0, 2.0 * math.pi)
    t = math.radians(mount_tilt + rng.uniform(-8.0, 8.0))
    up_m = np.array([math.sin(t) * math.cos(roll), math.sin(t) * math.sin(roll), -math.cos(t)])
    light_m = p_m + rng.uniform(0.20, 0.40) * up_m
    return Rig(
        calib=calib, plane=plane, centres=(m_to_left(C_l), m_to_left(C_r)),
        light_pos=m_to_left(light_m), light_radius=rng.uniform(0.002, 0.012), px_per_mm=float(px_per_mm),
        magnification=int(magnification), working_distance=float(z_work), baseline=float(baseline),
        mount_tilt_deg=float(mount_tilt), surface_tilt_deg=float(math.degrees(tilt)),
    )
