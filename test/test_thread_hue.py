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

"""A green thread with a shadow of the surface's hue beside it, darker in the grey channel than the thread
(``stereo.thread_hue``): on the grey darkness the profile centre follows the shadow, on the hue-gated one it
stays on the thread, and the left grasp moves by what the gate changes; a thread of the surface's hue
(nothing tells it from a shadow) and a grey image keep the grey darkness."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from suture_perception.left.darkness import ImageDarkness
from suture_perception.left.grasp import profile_centres
from suture_perception.params import load_params
from suture_perception.left.binarize import Band
from suture_perception.stereo.thread_hue import HueDarkness, hued_thread, recentred_grasp, thread_hue

_ROW, _WIDTH = 60.0, 4.0  # the thread runs along x at y = 60, 4 px wide; the shadow below it


@dataclass
class _Thread:  # the part of a ``right_tip.RightThread`` the gate changes
    band: Band


@pytest.fixture(scope="module")
def params():
    return load_params(None)


def _scene(thread_bgr, shadow_factor: float = 0.45, noise: float = 2.0) -> np.ndarray:
    """A bluish surface, a band of its colour darkened by ``shadow_factor`` from 1 to 6 px below the thread's
    centre (touching it) and a thread of colour ``thread_bgr``, anti-aliased (8x supersampled)."""
    s = 8
    h, w = 120, 160
    y = (np.arange(h * s) + 0.5) / s - 0.5
    surface = np.array([150.0, 110.0, 70.0])
    img = np.tile(surface, (h * s, 1))
    shadow = (y >= _ROW + 1.0) & (y < _ROW + 6.0)
    img[shadow] *= shadow_factor
    on = np.abs(y - _ROW) <= _WIDTH / 2
    img[on] = np.asarray(thread_bgr, float)
    rows = img.reshape(h, s, 3).mean(axis=1)
    out = np.repeat(rows[:, None, :], w, axis=1)
    out += np.random.default_rng(0).normal(0.0, noise, out.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def _keypoints() -> np.ndarray:
    return np.column_stack([np.linspace(20.0, 140.0, 9), np.full(9, _ROW)])


def _band(img: np.ndarray, params) -> Band:
    """The whole image as a ``binarize.Band`` (its darkness, threshold 0.3)."""
    h, w = img.shape[:2]
    return Band(np.ones((2 * h, 2 * w), np.uint8), ImageDarkness(img, params.binarize).ratio((0, 0, w, h)), 0, 0, 2,
                0.3)


def _centre_rows(dark: ImageDarkness, threshold: float) -> np.ndarray:
    """The profile centres' rows at the key points (the normal pointing along +y)."""
    box = (0, 0, dark.image.shape[1], dark.image.shape[0])
    kp = _keypoints()
    normals = np.tile([0.0, 1.0], (len(kp), 1))
    return profile_centres(kp, normals, dark.ratio(box), np.zeros(2), _WIDTH, threshold)[:, 1]


def test_gated_profile_stays_on_a_green_thread(params):
    img = _scene([40, 95, 35])  # green: its max channel (95) brighter than the shadow's (68)
    hue = thread_hue(img, _keypoints(), _WIDTH, params.ipdic)
    assert hue is not None
    thr = 0.3
    grey = _centre_rows(ImageDarkness(img, params.binarize), thr) - _ROW
    gated = _centre_rows(HueDarkness(img, params.binarize, hue), thr) - _ROW
    assert np.median(grey) > 0.8          # the grey centre is pulled towards the shadow
    assert abs(np.median(gated)) < 0.35   # the colour keeps it on the thread


def test_no_gate_for_a_thread_much_darker_than_the_surface(params):
    img = _scene([15, 40, 12])  # green but dark: every shadow here is lighter than it in grey
    assert thread_hue(img, _keypoints(), _WIDTH, params.ipdic) is None
    low = params.replace(ipdic__hue_grey_share=0.0)
    assert thread_hue(img, _keypoints(), _WIDTH, low.ipdic) is not None


def test_hued_thread_gates_the_band_only(params):
    img = _scene([40, 95, 35])
    hue, band = thread_hue(img, _keypoints(), _WIDTH, params.ipdic), _band(img, params)
    thread = _Thread(band)
    gated = hued_thread(thread, img, hue).band
    assert gated.darkness[int(_ROW) + 4, 80] < 0.2 * band.darkness[int(_ROW) + 4, 80]  # the shadow's
    assert gated.darkness[int(_ROW), 80] > 0.8 * band.darkness[int(_ROW), 80]          # the thread's
    assert hued_thread(thread, img, None) is thread


def test_left_grasp_moves_by_what_the_gate_changes(params):
    img = _scene([40, 95, 35])
    hue, band = thread_hue(img, _keypoints(), _WIDTH, params.ipdic), _band(img, params)
    kp = _keypoints()
    for _ in range(3):  # a grey centring: beside the thread, towards the shadow
        kp[-1:] = profile_centres(kp[-1:], np.array([[0.0, 1.0]]), band.darkness, np.zeros(2), _WIDTH, 0.3)
    assert kp[-1, 1] > _ROW + 0.8
    moved = recentred_grasp(kp, band, img, hue, _WIDTH)
    assert moved[1] < kp[-1, 1] - 0.4 and abs(moved[1] - _ROW) < 0.6  # back towards the thread
    plain = _scene([40, 95, 35], shadow_factor=1.0)  # no shadow: the gate changes nothing
    hue_plain = thread_hue(plain, _keypoints(), _WIDTH, params.ipdic)
    assert np.linalg.norm(recentred_grasp(_keypoints(), _band(plain, params), plain, hue_plain, _WIDTH)
                          - _keypoints()[-1]) < 0.2


def test_no_gate_without_a_colour(params):
    dark = _scene([30, 22, 14])  # the surface's own hue, darker: nothing tells it from a shadow
    assert thread_hue(dark, _keypoints(), _WIDTH, params.ipdic) is None
    grey = cv2.cvtColor(_scene([40, 95, 35]), cv2.COLOR_BGR2GRAY)
    assert thread_hue(grey, _keypoints(), _WIDTH, params.ipdic) is None
    off = params.replace(ipdic__hue_min_separation=0.0)
    assert thread_hue(_scene([40, 95, 35]), _keypoints(), _WIDTH, off.ipdic) is None


def test_no_gate_for_a_grey_thread_under_a_veil(params):
    """Haze adds a light veil: a dark grey thread comes out light and tinted by it, distinct from the surface's
    colour though its own is grey; the thread's saturation keeps the gate off."""
    veil = np.array([120.0, 120.0, 135.0])
    img = np.clip(0.5 * _scene([20, 20, 20]).astype(float) + veil * 0.6, 0, 255).astype(np.uint8)
    low = params.replace(ipdic__hue_thread_saturation=0.0)
    assert thread_hue(img, _keypoints(), _WIDTH, low.ipdic) is not None  # the veil's colour alone passes
    assert thread_hue(img, _keypoints(), _WIDTH, params.ipdic) is None
    assert thread_hue(_scene([40, 95, 35]), _keypoints(), _WIDTH, params.ipdic) is not None  # a dyed thread
