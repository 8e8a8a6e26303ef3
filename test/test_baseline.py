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

"""Baseline matcher (epipolar line x right centreline) and its comparison with IPdIC."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from suture_perception.geometry.outline import ThreadOutline
from suture_perception.pipeline.detect import detect
from suture_perception.params import load_params


def _band(p0, p1, width, n=200):
    """Closed outline of a straight thread of ``width`` from p0 to p1 (flat ends)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    nrm = np.array([-d[1], d[0]]) * width / 2
    s = np.linspace(0, 1, n)[:, None]
    a = p0 + s * (p1 - p0) + nrm
    b = (p0 + s * (p1 - p0) - nrm)[::-1]
    return np.vstack([a, b])


def _line_through(p, direction):
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    n = np.array([-d[1], d[0]])
    return np.array([n[0], n[1], -n @ np.asarray(p, float)])


def test_centre_crossing_is_on_the_centreline():
    ring = _band((0, 0), (100, 40), 4.0)
    axis = np.array([100.0, 40.0]) / np.hypot(100, 40)
    centre = np.array([50.0, 20.0])
    for outline in (ThreadOutline([ring]), ThreadOutline([ring[::-1]])):  # either traversal direction
        for angle in (90.0, 60.0, 30.0):  # line direction relative to the thread
            a = np.radians(angle)
            rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            x = outline.centre_crossings(_line_through(centre, rot @ axis), centre + 3.0, 10.0, max_chord=30.0)
            assert x.shape == (1, 2)
            np.testing.assert_allclose(x[0], centre, atol=1e-6)
        # a line almost along the thread gives a long chord: no crossing
        a = np.radians(3.0)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        assert len(outline.centre_crossings(_line_through(centre, rot @ axis), centre, 10.0, max_chord=30.0)) == 0
        # nothing beyond the query radius
        assert len(outline.centre_crossings(_line_through(centre, axis[::-1] * [1, -1]), centre + 40.0, 5.0,
                                            max_chord=30.0)) == 0


def test_crossings_with_a_hole_do_not_span_it():
    """A thread loop: outer outline and the hole; a line through both strands gives two centres."""
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    outer = np.column_stack([100 + 42 * np.cos(t), 100 + 42 * np.sin(t)])
    hole = np.column_stack([100 + 38 * np.cos(t), 100 + 38 * np.sin(t)])  # same orientation as traced
    line = np.array([0.0, 1.0, -100.0])  # v = 100
    only_outer = ThreadOutline([outer]).centre_crossings(line, np.array([100.0, 100.0]), 60.0, max_chord=100.0)
    assert len(only_outer) == 1  # without the hole the chord spans the loop
    both = ThreadOutline([outer, hole]).centre_crossings(line, np.array([100.0, 100.0]), 60.0, max_chord=100.0)
    np.testing.assert_allclose(np.sort(both[:, 0]), [60.0, 140.0], atol=0.05)
    np.testing.assert_allclose(both[:, 1], 100.0)


def test_distort_inverts_undistort():
    from suture_perception.geometry.camera import CameraModel, distort

    cam = CameraModel(1536, 1024, np.array([[2200.0, 0, 770], [0, 2210.0, 515], [0, 0, 1]]),
                      np.array([-0.06, 0.05, 3e-4, -2e-4, -0.01]), "plumb_bob")
    uv = np.random.default_rng(0).uniform([0, 0], [1535, 1023], size=(50, 2))
    np.testing.assert_allclose(distort(cam, cam.undistort(uv)), uv, atol=1e-6)


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_baseline_vs_ipdic_on_generated_scene(scene_cache, params):
    scene = scene_cache.get("1x", 1)
    tr = scene.truth
    centre = np.asarray(tr["centreline"])[: tr["grasp_index"] + 1]
    out = {}
    for matcher in ("ipdic", "baseline"):
        res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params.replace(ipdic__matcher=matcher),
                     right=scene.right, calib=scene.calib)
        assert np.linalg.norm(res.grasp_right - tr["grasp_right"]) < 9.0
        ok = np.all(np.isfinite(res.keypoints_right), axis=1)
        X, _ = scene.calib.triangulate(res.left.keypoints[ok], res.keypoints_right[ok])
        out[matcher] = (cKDTree(centre).query(X)[0], res.length, ok)
    d_ipdic, len_ipdic, ok_ipdic = out["ipdic"]
    assert ok_ipdic.all()
    assert d_ipdic.mean() < 0.5e-3
    assert abs(len_ipdic - tr["length_tip_to_grasp"]) / tr["length_tip_to_grasp"] < 0.02
    # the baseline matches most key points, with a comparable accuracy on this simple scene
    d_base, _, ok_base = out["baseline"]
    assert ok_base.sum() >= 0.5 * len(ok_base)
    assert d_base.mean() < 1.5e-3


def test_chords_of_many_lines_equal_centre_crossings_per_line():
    t = np.linspace(0, 2 * np.pi, 800, endpoint=False)
    outer = np.column_stack([200 + 150 * np.cos(t) + 20 * np.cos(7 * t), 200 + 100 * np.sin(t)])
    hole = np.column_stack([200 + 40 * np.cos(t[::4]), 200 + 30 * np.sin(t[::4])])
    outline = ThreadOutline([outer, hole])
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, np.pi, 60)
    points = rng.uniform(50, 350, (60, 2))
    lines = np.column_stack([np.cos(ang), np.sin(ang), -(np.cos(ang) * points[:, 0] + np.sin(ang) * points[:, 1])])
    chords = outline.chords_of_lines(lines, 120.0)
    found = 0
    for line, p, c in zip(lines, points, chords):
        centre = p + rng.normal(0, 20, 2)
        want = outline.centre_crossings(line, centre, 60.0, 120.0)
        got = c[np.linalg.norm(c - centre, axis=1) <= 60.0]
        np.testing.assert_allclose(got, want)
        found += len(want)
    assert found >= 5


@pytest.mark.parametrize("epipole", [[-4000.0, 300.0, 1.0], [1.0, 0.02, 0.0], [210.0, 190.0, 1.0]],
                         ids=["finite", "at-infinity", "inside-outline"])
def test_chords_through_a_common_point_equal_the_dense_test(epipole):
    # many epipolar-like lines through one point: the pencil search must give exactly the dense result
    t = np.linspace(0, 2 * np.pi, 6000, endpoint=False)
    outer = np.column_stack([200 + 150 * np.cos(t) + 20 * np.cos(7 * t), 200 + 100 * np.sin(t)])
    hole = np.column_stack([200 + 40 * np.cos(t[::4]), 200 + 30 * np.sin(t[::4])])
    outline = ThreadOutline([outer, hole])
    e = np.asarray(epipole, float)
    rng = np.random.default_rng(1)
    through = np.column_stack([rng.uniform(60, 340, 40), rng.uniform(110, 290, 40), np.ones(40)])
    lines = np.cross(e, through)  # the line through e and each point
    lines /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    lines[5] = np.nan  # an undefined line crosses nothing and spoils nothing
    dense = outline.chords_of_lines(lines, 400.0)
    pencil = outline.chords_of_lines(lines, 400.0, epipole=e)
    assert sum(len(c) for c in dense) >= 40
    assert len(dense[5]) == 0
    for a, b in zip(dense, pencil):
        np.testing.assert_array_equal(a, b)
    # the pencil search proper runs only where a pencil line clears the outline
    assert (outline._pencil_candidates(lines, e) is None) == (epipole[2] == 1.0 and epipole[0] > 0)
