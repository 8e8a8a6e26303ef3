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
"""Key points at tight bends (``keypoints.bend_widths``, ``left.bends``)."""
from __future__ import annotations

import numpy as np
import pytest

from left_scene import centreline_distance, outline
from suture_perception.left import bends, keypoints as K
from suture_perception.params import load_params

WIDTH = 3.3


@pytest.fixture(scope="module")
def params():
    return load_params()


def hairpin(radius: float = 7.5, step: float = 0.25) -> np.ndarray:
    """A thread from (100, 200) right to x = 300, a half circle of ``radius`` and back left to x = 150."""
    out = np.stack([np.arange(100.0, 300.0, step), np.full(int(200 / step), 200.0)], 1)
    a = np.linspace(-np.pi / 2, np.pi / 2, int(np.pi * radius / step))
    bend = np.stack([300.0 + radius * np.cos(a), 200.0 + radius + radius * np.sin(a)], 1)
    back = np.stack([np.arange(300.0, 150.0, -step), np.full(int(150 / step), 200.0 + 2 * radius)], 1)
    return np.vstack([out, bend[1:], back[1:]])


def _plan(curve, click, params, share):
    cfg = params.replace(keypoints__bend_widths=share).keypoints
    return K.plan_keypoints(outline(curve, WIDTH), [], curve[0], click, WIDTH, cfg, params.ipdic)


def _path_off(points, curve):
    """The largest distance of the key point polyline (sampled every 0.25 px) to the true centreline."""
    dense = [a + t * (b - a) for a, b in zip(points[:-1], points[1:])
             for t in np.linspace(0.0, 1.0, max(int(np.linalg.norm(b - a) / 0.25), 2))]
    return float(centreline_distance(np.array(dense), curve).max())


@pytest.mark.parametrize("radius", [6.0, 7.5, 9.0])
def test_key_points_follow_a_hairpin_to_within_the_share_of_a_width(params, radius):
    """A hairpin bend tighter than the key point spacing: without ``bend_widths`` the polyline through the key
    points cuts across it by more than the share of a width (somewhere); with it, the key points follow the
    thread to within that share (and a key point lies on the bend)."""
    curve = hairpin(radius)
    click = np.array([200.0, 200.0 + 2 * radius + 12.0])  # below the back leg
    share = 0.5
    off = _plan(curve, click, params, 0.0).keypoints
    on = _plan(curve, click, params, share).keypoints
    assert _path_off(off, curve) > share * WIDTH
    assert _path_off(on, curve) <= share * WIDTH + 0.35  # the key points themselves lie within ~0.3 px
    assert len(on) > len(off)
    assert centreline_distance(on, curve).max() < 0.5
    assert (on[:, 0] > 300.0 + 0.5 * radius).any()  # one at the bend's apex side


def test_straight_or_gently_curved_thread_gets_no_extra_key_points(params):
    """Threads whose chords between key points stay on the thread: identical key points with and without."""
    t = np.linspace(0.0, 1.0, 1600)
    straight = np.stack([100 + 400 * t, 200 + 150 * t], 1)
    arc = np.stack([300 + 150 * np.cos(np.pi * t), 300 - 150 * np.sin(np.pi * t)], 1)
    for curve, click in ((straight, np.array([400.0, 250.0])), (arc, np.array([300.0, 135.0]))):
        off = _plan(curve, click, params, 0.0)
        on = _plan(curve, click, params, 0.5)
        np.testing.assert_array_equal(on.keypoints, off.keypoints)
    cfg = params.replace(keypoints__bend_widths=0.5).keypoints  # a straight thread is not even sampled
    off = _plan(straight, np.array([400.0, 250.0]), params, 0.0)
    assert not bends.may_cut_bends(list(off.keypoints[1:-1]), straight[0], off.grasp, WIDTH, cfg)


def test_the_turn_prefilter_sees_the_hairpin(params):
    """``may_cut_bends`` (which spares the centreline sampling) does not miss the hairpin's cut."""
    curve = hairpin(7.5)
    off = _plan(curve, np.array([200.0, 227.0]), params, 0.0)
    cfg = params.replace(keypoints__bend_widths=0.5).keypoints
    assert bends.may_cut_bends(list(off.keypoints[1:-1]), curve[0], off.grasp, WIDTH, cfg)


def test_inserted_key_points_are_marked(params):
    """``KeyPoints.inserted`` marks exactly the key points the bends added (the right matching treats them as
    optional, ``stereo.bend_match``): the others are the walk's own, as without ``bend_widths``."""
    curve = hairpin(7.5)
    click = np.array([200.0, 227.0])
    off = _plan(curve, click, params, 0.0)
    on = _plan(curve, click, params, 0.5)
    assert not off.inserted.any() and len(off.inserted) == len(off.keypoints)
    assert on.inserted.sum() == len(on.keypoints) - len(off.keypoints) > 0
    assert not on.inserted[0] and not on.inserted[-1]
    np.testing.assert_array_equal(on.keypoints[~on.inserted], off.keypoints)
