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


"""An instrument across the thread near its tip: the left stage stops at the instrument's edge, and a result
whose tip is that edge while the tip click points past it, on the thread beyond, is refused (``tip_free``)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.geometry.polyline import arc_length
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.synth import grasp_truth

BAR_FROM_TIP, BAR_HALF_WIDTH, BAR_HALF_LENGTH = 12.0, 3.0, 30.0  # thread widths


@pytest.fixture(scope="module")
def params():
    return load_params()


def _paint_bar(image: np.ndarray, centre: np.ndarray, tangent: np.ndarray, width: float) -> None:
    """A steel-grey bar across the thread at ``centre`` (20 deg off the perpendicular to ``tangent``)."""
    t = tangent / np.linalg.norm(tangent)
    along = np.cos(np.radians(20.0)) * np.array([-t[1], t[0]]) + np.sin(np.radians(20.0)) * t
    side = np.array([-along[1], along[0]])
    corners = [centre + a * BAR_HALF_LENGTH * width * along + b * BAR_HALF_WIDTH * width * side
               for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    cv2.fillConvexPoly(image, np.round(np.array(corners) * 16).astype(np.int32), (150, 152, 158), cv2.LINE_AA, 4)


def _occluded(scene):
    """(left, right, left centreline, width): the pair with a bar across the thread ``BAR_FROM_TIP`` widths
    from its tip, in both images at the thread's true points."""
    tr = scene.truth
    width = float(tr["thread_width_px"])
    images = []
    for image, key in ((scene.left, "centreline_left"), (scene.right, "centreline_right")):
        line = np.asarray(tr[key], float)
        i = int(np.searchsorted(arc_length(np.asarray(tr["centreline_left"], float)), BAR_FROM_TIP * width))
        out = image.copy()
        _paint_bar(out, line[i], line[i + 3] - line[i - 3], width)
        images.append(out)
    return images[0], images[1], np.asarray(tr["centreline_left"], float), width


def _click_near(point: np.ndarray, width: float) -> np.ndarray:
    return point + 6.0 * width * np.array([0.6, 0.8])  # a manual click's error: about 20 px to the side


@pytest.mark.parametrize("seed", [0, 4])
def test_tip_at_an_instrument_edge_with_the_click_beyond_is_refused(scene_cache, params, seed):
    scene = scene_cache.get("1x", seed)
    left, right, line, width = _occluded(scene)
    res = detect(left, _click_near(line[0], width), scene.truth["clicks"]["grasp"], params, right=right,
                 calib=scene.calib)
    truth = grasp_truth(scene.truth)
    right_tip = float(np.linalg.norm(res.left.tip - line[0])) <= 3.0 * width
    right_length = abs(float(res.length) / truth["length"] - 1.0) <= 0.03
    if not (right_tip and right_length):  # stopped at the bar: the tip is no free end
        assert "tip_free" in res.verdict.failed, res.verdict.to_json()
        assert res.to_json()["ok"] is False


@pytest.mark.parametrize("seed", [0, 4])
def test_a_tip_click_at_the_instrument_edge_designates_it(scene_cache, params, seed):
    """The same pair, the tip click on the near side of the bar: the operator designates that end."""
    scene = scene_cache.get("1x", seed)
    left, right, line, width = _occluded(scene)
    near = line[int(np.searchsorted(arc_length(line), (BAR_FROM_TIP + 8.0) * width))]
    res = detect(left, _click_near(near, width), scene.truth["clicks"]["grasp"], params, right=right,
                 calib=scene.calib)
    assert res.verdict.checks["tip_free"].passed, res.verdict.to_json()
    assert res.verdict.checks["tip_free"].value == 1.0
