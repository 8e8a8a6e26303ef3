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

"""The appearance checks of ``verify`` (``stereo/verify_look.py``): clicks on no thread that find a vessel are
refused (``tissue_hue``: the vessel darkens the tissue as more of its own pigment; ``tip_run``: a vessel found
part-way goes on past the found tip), while a thread's result, frayed or dyed, still passes."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.errors import SuturePerceptionError
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.stereo.verify_look import tip_run_widths, tissue_hue
from suture_perception.synth import grasp_truth

TISSUE = (110.0, 120.0, 200.0)                     # BGR of red tissue
VESSEL = np.array([0.13, 0.11, 0.40]) / np.array([0.30, 0.34, 0.74])  # synth.texture: vessel over tissue albedo
WIDTH = 4.0


@pytest.fixture(scope="module")
def params():
    return load_params()


def _painted(colour_of, background=TISSUE, x0=60, x1=240, seed=0) -> np.ndarray:
    """A 200 x 300 image of ``background`` (noise 3 grey levels) with a horizontal line WIDTH px wide at row
    100 from column ``x0`` to ``x1``, of the colour ``colour_of(background)``."""
    rng = np.random.default_rng(seed)
    image = np.empty((200, 300, 3), np.float32)
    image[:] = background
    line = np.zeros((200, 300), np.uint8)
    cv2.line(line, (x0, 100), (x1, 100), 1, int(WIDTH))
    image[line > 0] = colour_of(np.asarray(background, float))
    return np.clip(image + rng.normal(0.0, 3.0, image.shape), 0, 255).astype(np.uint8)


def _curve(x_tip=60.0, x_end=240.0) -> np.ndarray:
    x = np.arange(x_tip, x_end + 1.0, 2.0)
    return np.column_stack([x, np.full_like(x, 100.0)])


def test_a_vessel_darkens_the_tissue_as_its_own_pigment_and_threads_do_not(params):
    cfg = params.verify
    vessel = tissue_hue(_painted(lambda t: t * VESSEL), _curve(), WIDTH, cfg)
    black = tissue_hue(_painted(lambda t: (20.0, 20.0, 22.0)), _curve(), WIDTH, cfg)
    violet = tissue_hue(_painted(lambda t: np.minimum(t * np.array([1.5, 0.44, 0.47]), 255)), _curve(), WIDTH, cfg)
    refused_below = cfg.tissue_hue_fail + cfg.min_confidence * (cfg.tissue_hue_pass - cfg.tissue_hue_fail)
    assert vessel < refused_below  # refused on its own
    assert min(black, violet) >= cfg.tissue_hue_pass, (black, violet)


def test_a_white_ground_or_a_grey_image_gives_no_colour_evidence(params):
    cfg = params.verify
    white = _painted(lambda t: t * VESSEL, background=(220.0, 221.0, 223.0))
    assert tissue_hue(white, _curve(), WIDTH, cfg) == 1.0
    grey = cv2.cvtColor(_painted(lambda t: t * VESSEL), cv2.COLOR_BGR2GRAY)
    assert tissue_hue(grey, _curve(), WIDTH, cfg) == 1.0


def test_the_dark_ridge_stops_at_a_cut_end_and_goes_on_past_a_point_part_way(params):
    cfg, b = params.verify, params.binarize
    image = _painted(lambda t: (20.0, 20.0, 22.0))
    at_end = tip_run_widths(image, b, _curve(60.0), WIDTH, 0.1, None, cfg)
    part_way = tip_run_widths(image, b, _curve(120.0), WIDTH, 0.1, None, cfg)
    assert at_end <= 1.5  # the centreline's end lies within a width of the thread's end
    assert part_way >= cfg.tip_run_fail


# Clicks of bench_verify's off_thread variant (bench_false_clicks.off_thread_clicks, 60 px or more from the
# thread) that found a vessel which every other check passed: (scenario, seed, tip click, grasp click).
VESSEL_CLICKS = [("crossing", 8, (300.71, 777.21), (287.26, 806.82)), ("dyed", 9, (1149.67, 915.77), (1214.17, 940.34)),
                 ("tissue_40", 1, (184.68, 624.69), (125.58, 698.0))]


@pytest.mark.parametrize("scenario,seed,tip,grasp", VESSEL_CLICKS)
def test_clicks_on_a_vessel_are_refused(scene_cache, params, scenario, seed, tip, grasp):
    scene = scene_cache.get(scenario, seed)
    line = np.asarray(scene.truth["centreline_left"], float)
    assert min(np.min(np.linalg.norm(line - p, axis=1)) for p in (tip, grasp)) > 60.0  # no thread clicked
    try:
        res = detect(scene.left, tip, grasp, params, right=scene.right, calib=scene.calib)
    except SuturePerceptionError:
        return  # nothing found: no grasp either
    assert not res.verdict.ok, res.verdict.to_json()
    assert {"tissue_hue", "tip_run"} & set(res.verdict.failed), res.verdict.to_json()


@pytest.mark.parametrize("scenario,seed", [("frayed_1x", 6), ("dyed", 4), ("tissue_40", 3)])
def test_a_thread_frayed_dyed_or_on_vessels_still_passes(scene_cache, params, scenario, seed):
    """A frayed tip's fibres go on past it for a few widths; a violet thread on red tissue reflects red too;
    a thread on vessel tissue: each result right within 1 mm passes both checks."""
    scene = scene_cache.get(scenario, seed)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    error_mm = float(np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(tr)["point"]))) * 1e3
    assert error_mm < 1.0  # a right result (the premise)
    checks = res.verdict.checks
    assert checks["tip_run"].passed and checks["tissue_hue"].passed, res.verdict.to_json()
