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

"""A grasp where the thread meets its epipolar lines at a shallow angle
(``reconstruction.depth_fit_grasp_shallow_sine``): its crossing, and the key points' before it, moved along the
line by a centre a fraction of a pixel (or, beside a shadow, a width) across the thread, give the grasp's depth
from the whole thread's sine-weighted fit instead; a retry refused as texture keeps the first pass's reason."""
from __future__ import annotations

import numpy as np
import pytest

from suture_perception.errors import NotFoundError
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.synth import grasp_truth


@pytest.fixture(scope="module")
def params():
    return load_params()


def _run(scene, params):
    tr = scene.truth
    return detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)


def _grasp_mm(scene, res) -> float:
    return float(np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(scene.truth)["point"]))) * 1e3


def _length_pct(scene, res) -> float:
    true = grasp_truth(scene.truth)["length"]
    return (res.length - true) / true * 100.0


def test_a_dark_thread_beside_its_shadow_takes_the_grasp_depth_from_the_whole_thread(scene_cache, params):
    """dark seed 1: the thread runs almost along the epipolar lines for its last key points (sines 0.05-0.27), a
    shadow beside it pulls one left key point a width across (its crossing 8 px along the line), and the grasp
    interpolated from it came out 6 mm off in 3D (7 px in the right image). Those key points counted as
    unmeasured, the sine-weighted fit over the thread places the grasp within 1 mm, and the self-check passes it."""
    scene = scene_cache.get("dark", 1)
    old = _run(scene, params.replace(reconstruction__depth_fit_grasp_shallow_sine=0.0))
    assert _grasp_mm(scene, old) > 4.0
    res = _run(scene, params)
    assert _grasp_mm(scene, res) < 1.0
    assert not res.verdict.failed


def test_a_measured_shallow_grasp_gives_way_to_the_fit(scene_cache, params):
    """dark seed 24: IPdIC measured the grasp on a crossing at sine 0.09 (its depth 1.8 mm off, the length 13.7 %
    long with a shallow crossing before it); the fit, which no single measurement decides, places it within
    1 mm and the length within 5 %."""
    scene = scene_cache.get("dark", 24)
    old = _run(scene, params.replace(reconstruction__depth_fit_grasp_shallow_sine=0.0))
    assert abs(_length_pct(scene, old)) > 10.0 and _grasp_mm(scene, old) > 1.5
    res = _run(scene, params)
    assert abs(_length_pct(scene, res)) < 5.0 and _grasp_mm(scene, res) < 1.0


def test_a_shallow_grasp_one_measurement_would_move_keeps_its_crossing(scene_cache, params):
    """glints seed 21: the grasp's crossing at sine 0.25 is right (0.03 mm); a glint pulls a key point before it
    two pixels across, and the fit, which that one stretch moves by more than the crossing's own uncertainty
    (``across_noise_px / sine``), would put the grasp 1.9 mm off: the crossing is kept."""
    scene = scene_cache.get("glints", 21)
    res = _run(scene, params)
    assert _grasp_mm(scene, res) < 0.2
    loose = _run(scene, params.replace(reconstruction__across_noise_px=3.0))  # a bar the fit passes
    assert _grasp_mm(scene, loose) > 1.0


def test_a_retry_refused_as_texture_keeps_the_first_reason(scene_cache, params):
    """dyed seed 25: the first pass's outline (a faded stretch, its mask following the shadow) misses the grasp
    click's RoI; the retry's lower floor lets the cloth's weave in and is refused as texture. The answer is the
    first pass's reason, not the texture."""
    scene = scene_cache.get("dyed", 25)
    with pytest.raises(NotFoundError, match="does not pass through the RoI of the grasp click"):
        _run(scene, params)
