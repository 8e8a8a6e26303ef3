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

"""Key points of a thin thread with a frayed tip centred with the body's width (``keypoints.body_width_walk``):
fibres splaying from the tip widen the width measured there, and profiles that wide take in lint beside it."""
import cv2
import numpy as np

from left_scene import centreline_distance, render
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect


def _frayed_thread_with_lint():
    """A 3 px thread, a brush of 2 px fibres at its tip (the width measured there comes out near 5 px) and a
    pale 1 px lint strand 5 px beside it over part of its length. Returns (image, centreline, tip, grasp clicks)."""
    t = np.linspace(0.0, 1.0, 2000)
    curve = np.stack([150 + 450 * t, 300 + 40 * np.sin(2.5 * t)], 1)
    img = render(curve, width=3.0, seed=4)
    rng = np.random.default_rng(5)
    tip = curve[0]
    for ang in np.linspace(2.3, 4.0, 7):  # fibres splaying out of the tip
        end = tip + rng.uniform(12, 25) * np.array([np.cos(ang), np.sin(ang)])
        cv2.line(img, tuple(int(v) for v in tip), tuple(int(v) for v in end), (60, 60, 80), 2, cv2.LINE_AA)
    lint = curve[400:1400] + np.array([0.0, 5.0])
    cv2.polylines(img, [np.round(lint).astype(np.int32)], False, (90, 95, 120), 1, cv2.LINE_AA)
    return img, curve, tip + np.array([5.0, 8.0]), curve[1700] + np.array([3.0, -6.0])


def test_key_points_centred_with_the_body_width():
    img, curve, tip_click, grasp_click = _frayed_thread_with_lint()
    params = load_params()
    res = detect(img, tip_click, grasp_click, params.replace(keypoints__body_width_walk=True))
    assert res.left.thread_width > 1.5 * 3.0  # the tip's width, widened by the fibres
    body = centreline_distance(res.left.keypoints[2:-1], curve)  # past the fibres
    assert len(body) >= 8 and body.max() < 0.5
    off = detect(img, tip_click, grasp_click, params.replace(keypoints__body_width_walk=False))  # the default
    assert centreline_distance(off.left.keypoints[2:-1], curve).max() > 1.0  # the tip's width: pulled to the lint


def test_walk_width_when_the_tip_was_taken_off_a_fibre():
    """``keypoints.frayed_body_width``: with ``body_width_walk`` off, the key points' profiles scale with the walk's
    width only when the centreline's end was taken off a loose fibre (the outline's apex over 1.5 widths from it,
    ``keypoints._off_fibre``); at a plain end they keep the tip's width. A 3 px thread whose tip's width came out
    7 px (fibres splaying there widen it), at 3 and 6 px."""
    from left_scene import arc, outline
    from suture_perception.geometry.rings import Rings
    from suture_perception.left.keypoints import _off_fibre, body_width

    kp = load_params().keypoints
    assert not kp.body_width_walk and kp.frayed_body_width
    for width in (3.0, 6.0):
        curve = arc()
        rings = Rings([outline(curve, width)])
        walked = np.searchsorted(rings.arc, np.arange(1, 12) * 25.0)
        tip, axis = curve[0], (curve[0] - curve[20]) / np.linalg.norm(curve[0] - curve[20])
        wide = 7.0 / 3.0 * width  # the width measured at a frayed tip
        assert _off_fibre(tip, axis, tip + 5.0 * width * axis, wide / 2.5)      # the apex out on a fibre
        assert not _off_fibre(tip, axis, tip + 0.5 * wide * axis, wide)         # a plain end's apex
        assert not _off_fibre(tip, None, tip + 5.0 * width * axis, width)       # no axis: no test
        assert abs(body_width(rings, walked, wide, kp, True) - width) < 0.15 * width
        assert body_width(rings, walked, wide, kp, False) == wide
        assert body_width(rings, walked, 0.5 * width, kp, True) == 0.5 * width  # never wider than the tip's
