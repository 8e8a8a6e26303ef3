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

"""A self-crossing thread (paper Fig. 14) end to end: both key point sets are matched in the right
image, triangulated onto the true 3D centreline, and reported by the JSON."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from suture_perception.pipeline.detect import detect
from suture_perception.params import load_params


@pytest.mark.parametrize("seed", [0, 3])
def test_second_set_is_matched_and_triangulated(scene_cache, seed):
    scene = scene_cache.get("crossing", seed)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], load_params(), right=scene.right,
                 calib=scene.calib)
    extra_l, extra_r = res.left.keypoints_extra, res.keypoints_extra_right
    assert len(extra_l) >= 3 and extra_r.shape == extra_l.shape
    ok = np.all(np.isfinite(extra_r), axis=1)
    assert ok.mean() >= 0.8
    # the right matches lie on the true right centreline, their 3D points on the true 3D one
    right_line = cKDTree(np.asarray(tr["centreline_right"]))
    assert np.median(right_line.query(extra_r[ok])[0]) < 2.0
    # their triangulation (a stretch along the epipolar lines, as in seed 3, is ill-conditioned in depth)
    X, _ = scene.calib.triangulate(extra_l[ok], extra_r[ok])
    np.testing.assert_allclose(res.points_extra, X)
    d3 = cKDTree(np.asarray(tr["centreline"])).query(res.points_extra)[0]
    assert np.median(d3) < 1.5e-3
    doc = json.loads(json.dumps(res.to_json()))
    assert len(doc["keypoints_extra_right"]) == len(doc["keypoints_extra_left"])
    assert [p is None for p in doc["keypoints_extra_right"]] == list(~ok)
    assert np.allclose(doc["points_extra"], res.points_extra)
