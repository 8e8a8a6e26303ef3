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

"""Tests of suture_perception.stereo.virtual_points (the virtual point set V^C)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from suture_perception.errors import InputError
from suture_perception.params import load_params
from suture_perception.stereo.virtual_points import VirtualPoints, read_corner_pairs

from test_calibration import make_rig


@pytest.fixture(scope="module")
def rig():
    return make_rig()


@pytest.fixture(scope="module")
def vp(rig):
    return VirtualPoints.from_params(rig, load_params().ipdic)


def test_from_calibration_visible_and_exact(rig, vp):
    ipdic = load_params().ipdic
    assert len(vp) > 1000
    assert vp.depth.min() >= ipdic.vp_depth_min - 1e-12 and vp.depth.max() <= ipdic.vp_depth_max + 1e-12
    assert len(np.unique(np.round(vp.depth, 9))) == ipdic.vp_depth_layers
    m = ipdic.vp_margin_px
    assert rig.left.inside(vp.left, m).all() and rig.right.inside(vp.right, m).all()
    ul, ur = rig.project(vp.X)
    assert np.abs(ul - vp.left).max() < 1e-9 and np.abs(ur - vp.right).max() < 1e-9
    X, err = rig.triangulate(vp.left, vp.right)
    assert np.abs(X - vp.X).max() < 1e-6 and err.max() < 1e-6
    # no two points share a left pixel (the layers are staggered)
    assert len(np.unique(np.round(vp.left, 6), axis=0)) == len(vp)


def test_working_volume_within_the_overlap_of_the_views(rig):
    from suture_perception.stereo.virtual_points import working_volume
    near, far = rig.depth_range()
    params = load_params()
    lo, hi = params.ipdic.vp_depth_min, params.ipdic.vp_depth_max

    def volume(**vp):
        return working_volume(rig, params.replace(**{f"ipdic__vp_depth_{k}": v for k, v in vp.items()}).ipdic)

    assert volume() == (lo, hi)                                  # as set
    assert volume(min=0.0, max=0.0) == (near, far)               # 0: the overlap's own bounds
    assert volume(min=0.0) == (near, hi)
    # a working volume no grid point of which both cameras see: V^C over the whole overlap
    beyond = VirtualPoints.from_params(rig, params.replace(ipdic__vp_depth_min=1e-3, ipdic__vp_depth_max=2e-3).ipdic)
    assert near - 1e-12 <= beyond.depth.min() and beyond.depth.max() <= far + 1e-12


def test_right_image_coverage(rig, vp):
    """The set covers the overlap of both images, not only a corner of it."""
    w, h = rig.left.size
    for pts in (vp.left, vp.right):
        hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=4, range=[[0, w], [0, h]])
        assert (hist > 0).sum() >= 10


def test_queries(vp):
    q = np.array([700.0, 480.0])
    idx = vp.nearest(q, 12)
    assert idx.shape == (12,)
    d = np.linalg.norm(vp.left[idx] - q, axis=1)
    assert np.all(np.diff(d) >= 0)
    brute = np.sort(np.linalg.norm(vp.left - q, axis=1))[:12]
    assert np.allclose(d, brute)
    near = vp.within(q, 40.0)
    all_d = np.linalg.norm(vp.left - q, axis=1)
    assert set(near.tolist()) == set(np.flatnonzero(all_d <= 40.0).tolist())
    assert vp.nearest(np.array([[700.0, 480.0], [100.0, 100.0]]), 5).shape == (2, 5)
    i3 = vp.nearest_3d(vp.X[7], 3)
    assert i3[0] == 7
    with pytest.raises(InputError):
        vp.nearest([np.nan, 1.0], 3)


def test_box_builds_the_part_of_the_full_set_around_it(rig, vp):
    box = (600.0, 350.0, 820.0, 560.0)
    part = VirtualPoints.from_params(rig, load_params().ipdic, box)
    assert part.box == box and vp.box is None
    # the same points with the same values, in the same order, a few beyond the box included
    rows = {tuple(p): i for i, p in enumerate(vp.left)}
    idx = np.array([rows[tuple(p)] for p in part.left])
    assert np.all(np.diff(idx) > 0) and len(idx) < len(vp) / 10
    for name in ("X", "left", "right"):
        np.testing.assert_array_equal(getattr(part, name), getattr(vp, name)[idx])
    inside = (vp.left >= box[:2]).all(axis=1) & (vp.left <= box[2:]).all(axis=1)
    assert set(np.flatnonzero(inside)) < set(idx)
    # covers: the neighbours of a query are those of the full set when its k-th is nearer than the box edge
    centre, edge = np.array([[710.0, 455.0]]), np.array([[605.0, 455.0]])
    assert part.covers(centre, 12) and vp.covers(edge, 12) and not part.covers(edge, 12)
    assert not part.covers(np.vstack([centre, edge]), 12) and not part.covers(centre, len(part) + 1)
    np.testing.assert_array_equal(idx[part.nearest(centre, 12)], vp.nearest(centre, 12))


def test_triangles_not_collinear(vp):
    """Neighbours of a pixel span a 2D neighbourhood (triangles with area), as Eq. 13 needs."""
    q = np.array([760.0, 520.0])
    idx = vp.nearest(q, 10)
    P = vp.left[idx] - q
    cross = np.abs(P[:, None, 0] * P[None, :, 1] - P[:, None, 1] * P[None, :, 0])
    assert cross.max() > 50.0  # px^2
    sv = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
    assert sv[1] > 0.2 * sv[0]


@pytest.mark.parametrize("fmt", ["csv", "txt", "npz", "npz_lr", "yaml"])
def test_corner_pairs_round_trip(tmp_path, rig, vp, fmt):
    sel = np.arange(0, len(vp), 97)
    left, right = vp.left[sel], vp.right[sel]
    pairs = np.hstack([left, right])
    if fmt == "csv":
        path = tmp_path / "pairs.csv"
        vp.subset(sel).to_corner_pairs(path)
    elif fmt == "txt":
        path = tmp_path / "pairs.txt"
        lines = ["u_l v_l u_r v_r", "# a comment"] + [" ".join(f"{v:.9f}" for v in row) for row in pairs]
        path.write_text("\n".join(lines) + "\n")
    elif fmt == "npz":
        path = tmp_path / "pairs.npz"
        np.savez(path, pairs=pairs)
    elif fmt == "npz_lr":
        path = tmp_path / "pairs.npz"
        np.savez(path, left=left, right=right)
    else:
        path = tmp_path / "pairs.yaml"
        path.write_text(yaml.safe_dump({"pairs": pairs.tolist()}))
    loaded = VirtualPoints.from_corner_pairs(path, rig)
    assert len(loaded) == len(sel)
    assert np.abs(loaded.X - vp.X[sel]).max() < 1e-6


def test_corner_pairs_drop_mismatches(tmp_path, rig, vp):
    sel = np.arange(0, len(vp), 50)
    pairs = np.hstack([vp.left[sel], vp.right[sel]])
    pairs[:5, 3] += 25.0  # five pairs off their epipolar lines
    path = tmp_path / "pairs.npz"
    np.savez(path, pairs=pairs)
    loaded = VirtualPoints.from_corner_pairs(path, rig)
    assert len(loaded) == len(sel) - 5


def test_bad_inputs(tmp_path, rig):
    with pytest.raises(InputError, match="depth_min"):
        VirtualPoints.from_calibration(rig, 0.3, 0.2)
    with pytest.raises(InputError, match="overlap"):
        VirtualPoints.from_calibration(rig, 0.001, 0.002, 24.0, 2)
    bad = tmp_path / "bad.csv"
    bad.write_text("1 2 3 4\n5 6 x 8\n")
    with pytest.raises(InputError, match="line 2"):
        read_corner_pairs(bad)
    three = tmp_path / "three.csv"
    three.write_text("1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match="4 numbers"):
        read_corner_pairs(three)
    with pytest.raises(InputError, match="no such file"):
        read_corner_pairs(tmp_path / "missing.csv")
    npz = tmp_path / "other.npz"
    np.savez(npz, foo=np.zeros((3, 4)))
    with pytest.raises(InputError, match="pairs"):
        read_corner_pairs(npz)
    few = tmp_path / "few.csv"
    few.write_text("100 100 90 100\n")
    with pytest.raises(InputError, match="consistent"):
        VirtualPoints.from_corner_pairs(few, rig)


def test_the_grid_is_bounded_whatever_the_image_size():
    """A CameraInfo of 100000 x 100000 px (the fuzz run's) asked for 139 million grid points
    (13 GB); the step widens instead, so the work per calibration is bounded."""
    import time

    from suture_perception.geometry.calibration import StereoCalibration

    n = 100_000
    K = np.array([[60_000.0, 0.0, n / 2], [0.0, 60_000.0, n / 2], [0.0, 0.0, 1.0]])
    calib = StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3), [-0.03, 0.0, 0.0], (n, n))
    t0 = time.perf_counter()
    ipdic = load_params().ipdic
    vp = VirtualPoints.from_params(calib, ipdic)
    assert 1000 < len(vp) <= ipdic.vp_max_grid_points
    assert time.perf_counter() - t0 < 30.0
