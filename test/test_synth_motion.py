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

"""``synth.motion``: motion sequences for tracking, an inextensible thread with exact truth per frame."""
from __future__ import annotations

import numpy as np
import pytest

from suture_perception.synth import grasp_truth
from suture_perception.synth.motion import _keep_lengths, _lift_profile, generate_motion, tracked_grasp


@pytest.fixture(scope="module")
def short():
    return generate_motion("1x", 1, short=True)


def test_short_sequence_phases_drops_and_truth(short):
    assert [f.phase for f in short] == ["slide"] * 6 + ["drop"] + ["rest"] * 3 + ["far_drop"] + ["rest"] * 2
    for f in short:
        if f.event == "drop":
            assert 95 <= f.tip_step_px <= 160
        elif f.event == "far_drop":
            assert f.tip_step_px >= 220
        else:
            assert f.tip_step_px < 15  # smooth: a few pixels per frame
    # inextensible: the same tip-to-grasp length in every frame, and the tracked grasp is the clicked one
    lengths = [f.scene.truth["length_tip_to_grasp"] for f in short]
    np.testing.assert_allclose(lengths, lengths[0], rtol=1e-9)
    truths = tracked_grasp(short)
    np.testing.assert_allclose(truths[0]["point"], grasp_truth(short[0].scene.truth)["point"], atol=1e-5)
    assert len({tuple(np.round(t["left"], 3)) for t in truths}) > 1  # it moves with the thread
    # the image is the truth's: the left tip pixel is on the dark thread
    f = short[7]
    u, v = np.round(f.scene.truth["centreline_left"][5]).astype(int)
    assert f.scene.left[v, u].mean() < np.median(f.scene.left)


def test_a_lifted_thread_keeps_every_3d_step():
    rng = np.random.default_rng(0)
    ab = np.cumsum(np.c_[np.full(200, 1e-4), rng.normal(0, 2e-5, 200)], axis=0)
    h = np.full(200, 1e-4)
    steps = np.sqrt(np.sum(np.diff(ab, axis=0) ** 2, axis=1) + np.diff(h) ** 2)
    lifted = h + _lift_profile(200, 120, 4e-3)
    assert lifted.argmax() == 120 and lifted[0] == pytest.approx(1e-4)
    out = _keep_lengths(ab, lifted, steps, 120)
    np.testing.assert_allclose(np.sqrt(np.sum(np.diff(out, axis=0) ** 2, axis=1) + np.diff(lifted) ** 2), steps)
    np.testing.assert_allclose(out[120], ab[120])  # the held grasp stays where it is
    assert np.linalg.norm(out[0] - out[120]) < np.linalg.norm(ab[0] - ab[120])  # the footprint shortens
