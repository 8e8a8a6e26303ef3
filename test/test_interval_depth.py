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

"""Depth measured between sparse key points at many pixels of disparity (``stereo.interval_depth``): a dip of the
thread inside the long last key point interval is found in the right image; a thread without one, or one along
the epipolar lines (where the right image cannot tell the depth), keeps the key points' curve."""
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from suture_perception.left.darkness import ImageDarkness
from suture_perception.params import load_params
from suture_perception.stereo.depth_fit import DarknessBox
from suture_perception.stereo.interval_depth import refine_between
from suture_perception.stereo.reconstruction import reconstruct

from test_calibration import make_rig

PARAMS = load_params().replace(binarize__channel="g")
THRESHOLD = 0.5
WIDTH = 4.0


def _thread(direction: np.ndarray, dip_m: float, at_m: float) -> np.ndarray:
    """A straight 24 mm thread at 0.2 m along ``direction`` (x, y) with a smooth dip ``dip_m`` towards the
    camera ``at_m`` from its start (dense 3D samples)."""
    s = np.linspace(0.0, 0.024, 2401)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    z = 0.2 - dip_m * np.exp(-0.5 * ((s - at_m) / 0.0007) ** 2)
    return np.column_stack([-0.012 * d[0] + s * d[0], -0.012 * d[1] + s * d[1], z])


def _image(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    img = np.full((size[1], size[0], 3), 200, np.uint8)
    pts = np.round(uv * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], False, (40, 40, 40), int(WIDTH), cv2.LINE_AA, shift=4)
    return img


def _darkness(image: np.ndarray) -> DarknessBox:
    h, w = image.shape[:2]
    return DarknessBox(ImageDarkness(image, PARAMS.binarize).ratio((0, 0, w, h)), 0, 0, THRESHOLD)


def _key_indices(ul: np.ndarray, spacing_px: float) -> np.ndarray:
    """Dense sample indices of key points every ``spacing_px`` of left arc, the last interval two spacings."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    at = np.arange(0.0, arc[-1] - 2.0 * spacing_px, spacing_px)
    return np.append(np.searchsorted(arc, at), len(ul) - 1)


def _refined(direction, dip_m: float):
    """The key points' reconstruction and the refined one, with the true length; the dip in the middle of the
    last key point interval."""
    rig = make_rig()
    flat = rig.project(_thread(direction, 0.0, 0.0))[0]
    k = _key_indices(flat, 24.0)
    X = _thread(direction, dip_m, 0.024 * 0.5 * (k[-2] + k[-1]) / (len(flat) - 1))
    ul, ur = rig.project(X)
    true_length = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())
    rec0 = reconstruct(rig, ul[k], ur[k], PARAMS.reconstruction)
    left = SimpleNamespace(band=_darkness(_image(ul, rig.left.size)), thread_width=WIDTH)
    right_image = _image(ur, rig.right.size)
    thread = SimpleNamespace(band=_darkness(right_image), width=WIDTH)
    assert rig.focal_baseline / 0.2 > PARAMS.reconstruction.depth_fit_max_disparity_px  # the fit does not run
    rec = refine_between(rig, rec0, ul[k], ur[k], left, thread, PARAMS.reconstruction, PARAMS.ipdic)
    return rec0, rec, true_length


def test_dip_inside_the_last_key_point_interval_is_measured():
    """The thread crosses the epipolar lines (vertical, the baseline horizontal); its 2 mm dip lies inside the
    last interval (two spacings long): the key points' curve takes the chord and comes out short, the
    measured sample between them restores most of the length."""
    rec0, rec, true_length = _refined((0.0, 1.0), 0.002)
    before = abs(rec0.length - true_length) / true_length
    after = abs(rec.length - true_length) / true_length
    assert rec0.length < true_length and before > 0.03
    assert after < 0.5 * before
    assert len(rec.keypoints_3d) == len(rec0.keypoints_3d)  # the key points' 3D points (paired with the left ones)


@pytest.mark.parametrize("direction, dip_m", [((0.0, 1.0), 0.0), ((1.0, 0.02), 0.003)])
def test_nothing_to_measure_keeps_the_key_points_curve(direction, dip_m):
    """Without a dip the samples agree with the key points' curve (no node added); along the epipolar lines
    (horizontal) a depth change moves the right image along the thread, the sample measures nothing and the
    key points' curve stands, however wrong (the right image cannot tell)."""
    rec0, rec, _ = _refined(direction, dip_m)
    assert rec is rec0
