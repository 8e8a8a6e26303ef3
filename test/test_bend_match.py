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
"""Key points inserted at tight bends are optional in the right matching (``stereo.bend_match``, issue #22)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from suture_perception.geometry.camera import distort
from suture_perception.params import load_params
from suture_perception.pipeline import left_pass, stereo_pass
from suture_perception.pipeline.detect import detect
from suture_perception.stereo import bend_match, ipdic
from suture_perception.stereo.depth_fill import crossing_sine
from suture_perception.stereo.ipdic_steps import MatchConfigs


@pytest.fixture(scope="module")
def params():
    return load_params()


def _detect_marking(scene, params, monkeypatch, row: int):
    """``detect`` with left key point ``row`` marked as inserted at a bend; every ``match_ipdic`` call's key
    points and the ``match_with_optional`` result recorded."""
    original_plan, original_match, original_opt = (left_pass.plan_keypoints, ipdic.match_ipdic,
                                                   bend_match.match_with_optional)
    calls, results = [], []

    def plan(*args, **kwargs):
        kps = original_plan(*args, **kwargs)
        mask = np.zeros(len(kps.keypoints), bool)
        mask[row] = True
        return replace(kps, inserted=mask)

    def match(calib, kl, *args, **kwargs):
        m = original_match(calib, kl, *args, **kwargs)
        calls.append((np.array(kl, float), m))
        return m

    def optional(*args, **kwargs):
        results.append(original_opt(*args, **kwargs))
        return results[-1]

    monkeypatch.setattr(left_pass, "plan_keypoints", plan)
    monkeypatch.setattr(ipdic, "match_ipdic", match)
    monkeypatch.setattr(stereo_pass, "match_with_optional", optional)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    return res, calls, results[0]


def test_walk_key_points_are_matched_as_without_the_inserted_one(scene_cache, params, monkeypatch):
    """A key point marked inserted on a plain scene: the walk's key points are matched by one chain without
    it (exactly ``match_ipdic`` of the others, so a bad inserted match cannot lead the chain astray), and the
    inserted point, where the thread crosses the epipolar lines steeply (sine > 0.9 on both sides), keeps its
    own crossing (not the interpolated depth), within a pixel of where the plain chain puts it."""
    scene = scene_cache.get("dark", 0)
    _, plain_calls, _ = _detect_marking(scene, params, monkeypatch, 0)  # the tip marked: never optional
    kl_plain, plain = plain_calls[0]
    kl_u = scene.calib.left.undistort(kl_plain)
    row = 6
    sides = [crossing_sine(scene.calib, kl_u[row:row + 1], d[None]) for d in
             (kl_u[row] - kl_u[row - 1], kl_u[row + 1] - kl_u[row])]
    assert min(sides) > 0.9
    monkeypatch.undo()
    res, calls, got = _detect_marking(scene, params, monkeypatch, row)
    walk = np.delete(np.arange(len(kl_plain)), row)
    assert len(calls) == 1
    kl, m = calls[0]
    np.testing.assert_array_equal(kl, kl_plain[walk])
    np.testing.assert_array_equal(got.keypoints[walk], m.keypoints)
    assert not got.steps[row].depth
    assert np.linalg.norm(got.keypoints[row] - plain.keypoints[row]) < 1.0


def test_consistency_needs_one_crossing_near_the_neighbours_depth(scene_cache, params):
    """``_consistent``: a match is kept only on a steep line, with exactly one crossing within the snap radius
    of the point the neighbours' depth gives, and lying within that radius itself."""
    calib = scene_cache.get("1x", 0).calib

    class Thread:  # only the width is read
        width = 3.0

    snap = params.ipdic.snap_radius_widths * Thread.width
    interp = np.array([[300.0, 200.0]] * 4)
    right = distort(calib.right, interp + np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [snap + 1.0, 0.0]]))
    one, two = np.array([[301.0, 200.0]]), np.array([[301.0, 200.0], [300.0 - 0.8 * snap, 200.0]])
    steep = np.array([True, True, False, True])
    got = bend_match._consistent(calib, right, interp, [one, two, one, one], steep, Thread, MatchConfigs.of(params))
    assert got.tolist() == [True, False, False, False]


def test_a_grazing_line_at_a_bend_is_not_steep(scene_cache, params):
    """The line through a bend's apex runs along the thread on one side (the incoming strand): the smaller of
    the two sides' sines decides, not the chord between the neighbours."""
    calib = scene_cache.get("1x", 0).calib
    x = calib.left.undistort(np.array([[400.0, 300.0]]))
    e = calib.epipole_left
    along = (e[2] * x - e[:2])[0]
    along /= np.linalg.norm(along)
    across = np.array([-along[1], along[0]])
    side_a, side_b = along + 0.05 * across, across  # nearly along the line, and across it
    sines = [crossing_sine(calib, x, d[None])[0] for d in (side_a, side_b, side_a + side_b)]
    assert sines[0] < params.reconstruction.depth_fit_min_sine < min(sines[1], sines[2])
