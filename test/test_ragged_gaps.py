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

"""A gap of the thread's mask whose far end a glint cut obliquely (``gaps._ends_facing_pieces``): that end
shows two shallow corners instead of a cap, ``facing_ends`` found no pair, and the outline stopped at the
glint: a grasp click beyond it got the gap's end as its grasp (glints seed 39: 11 px off in the right
image, the length 6.6 % short). Local renders (``left_scene``) with an oblique glint, checked against the
exact centreline."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, centreline_distance, render
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect


@pytest.fixture(scope="module")
def params():
    return load_params()


def _with_ragged_glint(curve: np.ndarray, at: int, width: float, gap: float, skew: float, seed: int = 4
                       ) -> np.ndarray:
    """The thread along ``curve`` with a light glint across it at ``curve[at]``, ``gap`` px long along the
    thread, reaching ``skew`` px farther over one half of its width (the far piece's end is a sliver on
    one side: no cap)."""
    img = render(curve, width=width, seed=seed).astype(np.float32)
    t = curve[at + 5] - curve[at - 5]
    t /= np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    c, h, a, b = curve[at], width, 0.5 * gap, 0.5 * gap + skew
    mask = np.zeros(img.shape[:2], np.uint8)
    for quad in (np.array([c - a * t - h * n, c + a * t - h * n, c + a * t + h * n, c - a * t + h * n]),
                 np.array([c + a * t - h * n, c + b * t - h * n, c + b * t + 0.1 * n, c + a * t + 0.1 * n])):
        cv2.fillConvexPoly(mask, np.round(quad * 16).astype(np.int32), 1, cv2.LINE_AA, 4)
    img[mask > 0] = (200.0, 210.0, 245.0)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("width,gap,skew", [(2.5, 4.0, 8.0), (3.0, 4.0, 8.0), (3.0, 5.0, 8.0)])
def test_grasp_beyond_a_ragged_glint(params, width, gap, skew):
    """The grasp click 18 px past the glint: the grasp within 1.5 px of the click's foot on the true
    centreline and every key point on the thread (before: the grasp 16-17 px short, on the gap's end, for
    a 4 + 8 px glint on a 2.5 px thread and a 5 + 8 px one on a 3 px thread)."""
    curve = arc()
    g = 1220
    img = _with_ragged_glint(curve, 1150, width, gap, skew)
    res = detect(img, curve[0] + [-14.0, 10.0], curve[g] + [0.0, 30.0], params).left
    foot = curve[int(np.argmin(np.linalg.norm(curve - (curve[g] + [0.0, 30.0]), axis=1)))]
    assert np.linalg.norm(res.grasp - foot) < 1.5
    assert centreline_distance(res.keypoints, curve).max() < 1.5
