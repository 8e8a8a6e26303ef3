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

"""IPdIC's interpolated depths in the reconstruction (``depth_weights._refill``, issue #15): a mismatched key
point after a stretch whose depths IPdIC interpolated is no longer confirmed by those interpolations."""
from __future__ import annotations

import numpy as np
import pytest

from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.stereo.reconstruction import reconstruct
from suture_perception.synth import grasp_truth

from test_calibration import make_rig
from test_reconstruction import line


@pytest.fixture(scope="module")
def params():
    return load_params()


def _filled_after(rig, X: np.ndarray, ul: np.ndarray, ur: np.ndarray, first: int, last: int, shift_px: float):
    """Right key points with ``ur[last]`` mismatched by ``shift_px`` along x (the epipolar direction) and the ones
    from ``first`` to ``last - 1`` re-projected from the depth interpolated along the left arc between
    ``X[first - 1]``'s and the mismatch's (IPdIC's fill, ``ipdic._fill_depths``); and the filled mask."""
    bad = ur.copy()
    bad[last, 0] += shift_px
    z_bad = rig.triangulate(ul[last:last + 1], bad[last:last + 1])[0][0, 2]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    rays = np.column_stack([rig.left.undistort_normalized(ul), np.ones(len(ul))])
    for k in range(first, last):
        z = np.interp(arc[k], [arc[first - 1], arc[last]], [X[first - 1, 2], z_bad])
        bad[k] = rig.project(rays[k:k + 1] * z)[1][0]
    filled = np.zeros(len(ul), bool)
    filled[first:last] = True
    return bad, filled


def test_mismatch_after_an_interpolated_stretch_is_set_aside():
    """A 35 mm line, key points 5-8 interpolated by IPdIC towards key point 9, whose right point is 4 px off along
    the epipolar line (3 mm in depth): as data the interpolations confirm it (a 2 mm detour, the length 0.9 %
    long); told apart, the measured depths alone find it and the interpolations follow the corrected depths."""
    rig = make_rig()
    rec = load_params().reconstruction
    X, L = line(15)
    ul, ur = rig.project(X)
    bad, filled = _filled_after(rig, X, ul, ur, 5, 9, 4.0)
    plain = reconstruct(rig, ul, bad, rec)
    told = reconstruct(rig, ul, bad, rec, filled=filled)
    assert np.abs(plain.keypoints_3d - X).max() > 2e-3 and plain.length / L - 1 > 0.006
    assert np.abs(told.keypoints_3d - X).max() < 0.3e-3
    assert abs(told.length / L - 1) < 0.001


def test_interpolations_of_good_measurements_change_nothing():
    """The same fill from a correct key point 9: nothing is set aside and the reconstruction is the same."""
    rig = make_rig()
    rec = load_params().reconstruction
    X, _ = line(15)
    ul, ur = rig.project(X)
    good, filled = _filled_after(rig, X, ul, ur, 5, 9, 0.0)
    np.testing.assert_allclose(reconstruct(rig, ul, good, rec, filled=filled).points,
                               reconstruct(rig, ul, good, rec).points, rtol=0.0, atol=1e-12)


def _length_error(scene, res) -> float:
    tr = scene.truth
    g = grasp_truth(tr)
    k = int(g["index"]) + 1
    X = np.vstack([np.asarray(tr["centreline"], float)[:k], g["point"]])
    return res.length / float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum()) - 1.0


@pytest.mark.parametrize("scenario, seed", [("noisy_2x", 35), ("epipolar", 33)])
def test_scene_with_a_mismatch_after_an_interpolated_stretch(scene_cache, params, scenario, seed):
    """noisy_2x 35: key points 5-8 run along the epipolar lines and IPdIC interpolates them towards key point 9,
    matched 3.6 mm too near in depth; epipolar 33: the same with key point 11 (3 mm). As data the interpolations
    confirmed the mismatch (lengths +7.2 % and +8.5 %); now both lengths are within 3 %."""
    scene = scene_cache.get(scenario, seed)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert res.depth_filled is not None and res.depth_filled.any()
    assert abs(_length_error(scene, res)) < 0.03
