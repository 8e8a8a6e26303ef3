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
from suture_perception.stereo.verify import CHECKS, VerifyConfig, judge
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
    wrong = 0
    for scenario, seed in (("cloth_25", 3), ("tissue_40", 1), ("1x", 0)):
        scene = scene_cache.get(scenario, seed)
        try:
            res = _detect(scene, params, cut_right(scene))
        except Exception as exc:  # noqa: BLE001 - no result is no silent wrong grasp either
            assert "not" in str(exc) or "behind" in str(exc)
            continue
        if _grasp_error_mm(res, scene) > 2.0:
            wrong += 1
            assert res.verdict.failed, (scenario, seed, res.verdict.to_json())
    assert wrong >= 1  # the cut does make the match go wrong somewhere (else the test tests nothing)


def test_judge_scores_and_failed_checks(params):
    cfg = VerifyConfig.from_params(params)
    sure = {name: cfg.levels[name][1] for name in CHECKS}
    v = judge(sure, cfg)
    assert v.confidence == 1.0 and v.failed == []
    one_bad = dict(sure, grasp_patch=cfg.levels["grasp_patch"][0])
    v = judge(one_bad, cfg)
    assert v.confidence == 0.0 and v.failed == ["grasp_patch"]
    fail, ok = cfg.levels["right_on_thread"]
    half = judge(dict(sure, right_on_thread=0.5 * (fail + ok)), replace(cfg, min_confidence=0.6))
    assert half.confidence == pytest.approx(0.5) and half.failed == ["right_on_thread"]
    assert judge(dict(sure, right_on_thread=0.5 * (fail + ok)), replace(cfg, min_confidence=0.4)).ok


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
    failed = status_document(1, "left", None, "no thread tip in the RoI of the tip click")
    assert failed["ok"] is False and failed["grasp"] is None and failed["confidence"] is None
    json.dumps(doc), json.dumps(failed)
