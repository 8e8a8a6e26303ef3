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

"""``ipdic.second_look``: key points matched again at their interpolated depths (issue #15, point 4)."""
from __future__ import annotations

import numpy as np
import pytest

from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.stereo import ipdic
from suture_perception.synth import grasp_truth


@pytest.fixture(scope="module")
def params():
    return load_params()


def _steps(monkeypatch) -> list:
    """The MatchSteps of every ``match_ipdic`` call while the test runs."""
    calls = []
    original = ipdic.match_ipdic

    def spy(*args, **kwargs):
        match = original(*args, **kwargs)
        calls.append(match.steps)
        return match

    monkeypatch.setattr(ipdic, "match_ipdic", spy)
    return calls


def _right_grasp_px(scene, res) -> float:
    """The right grasp's distance (px) from the right image of the true centreline point nearest the left grasp."""
    left = np.asarray(scene.truth["centreline_left"], float)
    i = int(np.argmin(np.linalg.norm(left - res.left.grasp, axis=1)))
    return float(np.linalg.norm(res.grasp_right - np.asarray(scene.truth["centreline_right"], float)[i]))


def test_lift_near_the_grasp_matched_at_the_interpolated_depth(scene_cache, params, monkeypatch):
    """drape seed 18: from the tip the thread runs within 4-10 deg of the epipolar lines (no crossing to
    measure), then rises 1.8 mm towards the grasp, where it crosses them at 12-21 deg. The chained prediction
    stays at the tip's depth and lands 6.6 and 8.7 px from those crossings, beyond the snap radius (2 widths,
    6.1 px): without the second look every key point after the tip is interpolated and the grasp, held near
    the tip's depth, is 1.7 px off its true right image (3D: 1.04 mm). With it, the depth interpolated
    from the tip and the thread measured past the grasp puts the grasp 2.7 px from its crossing, which is
    then its match."""
    scene = scene_cache.get("drape", 18)
    tr = scene.truth
    params = params.replace(reconstruction__depth_fit_grasp_min_sine=0.0)  # IPdIC's own depths, no depth fit
    calls = _steps(monkeypatch)
    off = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params.replace(ipdic__second_look=False),
                 right=scene.right, calib=scene.calib)
    steps_off = calls[-1]
    on = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    steps_on = calls[-1]
    assert steps_off[-1].depth and not steps_on[-1].depth
    assert steps_on[-1].kind is ipdic.StepKind.EPIPOLAR
    assert _right_grasp_px(scene, on) < 0.5 * _right_grasp_px(scene, off)
    g = np.asarray(grasp_truth(tr)["point"], float)
    err_on = np.linalg.norm(on.grasp_pose.position - g)
    err_off = np.linalg.norm(off.grasp_pose.position - g)
    assert err_on < 0.6e-3 < err_off
    # the key points the second look did not match keep their interpolated depth
    assert sum(s.depth for s in steps_on) < sum(s.depth for s in steps_off)


def test_second_look_leaves_a_measured_thread_alone(scene_cache, params, monkeypatch):
    """1x seed 1: every key point is on a crossing; the second look has nothing to match and changes nothing."""
    scene = scene_cache.get("1x", 1)
    tr = scene.truth
    calls = _steps(monkeypatch)
    a = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    assert not any(s.depth for s in calls[-1])
    b = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params.replace(ipdic__second_look=False),
               right=scene.right, calib=scene.calib)
    np.testing.assert_array_equal(a.keypoints_right, b.keypoints_right)
    assert a.length == b.length
