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

"""Affine maps from point triangles (IPdIC Algorithm 3 geometry)."""
from __future__ import annotations

import numpy as np

from ..errors import InputError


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


def affine_from_pairs(left3: np.ndarray, right3: np.ndarray, min_shape: float) -> np.ndarray:
    """2x3 affine ``H`` with ``right = H @ [left, 1]`` from three pairs (Eq. 12, Corollary).

    Six unknowns, six equations; solved exactly. Raises ``InputError`` when either
    triangle is nearly collinear (``triangle_shape < min_shape``, ``ipdic.min_triangle_shape``): the
    system is then ill-conditioned and the prediction of the next key point would be unreliable.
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
    min_shape: float,
) -> tuple[int, int, float]:
    """Update 1: indices (i, j) into the candidate virtual points maximising Eq. 13.

    Pairs whose triangle is nearly collinear in either image (shape ratio below
    ``min_shape``, ``ipdic.min_triangle_shape``) are excluded, so a long thin sliver never wins by its size.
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
