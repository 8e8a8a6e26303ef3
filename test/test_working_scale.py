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

"""Working scale: thick threads are detected in reduced images, results mapped back (working_scale.py)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.pipeline.detect import detect
from suture_perception.params import load_params
from suture_perception.synth import enlarged_scene, grasp_truth
from suture_perception.pipeline.working_scale import (reduced_calibration, thread_width_estimate, to_original,
                                                      to_scaled, working_scale)


def test_pixel_maps_round_trip():
    s = np.array([0.5, 0.25])
    p = np.array([[0.0, 0.0], [-0.5, -0.5], [1535.25, 1023.0]])
    np.testing.assert_allclose(to_original(to_scaled(p, s), s), p, atol=1e-12)
    np.testing.assert_allclose(to_scaled([-0.5, -0.5], s), [-0.5, -0.5])  # the image corner stays the corner


def test_reduced_calibration_sees_the_same_rays(scene_cache):
    calib = scene_cache.get("tilted", 0).calib
    size = (768, 512)
    small = reduced_calibration(calib, size)
    assert reduced_calibration(calib, size) is small  # one object per calibration: V^C is built once
    s = np.array([768 / calib.left.size[0], 512 / calib.left.size[1]])
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-0.02, 0.02, (50, 2)), rng.uniform(0.15, 0.3, 50)])
    ul, ur = calib.project(X)
    sl, sr = small.project(X)
    np.testing.assert_allclose(sl, to_scaled(ul, s), atol=1e-9)
    np.testing.assert_allclose(sr, to_scaled(ur, s), atol=1e-9)
    X2, err = small.triangulate(sl, sr)
    np.testing.assert_allclose(X2, X, atol=1e-9)
    assert err.max() < 1e-6


@pytest.mark.parametrize("width", [3.0, 8.0, 20.0])
def test_width_estimate_of_a_dark_line(width):
    rng = np.random.default_rng(1)
    img = np.clip(rng.normal(170, 6, (600, 600)), 0, 255).astype(np.uint8)
    cv2.line(img, (40, 120), (560, 470), 40, thickness=int(width), lineType=cv2.LINE_AA)
    p = load_params()
    est = thread_width_estimate(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.array([300.0, 300.0]), p.binarize, p.ccic,
                                p.scale)
    assert 0.7 * width <= est <= 1.5 * width + 1.0


@pytest.mark.parametrize("width", [4.0, 16.0])
def test_width_estimate_ignores_loose_fibres(width):
    """Thin fibres (2 px) splaying from a thread's end add perimeter but little area: the estimate
    is the thread's body (working_scale._body_width), so a 16 px frayed thread is reduced and a
    4 px one with the same fibres is not."""
    rng = np.random.default_rng(2)
    img = np.clip(rng.normal(170, 6, (600, 600)), 0, 255).astype(np.uint8)
    cv2.line(img, (60, 420), (330, 300), 40, thickness=int(width), lineType=cv2.LINE_AA)
    for angle in np.linspace(-1.2, 1.2, 9):  # a brush of fibres 40-110 px long from the end at (330, 300)
        d = np.array([np.cos(angle - 0.42), np.sin(angle - 0.42)])
        end = np.array([330.0, 300.0]) + rng.uniform(40, 110) * d
        cv2.line(img, (330, 300), tuple(int(v) for v in end), 60, thickness=2, lineType=cv2.LINE_AA)
    params = load_params()
    bgr = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    configs = params.binarize, params.ccic, params.scale
    est = thread_width_estimate(bgr, np.array([320.0, 290.0]), *configs)
    assert 0.7 * width <= est <= 1.5 * width + 1.0
    assert (working_scale(bgr, np.array([320.0, 290.0]), *configs) > 1) == (width > params.scale.max_width_px)


def test_thin_threads_keep_the_original_images(scene_cache):
    params = load_params()
    for scenario in ("1x", "2x", "noisy_2x"):
        scene = scene_cache.get(scenario, 0)
        assert working_scale(scene.left, np.asarray(scene.truth["clicks"]["tip"]), params.binarize, params.ccic,
                             params.scale) == 1
    scene = scene_cache.get("2x", 0)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert res.working_scale == 1 and res.to_json()["working_scale"] == 1


def test_a_thick_thread_is_found_at_a_reduced_scale(scene_cache):
    """2x scene seen with 2.5 times the resolution: a 10-20 px thread, too wide for the closing of
    ``binarize`` at full size. Detected on copies reduced by 2-3, reported in original pixels."""
    big = enlarged_scene(scene_cache.get("2x", 1), 2.5)
    left, right, calib, tr = big.left, big.right, big.calib, big.truth
    tip, grasp = tr["clicks"]["tip"], tr["clicks"]["grasp"]
    params = load_params()
    res = detect(left, tip, grasp, params, right=right, calib=calib)
    assert res.working_scale >= 2
    assert np.linalg.norm(res.left.tip - tr["tip_left"]) < 8.0
    assert np.linalg.norm(res.tip_right - tr["tip_right"]) < 8.0
    g = grasp_truth(tr)
    assert np.linalg.norm(res.grasp_right - g["right"]) < 15.0
    assert abs(res.length - g["length"]) / g["length"] < 0.05
    assert res.left.thread_width > 10.0  # in original pixels
    _, err = calib.triangulate(res.left.keypoints, res.keypoints_right)  # the pairs are original pixels
    assert np.nanmedian(err) < 2.0
    # the same pair with the working scale off: the hollow mask of the full-size images fails or misleads
    off = params.replace(scale__max_width_px=1e4)
    try:
        full = detect(left, tip, grasp, off, right=right, calib=calib)
        assert abs(full.length - g["length"]) / g["length"] > abs(res.length - g["length"]) / g["length"]
    except Exception as exc:  # noqa: BLE001 - any detection failure shows the point
        assert "thread" in str(exc) or "grasp" in str(exc)


def test_body_width_reaches_the_tip_finder_in_working_pixels():
    """``detect`` hands the working scale's body width (original px) to the fibre test in the pixels
    of the reduced images; a width given in ``ccic.body_width_px`` wins; a thread with no body
    estimate at full resolution keeps the parameters as they are."""
    from suture_perception.pipeline.detect import _with_body_width
    from suture_perception.pipeline.working_scale import ScaleEstimate

    params = load_params()
    assert _with_body_width(params, ScaleEstimate(2, 16.0)).ccic.body_width_px == 8.0
    given = params.replace(ccic__body_width_px=20.0)
    assert _with_body_width(given, ScaleEstimate(2, 16.0)).ccic.body_width_px == 10.0
    assert _with_body_width(params, ScaleEstimate(1, 0.0)) is params


def _lint_box(thread_width: float, blob: float = 0.0):
    """A thread of ``thread_width`` px ending at (300, 330), 60 px below the click at (300, 270), under long
    thin lint (3 px) crossing the click's box, whose dark area exceeds the thread's inside the box; with
    ``blob`` a round dark speck of that diameter beside the click instead of the thread."""
    rng = np.random.default_rng(3)
    img = np.clip(rng.normal(170, 6, (600, 600)), 0, 255).astype(np.uint8)
    for x0, x1 in ((150, 420), (230, 520), (120, 330)):  # lint across the box
        cv2.line(img, (x0, 120), (x1, 560), 60, thickness=3, lineType=cv2.LINE_AA)
    if blob > 0.0:
        cv2.circle(img, (330, 300), int(blob / 2), 40, thickness=-1, lineType=cv2.LINE_AA)
    else:
        cv2.line(img, (300, 330), (300, 590), 40, thickness=int(thread_width), lineType=cv2.LINE_AA)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.array([300.0, 270.0])


def test_thick_thread_beside_lint_is_reduced():
    """Lint holding most of the dark area near the tip click does not hide a thick thread's body: a piece
    several of its widths long speaks for it (``scale.body_min_widths``), the images are reduced."""
    params = load_params()
    bgr, click = _lint_box(16.0)
    configs = params.binarize, params.ccic, params.scale
    assert working_scale(bgr, click, *configs) > 1
    off = params.replace(scale__body_min_widths=0.0)
    assert working_scale(bgr, click, off.binarize, off.ccic, off.scale) == 1  # the area share alone misses it


def test_round_speck_beside_lint_does_not_speak_for_a_thread():
    """A round dark speck wider than the limit is about one of its widths long: no reduction."""
    params = load_params()
    bgr, click = _lint_box(0.0, blob=22.0)
    assert working_scale(bgr, click, params.binarize, params.ccic, params.scale) == 1
