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

"""The self-check of a stereo result (``suture_perception.stereo.verify``): right results pass, constructed
wrong matches are rejected, and the CLI reports a rejection with the detection kept for inspection."""
from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from suture_perception.tools import cli
from suture_perception.pipeline.detect import detect
from suture_perception.tools.overlay import stereo_overlay
from suture_perception.params import load_params
from suture_perception.synth import grasp_truth
from suture_perception.stereo.verify import CHECKS, check_levels, judge
from wrong_match import cut_right, shifted_past_glint

IMAGE_EVIDENCE = {"right_on_thread", "right_distance", "grasp_end", "grasp_patch", "gap_measured"}


@pytest.fixture(scope="module")
def params():
    return load_params()


def _detect(scene, params, right=None):
    tr = scene.truth
    return detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params,
                  right=scene.right if right is None else right, calib=scene.calib)


def _grasp_error_mm(res, scene) -> float:
    return float(np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(scene.truth)["point"]))) * 1e3


@pytest.mark.parametrize("scenario,seed", [("1x", 1), ("tilted", 0), ("cloth_25", 1)])
def test_right_results_pass(scene_cache, params, scenario, seed):
    scene = scene_cache.get(scenario, seed)
    res = _detect(scene, params)
    assert _grasp_error_mm(res, scene) < 1.0  # a right result (the premise)
    v = res.verdict
    assert not v.failed, v.reason()
    assert v.confidence >= params.verify.min_confidence
    doc = res.to_json()
    assert doc["ok"] is True and set(doc["checks"]) == set(CHECKS)
    assert doc["confidence"] == pytest.approx(v.confidence, abs=1e-4)


def test_thread_shifted_along_the_epipolar_line_past_a_glint_is_rejected(scene_cache, params):
    scene = scene_cache.get("1x", 1)
    res = _detect(scene, params, shifted_past_glint(scene))
    v = res.verdict
    assert v.failed and set(v.failed) & IMAGE_EVIDENCE, v.to_json()
    doc = res.to_json()
    assert doc["ok"] is False and doc["error"].startswith("low confidence")
    assert all(name in doc["error"] for name in v.failed)
    assert doc["keypoints_right"] and doc["grasp_pose"]  # the detection stays for inspection
    overlay = stereo_overlay(scene.left, scene.right, res)
    right_half = overlay[:, scene.left.shape[1]:]
    assert np.any(np.all(right_half == (0, 0, 255), axis=2))  # off-thread evidence drawn in red


def test_cut_right_thread_never_gives_a_silent_wrong_grasp(scene_cache, params):
    """Also without the depth fit of an unmeasured grasp (``reconstruction.depth_fit_grasp_min_sine`` 0), which
    measures the grasp the cut leaves unmatched: there the match goes wrong, and the self-check refuses it."""
    wrong = 0
    for scenario, seed in (("cloth_25", 3), ("tissue_40", 1), ("1x", 0)):
        scene = scene_cache.get(scenario, seed)
        for cfg in (params, params.replace(reconstruction__depth_fit_grasp_min_sine=0.0)):
            try:
                res = _detect(scene, cfg, cut_right(scene))
            except Exception as exc:  # noqa: BLE001 - no result is no silent wrong grasp either
                assert "not" in str(exc) or "behind" in str(exc)
                continue
            if _grasp_error_mm(res, scene) > 2.0:
                wrong += 1
                assert res.verdict.failed, (scenario, seed, res.verdict.to_json())
    assert wrong >= 1  # the cut does make the match go wrong somewhere (else the test tests nothing)


def test_judge_scores_and_failed_checks(params):
    cfg = params.verify
    sure = {name: check_levels(cfg)[name][1] for name in CHECKS}
    v = judge(sure, cfg)
    assert v.confidence == 1.0 and v.failed == []
    one_bad = dict(sure, grasp_patch=check_levels(cfg)["grasp_patch"][0])
    v = judge(one_bad, cfg)
    assert v.confidence == 0.0 and v.failed == ["grasp_patch"]
    fail, ok = check_levels(cfg)["right_on_thread"]
    half = judge(dict(sure, right_on_thread=0.5 * (fail + ok)), replace(cfg, min_confidence=0.6))
    assert half.confidence == pytest.approx(0.5) and half.failed == ["right_on_thread"]
    assert judge(dict(sure, right_on_thread=0.5 * (fail + ok)), replace(cfg, min_confidence=0.4)).ok
    # weak evidence compounds: each of two checks at 0.8 passes alone, both together (0.64) do not
    cfg7 = replace(cfg, min_confidence=0.7)
    weak = dict(sure, right_on_thread=fail + 0.8 * (ok - fail))
    assert judge(weak, cfg7).ok and judge(weak, cfg7).confidence == pytest.approx(0.8)
    lo, hi = check_levels(cfg)["grasp_patch"]
    both = judge(dict(weak, grasp_patch=lo + 0.8 * (hi - lo)), cfg7)
    assert both.confidence == pytest.approx(0.64) and both.failed == ["right_on_thread", "grasp_patch"]


def test_cli_low_confidence_exits_1_with_the_detection(scene_cache, tmp_path, capsys):
    scene = scene_cache.get("1x", 1)
    scene.save(tmp_path)
    cv2.imwrite(str(tmp_path / "right.png"), shifted_past_glint(scene))
    tip, grasp = scene.truth["clicks"]["tip"], scene.truth["clicks"]["grasp"]
    out = tmp_path / "ov.png"
    rc = cli.main(["detect", "--left", str(tmp_path / "left.png"), "--right", str(tmp_path / "right.png"),
                   "--left-info", str(tmp_path / "left.yaml"), "--right-info", str(tmp_path / "right.yaml"),
                   "--tip", f"{tip[0]},{tip[1]}", "--grasp", f"{grasp[0]},{grasp[1]}", "--overlay", str(out)])
    captured = capsys.readouterr()
    assert rc == 1
    doc = json.loads(captured.out)
    assert doc["ok"] is False and doc["error"].startswith("low confidence")
    assert 0.0 <= doc["confidence"] < load_params().verify.min_confidence
    assert any(not c["passed"] for c in doc["checks"].values())
    assert doc["grasp_pose"] and doc["points"]
    assert cv2.imread(str(out)) is not None
    assert len(captured.err.strip().splitlines()) == 1


def test_status_document_of_a_published_and_of_a_failed_result(scene_cache, params):
    from suture_perception.stereo.verify import status_document

    scene = scene_cache.get("1x", 1)
    res = _detect(scene, params)
    doc = status_document(1_500_000_000_250, "left", res)
    assert doc["stamp"] == {"sec": 1500, "nanosec": 250} and doc["ok"] is True and doc["failed_checks"] == []
    assert doc["grasp"]["position"] == res.grasp_pose.position.tolist() and doc["length"] == res.length
    # how much longer it may be where the depth is unmeasured (``length_range``), also in the CLI's JSON
    assert doc["length_uncertainty"] == round(res.length_range.uncertainty_m, 6) >= 0.0
    assert res.to_json()["length_uncertainty_m"] == doc["length_uncertainty"]
    failed = status_document(1, "left", None, "no thread tip in the RoI of the tip click")
    assert failed["ok"] is False and failed["grasp"] is None and failed["confidence"] is None
    json.dumps(doc), json.dumps(failed)


def test_left_samples_in_a_short_gap_of_the_thread_are_not_counted_off_it():
    from suture_perception.stereo.verify_image import bridged

    uv = np.column_stack([np.arange(40.0), np.zeros(40)])  # 1 px apart
    unseen = np.zeros(40, bool)
    unseen[5:9] = True      # 3 px with no thread within reach, or a glint: bridged by the detection
    unseen[15:35] = True    # 19 px: longer than allowed
    gap = bridged(unseen, uv, 6.0)
    assert gap[5:9].all() and not gap[15:35].any() and gap.sum() == 4


def test_a_result_farther_from_its_clicks_than_a_click_error_is_refused(scene_cache, params):
    """A click on no thread finds the nearest dark curve (CCIC's RoI is wider than a click error): the
    same right result checked against a tip or grasp click farther off than ``verify.click_error_px``
    fails ``click_distance``; with the clicks it was found with it passes."""
    from suture_perception.stereo.verify import verify

    scene = scene_cache.get("1x", 1)
    tr = scene.truth
    res = _detect(scene, params)
    assert not res.verdict.failed, res.verdict.reason()  # a right result (the premise)
    err = params.verify.click_error_px
    tip, grasp = np.asarray(res.left.tip), np.asarray(res.left.grasp)
    away = (tip - grasp) / np.linalg.norm(tip - grasp)
    args = (scene.left, scene.right, scene.calib, params)
    at_clicks = verify(res, *args, tr["clicks"]["grasp"], tr["clicks"]["tip"])
    assert at_clicks.ok, at_clicks.reason()
    nearest = max(np.linalg.norm(np.subtract(tr["clicks"]["tip"], tip)),
                  np.linalg.norm(np.subtract(tr["clicks"]["grasp"], grasp)))
    assert at_clicks.checks["click_distance"].value == pytest.approx(nearest / err)
    far_tip = verify(res, *args, tr["clicks"]["grasp"], tip + 1.5 * err * away)
    assert far_tip.failed == ["click_distance"], far_tip.to_json()
    normal = np.array([-away[1], away[0]])
    far_grasp = verify(res, *args, grasp + 1.5 * err * normal, tr["clicks"]["tip"])
    assert "click_distance" in far_grasp.failed, far_grasp.to_json()


def test_tracking_predictions_are_not_held_to_the_click_error(scene_cache, params):
    """With a prior (tracking) the clicks are predictions, not the operator's: ``click_distance`` passes."""
    scene = scene_cache.get("1x", 1)
    tr = scene.truth
    first = _detect(scene, params)
    assert first.verdict.checks["click_distance"].value > 0.0  # the operator's clicks are 20-70 px off
    tracked = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                     calib=scene.calib, prior=first)
    assert tracked.verdict.checks["click_distance"].value == 0.0


def _patch_pair(vertical: bool, seed: int = 3):
    """A rectified rig (f 800 px, 20 mm baseline) and a left/right pair of one straight dark thread
    (Gaussian profile, sigma 2.5 px) 80 mm deep through the left pixel (420, 240): 200 px of disparity,
    0.4 mm of depth per pixel. ``vertical``: across the epipolar lines (rows), else along one."""
    from suture_perception.geometry.calibration import StereoCalibration

    K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    rig = StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3), np.array([-0.02, 0.0, 0.0]),
                                            (640, 480))
    yy, xx = np.mgrid[0:480, 0:640].astype(float)
    rng = np.random.default_rng(seed)

    def image(centre_x):
        off = xx - centre_x if vertical else yy - 240.0
        grey = 180.0 - 100.0 * np.exp(-0.5 * (off / 2.5) ** 2) + rng.normal(0.0, 2.0, xx.shape)
        return np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2)

    return rig, image(420.0), image(220.0)


def test_grasp_patch_judges_the_depth_by_the_breadth_of_the_match(params):
    """A grasp whose thread runs along its epipolar line matches equally well at every disparity: refused
    (grasp_patch_span) though its depth is right; across the lines the match is narrow: a grasp a pixel
    of disparity (0.4 mm) off the discrete peak passes, one 3 mm off is refused (grasp_patch).
    grasp_patch_span is off by default (docs/verification.md): here on, at 4 and 2 tolerances, with
    verify.patch_noise 0.003 (its default is 0: the peak alone)."""
    from suture_perception.stereo.verify_grasp import grasp_patch_interval

    cfg = replace(params.verify, patch_noise=0.003, grasp_patch_span_fail=4.0, grasp_patch_span_pass=2.0)
    fb = 800.0 * 0.02
    grasp, width = np.array([420.0, 240.0]), 6.0

    def failed(vertical, disparity):
        rig, left, right = _patch_pair(vertical)
        near, span = grasp_patch_interval(left, right, rig, grasp, fb / disparity, width, cfg.grasp_tolerance_m,
                                          params.binarize, cfg)
        sure = {n: check_levels(cfg)[n][1] for n in CHECKS}
        return judge(dict(sure, grasp_patch=near, grasp_patch_span=span), cfg).failed

    assert failed(False, 200.0) == ["grasp_patch_span"]  # right depth, but the images cannot fix it
    assert failed(True, 201.0) == []  # the discrete peak a pixel from the result's disparity
    assert failed(True, 200.0) == []
    assert "grasp_patch" in failed(True, fb / (0.08 + 0.003))  # 3 mm deeper than the thread


def _shadow_pair(seed: int = 5):
    """The rig of ``_patch_pair`` and a pair of one vertical thread at 200 px of disparity (left x 420) lifted
    above textured tissue at 196 px (random vertical stripes) on which it casts a shadow darker than itself
    12 px beside it: around the grasp the patch holds more of the tissue's disparity than of the thread's."""
    rig, _, _ = _patch_pair(True)
    yy, xx = np.mgrid[0:480, 0:640].astype(float)
    rng = np.random.default_rng(seed)
    stripes = [(rng.uniform(300, 560), rng.uniform(2, 5), rng.uniform(10, 40)) for _ in range(40)]

    def image(thread_x, tissue_shift):
        grey = 180.0 - 150.0 * np.exp(-0.5 * ((xx - 432.0 + tissue_shift) / 3.0) ** 2)  # the shadow
        for x, sigma, depth in stripes:
            grey -= depth * np.exp(-0.5 * ((xx - x + tissue_shift) / sigma) ** 2)
        grey -= 100.0 * np.exp(-0.5 * ((xx - thread_x) / 2.5) ** 2) - rng.normal(0.0, 2.0, xx.shape)
        return np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2)

    return rig, image(420.0, 0.0), image(220.0, 196.0)


def test_grasp_patch_follows_the_thread_not_its_shadow(params):
    """A lifted thread over textured tissue at 4 px less disparity, with its shadow there: correlated over the
    whole patch (verify.patch_margin_widths 50: every pixel) the match follows the tissue and refuses the
    thread's true depth; over the thread's own pixels (the default) it passes the true depth and refuses
    the tissue's."""
    from suture_perception.stereo.verify_grasp import grasp_patch_interval

    rig, left, right = _shadow_pair()
    fb, grasp, width = 800.0 * 0.02, np.array([420.0, 240.0]), 6.0
    fail, ok = check_levels(params.verify)["grasp_patch"]
    refused = fail + params.verify.min_confidence * (ok - fail)  # above it the check alone refuses

    def near(cfg, disparity):
        return grasp_patch_interval(left, right, rig, grasp, fb / disparity, width, cfg.grasp_tolerance_m,
                                    params.binarize, cfg)[0]

    whole = replace(params.verify, patch_margin_widths=50.0)
    assert near(whole, 196.0) < near(whole, 200.0)
    assert near(whole, 200.0) > refused
    assert near(params.verify, 200.0) <= ok
    assert near(params.verify, 196.0) > refused


def test_grasp_patch_counts_in_a_width_the_epipolar_slip_or_the_disparity_of_the_tolerance(params):
    """``patch_unit``: a thread width of disparity where a width spans more depth than
    ``verify.patch_depth_tolerances`` grasp tolerances, else the disparity of those tolerances (f B dZ / Z^2);
    where the thread runs so near its epipolar line that ``verify.patch_across_px`` across it slides the match
    along the line by more than both, that slide."""
    from suture_perception.stereo.verify_grasp import patch_unit

    cfg = replace(params.verify, patch_depth_tolerances=1.25, patch_across_px=0.2)
    fb, width = 16.0, 6.0  # 800 px, 2 cm baseline
    assert patch_unit(fb, 0.3, width, 0.002, cfg) == width  # 0.56 px of disparity per tolerance: far below a width
    assert patch_unit(fb, 0.05, width, 0.002, cfg) == pytest.approx(fb * 1.25 * 0.002 / 0.05 ** 2)  # 16 px
    assert patch_unit(fb, 0.05, width, 0.002, replace(cfg, patch_depth_tolerances=0.0)) == width
    assert patch_unit(fb, 0.3, width, 0.002, cfg, sine=0.1) == width  # 6 deg: a 2 px slide, within a width
    assert patch_unit(fb, 0.3, width, 0.002, cfg, sine=0.02) == pytest.approx(10.0)  # 1 deg: a 10 px slide
    assert patch_unit(fb, 0.3, width, 0.002, replace(cfg, patch_across_px=0.0), sine=0.02) == width


def test_grasp_patch_refuses_a_disparity_offset_by_the_depth_it_makes(params):
    """The same grasp 4 px of disparity off a sharp match (a thread across the epipolar lines): refused where
    a tolerance of depth spans fewer pixels than a thread width (1 mm: 2.5 px on this rig at 8 cm), passed where
    that offset is a small share of the tolerance (8 mm: 20 px); at the match's own disparity both pass."""
    from suture_perception.stereo.verify_grasp import grasp_patch_interval

    rig, left, right = _patch_pair(True)
    fb, grasp, width = 800.0 * 0.02, np.array([420.0, 240.0]), 6.0
    fail, ok = check_levels(params.verify)["grasp_patch"]
    refused = fail + params.verify.min_confidence * (ok - fail)

    def near(disparity, tolerance):
        return grasp_patch_interval(left, right, rig, grasp, fb / disparity, width, tolerance, params.binarize,
                                    params.verify)[0]

    assert near(204.0, 0.001) > refused
    assert near(204.0, 0.008) <= ok
    assert near(200.0, 0.001) <= ok and near(200.0, 0.008) <= ok


def test_grasp_patch_searched_wide_where_the_centres_leave_the_grasp_unmeasured(params):
    """The thread of ``_patch_pair`` (across the lines) and, 10 px of disparity nearer the camera, a paler and
    wider dark stripe beside it in the right image: a grasp put on the stripe's disparity finds its own local
    peak within the search around it and passes; searched out to the cap (``wide``: ``verify`` does so where
    the thread's centres gave ``grasp_resolution`` no measurement, glints 9 haze0.4 5.4 mm off) the thread's
    better match 10 px away refuses it. At the thread's own disparity both pass."""
    from suture_perception.stereo.verify_grasp import grasp_patch_interval

    rig, left, _ = _patch_pair(True)
    yy, xx = np.mgrid[0:480, 0:640].astype(float)
    grey = (180.0 - 100.0 * np.exp(-0.5 * ((xx - 220.0) / 2.5) ** 2) - 60.0 * np.exp(-0.5 * ((xx - 230.0) / 4.0) ** 2)
            + np.random.default_rng(3).normal(0.0, 2.0, xx.shape))
    right = np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2)
    fb, grasp = 800.0 * 0.02, np.array([420.0, 240.0])
    fail, ok = check_levels(params.verify)["grasp_patch"]

    def near(disparity, wide):
        return grasp_patch_interval(left, right, rig, grasp, fb / disparity, 6.0, 0.001, params.binarize,
                                    params.verify, wide=wide)[0]

    assert near(190.0, False) <= ok
    assert near(190.0, True) > fail
    assert near(200.0, False) <= ok and near(200.0, True) <= ok


def _hairpin(scale: float) -> np.ndarray:
    """A 3D thread 20 mm long at 100 mm depth (times ``scale``: the unit), folded back at 12 mm tighter than
    a 0.3 mm thread can fold (a wrong depth, not a bend)."""
    s = np.linspace(0.0, 20e-3, 401)
    x = np.where(s < 12e-3, s, 24e-3 - s)
    y = np.where(s < 12e-3, 0.0, 0.1e-3)  # back along itself, 0.1 mm aside
    return scale * np.column_stack([x, y, np.full_like(s, 0.1)])


def test_bend_check_finds_a_fold_in_any_unit_of_length(params):
    from types import SimpleNamespace

    from suture_perception.stereo.verify_grasp import max_bend_deg, thread_diameter

    calib = SimpleNamespace(left=SimpleNamespace(K=np.array([[1000.0, 0, 320], [0, 1000.0, 240], [0, 0, 1]])))
    widths = params.verify.bend_arc_widths
    bends = []
    for scale in (1.0, 1000.0):  # metres, millimetres
        points = _hairpin(scale)
        arc = widths * thread_diameter(calib, points, 3.0)  # 3 px at 100 mm: a 0.3 mm thread
        assert arc == pytest.approx(widths * 0.3e-3 * scale)
        bends.append(max_bend_deg(points, arc))
        straight = points.copy()
        straight[:, :2] = scale * np.column_stack([np.linspace(0, 20e-3, 401), np.zeros(401)])
        assert max_bend_deg(straight, arc) < 1.0
    assert bends[0] == pytest.approx(bends[1], abs=1e-6)
    assert bends[0] > params.verify.bend_fail
