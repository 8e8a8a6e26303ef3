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

"""Key points where a vessel crosses the thread and joins its outline (``keypoints._without_spurs``):
the outline walk went out along the vessel and back, its key points off the thread by up to the
branch's length and the tip-to-grasp polyline far too long (noisy_1x seed 34: +28 % length). Local
renders (``left_scene``) of a thread with a dark branch crossing it, checked against the exact
centreline."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from left_scene import arc, centreline_distance, render
from suture_perception.geometry.polyline import arc_length
from suture_perception.left.keypoints import _without_spurs
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect


@pytest.fixture(scope="module")
def params():
    return load_params()


def _with_branch(curve: np.ndarray, at: int, angle_deg: float, lengths: tuple[float, float], width: float,
                 seed: int = 5) -> np.ndarray:
    """The thread along ``curve`` crossed at ``curve[at]`` by a straight dark branch at ``angle_deg`` to the
    image's x axis, ``lengths`` px long on either side of the thread, as dark and as wide as the thread."""
    img = render(curve, width=width, seed=seed).astype(np.float32)
    a = np.radians(angle_deg)
    d = np.array([np.cos(a), np.sin(a)])
    t = np.linspace(-lengths[0], lengths[1], 800)
    branch = curve[at] + t[:, None] * d
    h, w = img.shape[:2]
    near = np.zeros((h, w), np.uint8)
    cv2.polylines(near, [np.round(branch).astype(np.int32)], False, 1, int(np.ceil(width)) + 4)
    yy, xx = np.nonzero(near)
    dist, _ = cKDTree(branch).query(np.stack([xx, yy], 1))
    alpha = np.zeros((h, w), np.float32)
    alpha[yy, xx] = np.clip(width / 2 + 0.5 - dist, 0, 1)
    img *= 1 - 0.8 * alpha[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("angle,width", [(60.0, 4.0), (70.0, 4.0), (110.0, 4.0), (120.0, 4.0)])
def test_key_points_stay_on_the_thread_across_a_vessel(params, angle, width):
    """A vessel crossing the thread (60 px each side, as wide): every key point within 1.5 px of the true
    centreline and the key point polyline within 4 % of the true tip-to-grasp arc (its chords are a
    little short); with the spur removal off the walk's detour along the vessel is there (35-55 px off,
    +20-24 % long)."""
    curve = arc()
    g = 1400
    img = _with_branch(curve, 700, angle, (60.0, 60.0), width)
    clicks = (curve[0] + [-14.0, 10.0], curve[g] + [0.0, 30.0])
    true_arc = float(arc_length(curve[:g + 1])[-1])
    kp = np.asarray(detect(img, *clicks, params).left.keypoints)
    assert centreline_distance(kp, curve).max() < 1.5
    assert abs(arc_length(kp)[-1] / true_arc - 1.0) < 0.04
    off = detect(img, *clicks, params.replace(keypoints__spur_turn_deg=180.0)).left
    assert centreline_distance(off.keypoints, curve).max() > 20.0  # the detour the removal takes out
    assert arc_length(off.keypoints)[-1] / true_arc - 1.0 > 0.1


def test_a_sharp_bend_is_no_spur(params):
    """A hairpin of the walk that does not retrace its own path (a thread bending back) keeps its points."""
    kp = params.keypoints
    tip, grasp = np.array([0.0, 0.0]), np.array([0.0, 30.0])
    pts = [np.array([25.0, 0.0]), np.array([40.0, 15.0]), np.array([25.0, 30.0])]
    normals = [np.array([0.0, 1.0])] * 3
    out, _ = _without_spurs(pts, normals, tip, grasp, 3.0, kp)
    assert len(out) == 3


def test_a_walk_out_and_back_is_a_spur(params):
    """Points out along a branch and back on its other side (retracing it) are dropped, the thread's kept."""
    kp = params.keypoints
    tip, grasp = np.array([0.0, 0.0]), np.array([100.0, 0.0])
    pts = [np.array([25.0, 0.0]), np.array([50.0, 0.0]), np.array([50.0, 22.0]), np.array([50.0, 45.0]),
           np.array([50.3, 30.0]), np.array([50.2, 8.0]), np.array([75.0, 0.0])]
    out, _ = _without_spurs(pts, [np.zeros(2)] * len(pts), tip, grasp, 3.0, kp)
    assert np.allclose(np.array(out)[:, 1], 0.0)
    assert len(out) >= 3
