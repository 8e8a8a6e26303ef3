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

"""The virtual point set V^C of paper Section III-C.

The paper collects stereo correspondences of chessboard corners before the operation and
treats them as 3D "virtual points": two of them plus the current key point form the plane
whose left->right affine map (Eq. 10-12) predicts the next key point, and Eq. 13 picks the
pair with the largest triangles. Here V^C comes either

* from the calibration (``VirtualPoints.from_calibration``): a pixel grid of the left image
  back-projected to several depth layers of the working volume, projected into the right
  image and kept where visible in both images (exact correspondences by construction), or
* from recorded chessboard corner pairs (``VirtualPoints.from_corner_pairs``), triangulated
  with the calibration.

Corner pair files (one correspondence per row, original distorted pixels):

* ``.csv`` / ``.txt``: four numbers per row ``u_l v_l u_r v_r``, separated by commas or
  whitespace; ``#`` starts a comment; a first line of column names is allowed.
* ``.npz``: array ``pairs`` of shape ``(N, 4)``, or arrays ``left`` and ``right`` ``(N, 2)``.
* ``.yaml`` / ``.yml``: ``pairs: [[u_l, v_l, u_r, v_r], ...]`` (or the bare list).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml
from scipy.spatial import cKDTree

from ..geometry.calibration import StereoCalibration
from ..errors import InputError
from ..params import IpdicConfig

# R2 low-discrepancy sequence (plastic number): well-spread 2D sub-grid offsets of the layers
_PLASTIC = 1.324717957244746
_R2 = np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC**2])


def working_volume(calib: StereoCalibration, ipdic: IpdicConfig) -> tuple[float, float]:
    """The depths (m, left Z) of V^C and of the right-tip search's first stage: ``vp_depth_min`` ..
    ``vp_depth_max``, a bound of 0 being that of the depths at which the two views overlap
    (``StereoCalibration.depth_range``)."""
    lo, hi = float(ipdic.vp_depth_min), float(ipdic.vp_depth_max)
    if lo == 0 or hi == 0:
        near, far = calib.depth_range()
        lo, hi = lo or near, hi or far
    return lo, hi


def _back_projected(calib: StereoCalibration, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Left-frame points of the ideal (undistorted) left pixels ``uv`` at depths ``z``."""
    k_inv = np.linalg.inv(calib.left.K)
    xy = uv @ k_inv[:2, :2].T + k_inv[:2, 2]
    X = np.empty((len(uv), 3))
    X[:, 0], X[:, 1], X[:, 2] = xy[:, 0] * z, xy[:, 1] * z, z
    return X


@dataclass
class VirtualPoints:
    """``X`` (N, 3) metres in the left optical frame; ``left``, ``right`` (N, 2) original pixels.

    ``tree`` is a KD-tree over the left pixels (image-space neighbour queries around a key
    point), ``tree_3d`` one over ``X`` (neighbours at a similar depth); each is built on first use.
    ``box`` ``(u0, v0, u1, v1)`` (left original pixels) marks a part of V^C: the points of
    ``from_calibration(..., box=box)``, which include every point of the full set whose left pixel
    lies in the box (``covers``); None for a set taken as it is.
    """

    X: np.ndarray
    left: np.ndarray
    right: np.ndarray
    box: tuple[float, float, float, float] | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        self.X = np.asarray(self.X, dtype=float).reshape(-1, 3)
        self.left = np.asarray(self.left, dtype=float).reshape(-1, 2)
        self.right = np.asarray(self.right, dtype=float).reshape(-1, 2)
        n = len(self.X)
        if len(self.left) != n or len(self.right) != n:
            raise InputError(f"virtual points: X, left, right differ in length ({n}, {len(self.left)}, "
                             f"{len(self.right)})")
        if n < 3:
            raise InputError(f"virtual points: need at least 3 points visible in both images, got {n}")
        if not (np.isfinite(self.X).all() and np.isfinite(self.left).all() and np.isfinite(self.right).all()):
            raise InputError("virtual points must be finite")

    @cached_property
    def tree(self) -> cKDTree:
        # same queries: half the build unbalanced, and a little less with leaves of 64 (a few queries per frame)
        return cKDTree(self.left, leafsize=64, balanced_tree=False, compact_nodes=False)

    @cached_property
    def tree_3d(self) -> cKDTree:
        return cKDTree(self.X, balanced_tree=False, compact_nodes=False)

    def __len__(self) -> int:
        return len(self.X)

    @property
    def depth(self) -> np.ndarray:
        """``Z`` of every point (metres, left frame)."""
        return self.X[:, 2]

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_calibration(cls, calib: StereoCalibration, depth_min: float, depth_max: float,
                         grid_step_px: float = 24.0, layers: int = 8, margin_px: float = 2.0,
                         box: tuple[float, float, float, float] | None = None, max_points: int = 100_000
                         ) -> "VirtualPoints":
        """V^C from the calibration alone.

        A grid of ideal (undistorted) left pixels with spacing ``grid_step_px``, covering the
        original image, is back-projected to ``layers`` depth planes ``Z`` evenly spaced in
        ``[depth_min, depth_max]`` (metres, left frame). Each layer's grid is shifted by a different
        sub-step offset so no two points share a left pixel (degenerate triangles in Eq. 13). The
        points are projected into both original images (Eq. 10 and the lens distortion, closed form:
        no iterative undistortion) and kept when at least ``margin_px`` inside both.

        ``box`` ``(u0, v0, u1, v1)`` (left original pixels) builds only the grid points whose
        ideal pixel lies within one grid step (far more than the sides bulge between their
        samples) of the box's ideal extent: a part of the full set (same order, same values)
        holding every point whose left pixel is in the box. ``max_points``: a grid of more points (a large
        image) takes a coarser step instead (``ipdic.vp_max_grid_points``).
        """
        if not (0.0 < depth_min <= depth_max) or not np.isfinite(depth_max):
            raise InputError(f"virtual points: need 0 < depth_min <= depth_max, got {depth_min}, {depth_max}")
        if grid_step_px <= 0 or layers < 1:
            raise InputError("virtual points: grid_step_px must be > 0 and layers >= 1")
        w, h = calib.left.size
        # the original image's border in ideal pixels: the grid's extent
        ideal = calib.left.undistort(_rectangle_border((0.0, 0.0, w - 1.0, h - 1.0), 64))
        (u0, v0), (u1, v1) = np.floor(ideal.min(axis=0)), np.ceil(ideal.max(axis=0))
        if not np.isfinite([u0, v0, u1, v1]).all():
            raise InputError("virtual points: the image border has no undistorted position (a lens model without "
                             "an inverse there)")
        lo, hi = np.full(2, -np.inf), np.full(2, np.inf)
        if box is not None:  # the box's ideal extent, padded; no visible pixel lies beyond [-0.5, size - 0.5]
            inner = (max(box[0], -0.5), max(box[1], -0.5), min(box[2], w - 0.5), min(box[3], h - 0.5))
            part = calib.left.undistort(_rectangle_border(inner, 8))
            lo, hi = part.min(axis=0) - grid_step_px, part.max(axis=0) + grid_step_px
        # a bounded grid whatever the image size: a coarser step beyond max_points
        grid_step_px = max(grid_step_px, math.sqrt((u1 - u0 + 1.0) * (v1 - v0 + 1.0) * layers / max_points))
        cols, rows = np.arange(u0, u1 + 1.0, grid_step_px), np.arange(v0, v1 + 1.0, grid_step_px)
        depths = np.linspace(depth_min, depth_max, layers) if layers > 1 else np.array([depth_min])
        shifts = ((0.5 + np.arange(len(depths))[:, None] * _R2) % 1.0) * grid_step_px
        uv, z = [], []
        for depth, (su, sv) in zip(depths, shifts):  # the shifted grid of every layer (within lo, hi), in turn
            cu, cv = cols + su, rows + sv
            gu, gv = np.meshgrid(cu[(cu >= lo[0]) & (cu <= hi[0])], cv[(cv >= lo[1]) & (cv <= hi[1])])
            uv.append(np.column_stack([gu.ravel(), gv.ravel()]))
            z.append(np.full(gu.size, depth))
        uv, z = np.vstack(uv), np.concatenate(z)
        X = _back_projected(calib, uv, z)
        X_right = calib.to_right(X)
        ul, ur = calib.left.project(X), calib.right.project(X_right)  # ``calib.project``
        # ``inside`` is False for NaN and infinite pixels: no separate finiteness test
        keep = calib.left.inside(ul, margin_px) & calib.right.inside(ur, margin_px) & (X_right[:, 2] > 0)
        if keep.sum() < 3:
            raise InputError(f"virtual points: no overlap of the two cameras between {depth_min} and {depth_max} m"
                             + ("" if box is None else f" in the left box {tuple(box)}"))
        return cls(X.compress(keep, axis=0), ul.compress(keep, axis=0), ur.compress(keep, axis=0),
                   box=None if box is None else tuple(float(b) for b in box))

    @classmethod
    def from_params(cls, calib: StereoCalibration, ipdic: IpdicConfig,
                    box: tuple[float, float, float, float] | None = None) -> "VirtualPoints":
        """``from_calibration`` with the ``vp_*`` entries of ``ipdic`` over ``working_volume``;
        the whole set (no ``box``) over the depths at which the views overlap when no grid point of
        the working volume is seen by both cameras (a rig far larger than the one it was set for)."""
        lo, hi = working_volume(calib, ipdic)
        args = ipdic.vp_grid_step_px, ipdic.vp_depth_layers, ipdic.vp_margin_px, box, ipdic.vp_max_grid_points
        try:
            return cls.from_calibration(calib, lo, hi, *args)
        except InputError:
            overlap = calib.depth_range() if box is None else None
            if overlap is None or (lo, hi) == overlap:
                raise
            return cls.from_calibration(calib, *overlap, *args)

    @classmethod
    def from_corner_pairs(cls, path: str | os.PathLike, calib: StereoCalibration,
                          max_reprojection_error_px: float = 2.0) -> "VirtualPoints":
        """V^C from a file of chessboard corner pairs (format in the module docstring),
        triangulated with ``calib``. Pairs whose triangulation reprojects worse than
        ``max_reprojection_error_px`` (mismatched corners) or that lie outside either image are
        dropped."""
        pairs = read_corner_pairs(path)
        inside = calib.left.inside(pairs[:, :2]) & calib.right.inside(pairs[:, 2:])
        X, err = calib.triangulate(pairs[:, :2], pairs[:, 2:])
        keep = inside & (err <= max_reprojection_error_px)
        if keep.sum() < 3:
            raise InputError(f"corner pairs {path}: only {int(keep.sum())} of {len(pairs)} pairs are consistent "
                             f"with the calibration (reprojection <= {max_reprojection_error_px} px)")
        return cls(X[keep], pairs[keep, :2], pairs[keep, 2:])

    def to_corner_pairs(self, path: str | os.PathLike) -> None:
        """Write ``u_l v_l u_r v_r`` rows as CSV (readable by ``from_corner_pairs``)."""
        np.savetxt(path, np.hstack([self.left, self.right]), delimiter=",", fmt="%.9f",
                   header="u_l,v_l,u_r,v_r")

    def subset(self, mask: Any) -> "VirtualPoints":
        """The points selected by a boolean mask or an index array."""
        return VirtualPoints(self.X[mask], self.left[mask], self.right[mask])

    # ------------------------------------------------------------------ queries
    def covers(self, uv_left: Any, k: int) -> bool:
        """Whether ``nearest(uv_left, k)`` gives the same points here as in the full set: always
        for a set without ``box``; for a part built in ``box``, when every query point ``(M, 2)`` has its
        ``k``-th neighbour strictly nearer than the box's edge (the points left out lie beyond it)."""
        if self.box is None:
            return True
        q = np.asarray(uv_left, dtype=float).reshape(-1, 2)
        if len(self) < k:
            return False
        u0, v0, u1, v1 = self.box
        edge = np.minimum(np.minimum(q[:, 0] - u0, u1 - q[:, 0]), np.minimum(q[:, 1] - v0, v1 - q[:, 1]))
        kth = np.asarray(self.tree.query(q, k=k)[0]).reshape(len(q), -1)[:, -1]
        return bool(np.all(kth < edge))

    def nearest(self, uv_left: Any, k: int) -> np.ndarray:
        """Indices of the ``k`` virtual points nearest (left pixels) to ``uv_left``, closest first:
        ``(k,)`` for one point ``(2,)``, ``(M, k)`` for ``(M, 2)``; ``k`` is capped at ``len(self)``."""
        q = np.asarray(uv_left, dtype=float)
        if q.shape[-1] != 2 or not np.all(np.isfinite(q)):
            raise InputError(f"query point(s) must be finite (u, v), got shape {q.shape}")
        k = int(min(max(k, 1), len(self)))
        _, idx = self.tree.query(q, k=k)
        return np.asarray(idx).reshape(q.shape[:-1] + (k,))

    def within(self, uv_left: Any, radius_px: float) -> np.ndarray:
        """Indices (sorted by distance) of the virtual points within ``radius_px`` of one left pixel."""
        q = np.asarray(uv_left, dtype=float).reshape(2)
        if not np.all(np.isfinite(q)):
            raise InputError("query point must be finite")
        idx = np.asarray(self.tree.query_ball_point(q, radius_px), dtype=int)
        return idx[np.argsort(np.linalg.norm(self.left[idx] - q, axis=1))]

    def nearest_3d(self, X: Any, k: int) -> np.ndarray:
        """Indices of the ``k`` virtual points nearest in 3D (metres) to ``X`` ``(3,)`` or ``(M, 3)``."""
        q = np.asarray(X, dtype=float)
        if q.shape[-1] != 3 or not np.all(np.isfinite(q)):
            raise InputError(f"3D query point(s) must be finite (x, y, z), got shape {q.shape}")
        k = int(min(max(k, 1), len(self)))
        _, idx = self.tree_3d.query(q, k=k)
        return np.asarray(idx).reshape(q.shape[:-1] + (k,))


def _rectangle_border(box: tuple[float, float, float, float], n: int) -> np.ndarray:
    """``4 n`` points ``(u, v)`` along the four sides of the rectangle ``(u0, v0, u1, v1)``."""
    u0, v0, u1, v1 = box
    t = np.linspace(0.0, 1.0, n)
    u, v = u0 + t * (u1 - u0), v0 + t * (v1 - v0)
    return np.vstack([np.column_stack([u, np.full_like(t, v0)]), np.column_stack([u, np.full_like(t, v1)]),
                      np.column_stack([np.full_like(t, u0), v]), np.column_stack([np.full_like(t, u1), v])])


def read_corner_pairs(path: str | os.PathLike) -> np.ndarray:
    """``(N, 4)`` rows ``u_l v_l u_r v_r`` from a CSV/TXT, NPZ or YAML file (see module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cannot read corner pairs {path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path) as z:
                if "pairs" in z:
                    pairs = np.asarray(z["pairs"], dtype=float)
                elif "left" in z and "right" in z:
                    pairs = np.hstack([np.asarray(z["left"], dtype=float).reshape(-1, 2),
                                       np.asarray(z["right"], dtype=float).reshape(-1, 2)])
                else:
                    raise InputError(f"corner pairs {path}: NPZ needs an array 'pairs' or 'left' and 'right'")
        elif suffix in (".yaml", ".yml"):
            with open(path, encoding="utf-8") as fh:
                doc = yaml.safe_load(fh)
            if isinstance(doc, Mapping):
                if "pairs" not in doc:
                    raise InputError(f"corner pairs {path}: missing key 'pairs'")
                doc = doc["pairs"]
            pairs = np.asarray(doc, dtype=float)
        else:
            text = path.read_text(encoding="utf-8").replace(",", " ")
            rows, first = [], True
            for i, line in enumerate(text.splitlines()):
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                try:
                    rows.append([float(v) for v in line.split()])
                except ValueError:
                    if not first:  # only the first line may be a header of column names
                        raise InputError(f"corner pairs {path}: line {i + 1} is not numeric") from None
                first = False
            pairs = np.asarray(rows, dtype=float)
    except InputError:
        raise
    except (OSError, ValueError, TypeError, yaml.YAMLError) as exc:
        msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise InputError(f"cannot read corner pairs {path}: {msg}") from None
    if pairs.ndim != 2 or pairs.shape[1] != 4:
        raise InputError(f"corner pairs {path}: need rows of 4 numbers (u_l v_l u_r v_r), got shape {pairs.shape}")
    if not np.all(np.isfinite(pairs)):
        raise InputError(f"corner pairs {path}: non-finite values")
    return pairs
