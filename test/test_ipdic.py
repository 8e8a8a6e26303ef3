"""IPdIC: affine from three pairs (Eq. 10-12), maximum virtual triangle (Eq. 13), iteration."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from suture_perception.errors import InputError
from suture_perception.ipdic import (
    affine_from_pairs,
    apply_affine,
    max_virtual_triangle,
    triangle_alpha,
    triangle_shape,
)


def _affine_camera(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random affine camera x = A X + t (Eq. 11)."""
    return rng.normal(size=(2, 3)) * 800.0, rng.normal(size=2) * 300.0


def test_affine_from_pairs_exact_for_points_on_the_plane():
    rng = np.random.default_rng(1)
    al, tl = _affine_camera(rng)
    ar, tr = _affine_camera(rng)
    # a 3D plane: origin + s * e1 + t * e2
    o, e1, e2 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    st = rng.uniform(-1, 1, size=(10, 2))
    X = o + st[:, :1] * e1 + st[:, 1:] * e2
    xl, xr = X @ al.T + tl, X @ ar.T + tr
    h = affine_from_pairs(xl[:3], xr[:3])
    assert h.shape == (2, 3)
    np.testing.assert_allclose(apply_affine(h, xl), xr, atol=1e-6)


def test_affine_from_pairs_perspective_rig_is_close_for_nearby_point():
    """Corollary: with a real pinhole pair a point near the three plane points follows the affine."""
    K = np.array([[2200.0, 0, 768], [0, 2200.0, 512], [0, 0, 1]])
    ang = np.deg2rad(6.0)
    R = np.array([[np.cos(ang), 0, -np.sin(ang)], [0, 1, 0], [np.sin(ang), 0, np.cos(ang)]])
    T = np.array([-0.03, 0.0, 0.002])

    def proj(X, R_, T_):
        x = (X @ R_.T + T_) @ K.T
        return x[:, :2] / x[:, 2:]

    tri = np.array([[0.0, 0.0, 0.2], [0.004, 0.0, 0.201], [0.0, 0.004, 0.199]])
    near = np.array([[0.0015, 0.0012, 0.2]])  # near the three, on their plane to ~0.1 mm
    xl, xr = proj(tri, np.eye(3), np.zeros(3)), proj(tri, R, T)
    h = affine_from_pairs(xl, xr)
    pred = apply_affine(h, proj(near, np.eye(3), np.zeros(3)))
    assert np.linalg.norm(pred - proj(near, R, T)) < 0.5


@pytest.mark.parametrize(
    "tri",
    [
        [[0, 0], [10, 10], [20, 20]],          # exactly collinear
        [[0, 0], [100, 0], [50, 0.4]],         # sliver: height 0.4 px over 100 px
        [[5, 5], [5, 5], [9, 1]],              # repeated point
    ],
)
def test_affine_from_pairs_rejects_collinear(tri):
    good = np.array([[0.0, 0], [10, 0], [0, 10]])
    with pytest.raises(InputError):
        affine_from_pairs(np.array(tri, float), good)
    with pytest.raises(InputError):
        affine_from_pairs(good, np.array(tri, float))


def test_triangle_shape_range():
    assert triangle_shape(np.array([[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])) == pytest.approx(np.sqrt(3) / 2)
    assert triangle_shape(np.array([[0, 0], [1, 1], [3, 3.0]])) == pytest.approx(0.0)


def test_triangle_alpha_matches_loops():
    rng = np.random.default_rng(3)
    vl, vr = rng.normal(size=(7, 2)) * 50, rng.normal(size=(7, 2)) * 50
    wl, wr = rng.normal(size=2), rng.normal(size=2)
    a = triangle_alpha(wl, wr, vl, vr)

    def cross(p, q):
        return p[0] * q[1] - p[1] * q[0]

    for i, j in itertools.product(range(7), range(7)):
        ref = cross(vl[i] - wl, vl[j] - wl) * cross(vr[i] - wr, vr[j] - wr)
        assert a[i, j] == pytest.approx(ref)


def test_max_virtual_triangle_picks_largest_and_avoids_slivers():
    w = np.array([0.0, 0.0])
    shift = np.array([-300.0, 2.0])  # right image = left shifted (a disparity)
    v_left = np.array(
        [
            [3.0, 0.0],      # 0 \  a small, well-shaped triangle with W
            [0.0, 3.0],      # 1 /
            [400.0, 0.0],    # 2 \  far points almost in the same direction: huge area
            [400.0, 9.0],    # 3 /  (0.5*400*9 = 1800 px^2) but a sliver (shape ~0.02)
            [5.0, 4.0],      # 4 small
        ]
    )
    v_right = v_left + shift
    raw = np.triu(triangle_alpha(w, w + shift, v_left, v_right), 1)
    assert set(np.unravel_index(np.argmax(raw), raw.shape)) == {2, 3}  # Eq. 13 alone picks the sliver
    i, j, alpha = max_virtual_triangle(w, w + shift, v_left, v_right, min_shape=0.05)
    assert {i, j} != {2, 3}
    # brute force over admissible pairs
    best, best_pair = -np.inf, None
    for a, b in itertools.combinations(range(5), 2):
        tl = np.array([w, v_left[a], v_left[b]])
        tr = np.array([w + shift, v_right[a], v_right[b]])
        if triangle_shape(tl) >= 0.05 and triangle_shape(tr) >= 0.05 and raw[a, b] > best:
            best, best_pair = raw[a, b], {a, b}
    assert {i, j} == best_pair and alpha == pytest.approx(best)
    assert triangle_shape(np.array([w, v_left[i], v_left[j]])) >= 0.05
    # without the collinearity guard the sliver would have won by Eq. 13 alone
    i2, j2, _ = max_virtual_triangle(w, w + shift, v_left, v_right, min_shape=0.0)
    assert {i2, j2} == {2, 3}


def test_max_virtual_triangle_all_collinear_raises():
    w = np.zeros(2)
    v = np.array([[1.0, 1.0], [2.0, 2.0], [-3.0, -3.0]])
    with pytest.raises(InputError):
        max_virtual_triangle(w, w, v, v)
