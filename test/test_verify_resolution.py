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

"""The grasp resolution check (``verify_evidence.grasp_evidence``): the grasp's depth error from the images'
evidence around it, so that a coarse rig (a pixel of disparity spans more than the grasp tolerance) passes a
grasp the images measure precisely and refuses one they put off, and a rig without evidence falls back to its
resolution alone."""
from __future__ import annotations

from copy import deepcopy
from dataclasses import replace

import numpy as np
import pytest

from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect
from suture_perception.stereo.verify import CHECKS, check_levels, judge
from suture_perception.stereo.verify_evidence import consistent_offsets, grasp_evidence
from suture_perception.stereo.verify_grasp import grasp_tolerance, offset_at_grasp, posterior_rms
from suture_perception.synth import grasp_truth


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_offset_at_grasp_recovers_a_disparity_error_and_shrinks_with_evidence():
    rng = np.random.default_rng(0)

    def measured(n, sine, noise):
        t = np.linspace(-8.0, 8.0, n)
        s = np.full(n, sine)
        y = s * (0.3 + 0.02 * t) + rng.normal(0.0, noise, n)  # 0.3 px of disparity at the grasp, a slope
        return offset_at_grasp(t, s, y, np.ones(n, bool), 0.5)

    a, sd = measured(17, 0.8, 0.05)
    assert abs(a - 0.3) < 3 * sd and sd < 0.05
    assert measured(17, 0.8, 0.2)[1] > 2 * sd               # noisier centres: a larger standard error
    assert measured(17, 0.2, 0.05)[1] > 2 * sd              # a thread nearer the epipolar lines: the same
    # too few centres for their own scatter: the prior noise; none, or sines that fix nothing: no measurement
    assert offset_at_grasp(np.array([-1.0, 0.0, 1.0]), np.full(3, 0.5), np.zeros(3), np.ones(3, bool),
                           0.5)[1] > 0.5
    assert offset_at_grasp(np.zeros(1), np.ones(1), np.zeros(1), np.ones(1, bool), 0.5)[1] == np.inf
    assert offset_at_grasp(np.linspace(-4, 4, 9), np.zeros(9), np.zeros(9), np.ones(9, bool), 0.5)[1] == np.inf


def _offsets(rng, disparity):
    """17 offsets a width apart across the grasp, a thread at sine 0.2-0.6 to the epipolar lines (steeper past
    the grasp) with centres 0.05 px noisy, of the disparity error ``disparity`` (px, per sample)."""
    t = np.arange(-8.0, 9.0)
    s = np.linspace(0.6, 0.2, len(t))
    return t, s, s * disparity + rng.normal(0.0, 0.05, len(t)), np.ones(len(t), bool)


def test_one_glint_centre_is_left_out_of_the_grasp_fit_a_run_or_a_shift_is_not():
    """2x 4 with near clicks: one centre, where the thread crosses the epipolar lines most steeply, 2 px off (a
    glint on one side of the right thread) set the plain fit's scatter: a right grasp refused. Left out, the
    others measure the grasp; a grasp off over a stretch (a run of neighbours) or everywhere (a shifted curve)
    keeps its evidence."""
    rng = np.random.default_rng(0)
    t, s, y, ok = _offsets(rng, np.zeros(17))
    clean = offset_at_grasp(t, s, y, ok, 0.5)
    y[0] += 2.0
    kept = consistent_offsets(t, s, y, ok, 4.0, 0.2)
    assert np.flatnonzero(~kept).tolist() == [0]
    plain, robust = offset_at_grasp(t, s, y, ok, 0.5), offset_at_grasp(t, s, y, kept, 0.5)
    assert plain[1] > 4 * clean[1]                                   # the premise: the glint sets the scatter
    assert robust[1] < 1.5 * clean[1] and abs(robust[0] - clean[0]) < 2 * clean[1]
    assert consistent_offsets(t, s, y, ok, 0.0, 0.2).all()           # 0 sigmas: the plain fit
    # the grasp 1 px of disparity off over three widths around it: a run, kept, and measured
    t, s, y, ok = _offsets(rng, np.where(np.abs(np.arange(-8.0, 9.0)) <= 1, 1.0, 0.0))
    assert consistent_offsets(t, s, y, ok, 4.0, 0.2).all()
    # the whole curve 1 px off: nothing to leave out, the offset stays measured
    t, s, y, ok = _offsets(rng, np.ones(17))
    kept = consistent_offsets(t, s, y, ok, 4.0, 0.2)
    assert kept.sum() >= 16 and offset_at_grasp(t, s, y, kept, 0.5)[0] > 0.8


def test_posterior_rms_follows_a_precise_measurement_and_falls_back_to_the_prior():
    assert posterior_rms(0.0, np.inf, 0.5) == 0.5                       # no evidence: the rig's resolution
    assert posterior_rms(0.02, 0.03, 0.5) == pytest.approx(np.hypot(0.02, 0.03), rel=0.01)
    assert posterior_rms(1.5, 0.05, 0.5) == pytest.approx(1.5, rel=0.02)  # a measured offset is not shrunk
    assert posterior_rms(2.0, 5.0, 0.5) < 0.55                           # noisy evidence cannot add much


def _far_result(scene_cache, params, seed):
    scene = scene_cache.get("far", seed)  # a rig 20-25 baselines away, as the UCSD simulated ones
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    err = float(np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(tr)["point"])))
    return scene, res, err


def _value(scene, res, params, cfg):
    return grasp_evidence(scene.calib, res, (scene.left, scene.right), scene.calib.left.project(res.points),
                          params.binarize, params.reconstruction, cfg, params.ipdic.pale_core_widths)[0]


@pytest.mark.parametrize("seed", [0, 4])
def test_a_coarse_rig_passes_a_measured_grasp_and_refuses_one_moved_in_depth(scene_cache, params, seed):
    """Far rig, tolerance 0.5 mm: a pixel of disparity spans 4 tolerances, so the rig's resolution alone (the
    prior disparity noise) refuses every grasp. The images measure this one to a fraction of a tolerance; the
    same curve moved along the viewing rays by a pixel of disparity at the grasp is refused."""
    cfg = replace(params.verify, grasp_tolerance_m=0.0005)
    scene, res, err = _far_result(scene_cache, params, seed)
    assert err < 0.5 * cfg.grasp_tolerance_m  # a right result (the premise)
    z, fb = float(res.points[-1, 2]), scene.calib.focal_baseline
    prior = scene.calib.depth_error(z, params.reconstruction.disparity_noise_px) / grasp_tolerance(res.length, cfg)
    sure = {n: check_levels(cfg)[n][1] for n in CHECKS}
    assert "grasp_resolution" in judge(dict(sure, grasp_resolution=prior), cfg).failed
    value = _value(scene, res, params, cfg)
    assert judge(dict(sure, grasp_resolution=value), cfg).ok, value
    moved = deepcopy(res)
    moved.points = res.points * (fb / (fb / z - 1.0) / z)  # 1 px less disparity at the grasp, on the left rays
    off = _value(scene, moved, params, cfg)
    assert "grasp_resolution" in judge(dict(sure, grasp_resolution=off), cfg).failed, off
    assert off > 2.0 * value


def test_a_speck_beside_one_right_centre_leaves_the_grasp_measurement_as_it_was(scene_cache, params):
    """The far rig at a 0.5 mm tolerance (as above): a dark speck (lint) beside the right thread at the sample
    farthest past the grasp moves that one centre across by about a pixel. The plain fit took it as the
    offsets' scatter and more than doubled the check's value; left out, the value stays the clean image's."""
    from suture_perception.stereo.depth_fit import across_thread, project_right
    from suture_perception.stereo.verify_grasp import grasp_samples

    cfg = replace(params.verify, grasp_tolerance_m=0.0005)
    scene, res, _ = _far_result(scene_cache, params, 0)
    w = float(res.left.thread_width)
    uv = scene.calib.left.project(res.points)
    samples, _ = grasp_samples(scene.calib, np.asarray(res.points, float), uv, res.left, cfg.grasp_evidence_widths * w,
                               max(w, 2.0))
    q, J = project_right(scene.calib, samples / samples[:, 2:3], samples[:, 2])
    centre = q[0] + across_thread(q, J)[0][0] * 0.7 * res.right_thread.width
    yy, xx = np.mgrid[:scene.right.shape[0], :scene.right.shape[1]]
    speck = np.hypot(xx - centre[0], yy - centre[1]) <= 0.35 * res.right_thread.width
    right = scene.right.copy()
    right[speck] = (right[speck] * 0.3).astype(right.dtype)
    tr = scene.truth
    specked = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=right, calib=scene.calib)
    assert np.allclose(specked.points, res.points)  # the premise: past the grasp, the detection is the same

    def value(c):
        return grasp_evidence(scene.calib, specked, (scene.left, right), uv, params.binarize, params.reconstruction,
                              c, params.ipdic.pale_core_widths).resolution

    clean = _value(scene, res, params, cfg)
    assert value(replace(cfg, grasp_outlier_sigmas=0.0)) > 2.0 * clean
    assert value(cfg) == pytest.approx(clean, rel=0.1)


def _bent_left_thread(calib, grasp: np.ndarray, run_px: float) -> np.ndarray:
    """A dense left centreline (1 px steps, original pixels) that meets the epipolar lines at right angles, bends
    and runs ``run_px`` along the epipolar line through ``grasp`` (undistorted pixels) to it (tip first)."""
    e = calib.epipole_left
    along = e[2] * grasp - e[:2]
    along /= np.linalg.norm(along)
    across = np.array([-along[1], along[0]])
    bend = grasp - run_px * along
    s = np.arange(0.0, run_px + 1e-9)
    return calib.left.distort(np.vstack([bend - across * np.arange(60.0, 0.0, -1.0)[:, None],
                                         bend + s[:, None] * along]))


def test_grasp_depth_takes_the_local_direction_at_the_grasp_not_a_chord_across_a_bend(scene_cache, params):
    """The grasp 40 px past a bend on a stretch along the epipolar line: the key points' last chord (42 px,
    across the bend) meets the line at a steep angle, the dense centreline's local tangent along it; only the
    local tangent tells that a right point's error across the thread moves the grasp far along the line."""
    from suture_perception.geometry.polyline import end_chord
    from suture_perception.stereo.verify_grasp import grasp_depth_px

    calib = scene_cache.get("1x", 0).calib
    grasp = np.array([calib.left.width / 2.0, calib.left.height / 2.0])
    dense = _bent_left_thread(calib, grasp, 40.0)
    keypoints = dense[[0, 40, len(dense) - 1]]  # key points 42 px apart across the bend
    width = 4.0
    chord = end_chord(dense, 2.0 * width)
    assert np.linalg.norm(chord[1] - chord[0]) == pytest.approx(2.0 * width, abs=0.05)
    np.testing.assert_allclose(end_chord(keypoints, 2.0 * width), keypoints[-2:])  # a longer last chord: it
    local = grasp_depth_px(calib, dense, params.reconstruction, 2.0 * width)
    chord_px = grasp_depth_px(calib, keypoints, params.reconstruction, 2.0 * width)
    assert chord_px < 4.0 * params.reconstruction.disparity_noise_px  # the chord sees a steep crossing
    assert local > 10.0 * chord_px
    # the stretch along the line shorter than the reach: the chord reaches back across the bend again
    assert grasp_depth_px(calib, _bent_left_thread(calib, grasp, 4.0), params.reconstruction, 2.0 * width) < local


def test_posterior_rms_believes_an_offset_beyond_the_rigs_resolution_where_the_crossing_is_shallow():
    """At a shallow crossing a right point's error across the thread moves the grasp's own match far along its
    epipolar line (``shallow_px``): a measured offset the rig's resolution and the measurement's noise do not
    explain is believed there (empirical Bayes prior), while at a steep crossing, or for an offset within the noise,
    the rig's resolution holds as before."""
    steep = posterior_rms(4.5, 1.6, 0.5)
    assert steep < 1.0                                                   # shrunk onto the rig's resolution
    shallow = posterior_rms(4.5, 1.6, 0.5, 17.0)
    assert shallow > 3.5                                                 # believed
    assert posterior_rms(4.5, 1.6, 0.5, 0.5) == pytest.approx(steep)     # a steep crossing: no wider prior
    assert posterior_rms(0.3, 1.6, 0.5, 17.0) == pytest.approx(posterior_rms(0.3, 1.6, 0.5))  # within the noise
    assert posterior_rms(40.0, 1.0, 0.5, 17.0) < posterior_rms(40.0, 1.0, 0.5, 60.0)  # capped by the crossing
    assert posterior_rms(0.0, np.inf, 0.5, 17.0) == 0.5                  # no evidence: the rig's resolution
    # the same offset, which an across-thread bias of the rig's noise at such sines would give: not believed
    assert posterior_rms(4.5, 1.6, 0.5, 17.0, bias_sd=15.0) == pytest.approx(steep)


def test_grasp_depth_value_is_the_worse_of_the_local_direction_and_the_last_key_points_chord(scene_cache, params):
    """A thread along the epipolar line that turns across it for the last 10 px before the grasp: the local
    direction crosses steeply, but the chord from the last key point (30 px back on the stretch along the line,
    whose depth the grasp's is smoothed with) runs near the line, and the check takes that; on the bent thread
    of the test above, where the local direction runs along the line, it takes the local one."""
    from suture_perception.stereo.verify import grasp_depth_value
    from suture_perception.stereo.verify_grasp import grasp_depth_px

    calib = scene_cache.get("1x", 0).calib
    rec, width = params.reconstruction, 4.0
    grasp = np.array([calib.left.width / 2.0, calib.left.height / 2.0])
    e = calib.epipole_left
    along = e[2] * grasp - e[:2]
    along /= np.linalg.norm(along)
    across = np.array([-along[1], along[0]])
    bend = grasp - 10.0 * across
    dense = calib.left.distort(np.vstack([bend - along * np.arange(60.0, 0.0, -1.0)[:, None],
                                          bend + np.arange(0.0, 10.0 + 1e-9)[:, None] * across]))
    keypoints = dense[[0, 30, len(dense) - 1]]
    local = grasp_depth_px(calib, dense, rec, 2.0 * width)
    chord = grasp_depth_px(calib, keypoints, rec)
    assert local < 1.5 * rec.disparity_noise_px < chord  # steep at the grasp, shallow from the last key point
    assert grasp_depth_value(local, calib, keypoints, rec) == chord
    bent = _bent_left_thread(calib, grasp, 40.0)
    bent_local = grasp_depth_px(calib, bent, rec, 2.0 * width)
    assert grasp_depth_value(bent_local, calib, bent[[0, 40, len(bent) - 1]], rec) == bent_local


def test_measured_uncertainty_is_the_centres_crossing_their_scatter_and_their_leverage():
    """The disparity uncertainty the centres around the grasp leave: the rig's noise over their RMS sine where they
    cross the epipolar lines well on either side; larger when they lie on one side only (an extrapolation to the
    grasp), never below their own standard error, none without a measurement."""
    from suture_perception.stereo.verify_evidence import measured_uncertainty

    t = np.linspace(-8.0, 8.0, 17)
    sine = np.full(17, 0.5)
    both = measured_uncertainty(t, sine, np.ones(17, bool), 0.05, 0.5 / 0.5, 0.5)
    assert both == pytest.approx(1.0)                             # prior over the RMS sine
    one_side = measured_uncertainty(t, sine, t <= -4.0, 0.05, 1.0, 0.5)
    assert one_side > 1.5 * both                                  # the fit's lever to the grasp
    assert measured_uncertainty(t, sine, np.ones(17, bool), 3.0, 1.0, 0.5) == 3.0  # their own scatter
    assert measured_uncertainty(t, sine, np.ones(17, bool), np.inf, 1.0, 0.5) == np.inf


def test_a_grasp_along_the_epipolar_line_whose_depth_the_centres_fix_passes_grasp_depth(scene_cache, params):
    """2x seed 4 after JPEG compression at quality 20: the thread runs along the epipolar line at the grasp (its own
    crossing leaves 200 px of disparity unfixed: grasp_depth refused this right grasp), but crosses the lines on
    either side, where the thread's centres fix the grasp's depth within the grasp tolerance: grasp_depth takes
    their uncertainty and the result passes. Moved along the viewing rays by 3 px of disparity at the grasp away
    from the truth (1.1 mm more, 2 mm off) it is refused: the centres measure that."""
    import cv2

    from suture_perception.stereo.verify import grasp_depth_value, verify
    from suture_perception.stereo.verify_grasp import grasp_sine

    def jpeg(img):
        return cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 20])[1], cv2.IMREAD_COLOR)

    scene = scene_cache.get("2x", 4)
    left, right, tr = jpeg(scene.left), jpeg(scene.right), scene.truth
    res = detect(left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=right, calib=scene.calib)
    assert np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(tr)["point"])) < 1e-3  # the premise
    cfg, rec = params.verify, params.reconstruction
    uv = scene.calib.left.project(res.points)
    local = rec.disparity_noise_px / grasp_sine(scene.calib, uv, rec, cfg.grasp_tangent_widths * res.left.thread_width)
    assert grasp_depth_value(local, scene.calib, res.left.keypoints, rec) > cfg.grasp_depth_fail  # the old refusal
    verdict = verify(res, left, right, scene.calib, params, tr["clicks"]["grasp"], tr["clicks"]["tip"])
    assert verdict.ok, verdict.reason()
    assert verdict.checks["grasp_depth"].value < cfg.grasp_depth_pass
    z, fb = float(res.points[-1, 2]), scene.calib.focal_baseline
    moved = deepcopy(res)
    moved.points = res.points * (fb / (fb / z - 3.0) / z)
    assert not verify(moved, left, right, scene.calib, params, tr["clicks"]["grasp"], tr["clicks"]["tip"]).ok


def test_a_curve_matched_along_the_wrong_place_all_the_way_is_refused_by_the_patch(scene_cache, params):
    """dark seed 8 after haze (0.4 I + 90 in both images): the result is 5.6 mm off at the grasp with its
    length doubled, and the thread's centres on either side of the grasp agree with that curve
    (``grasp_resolution`` passes), so only the grasp's darkness patch refuses it. Combining the patch's offset
    with the centres' where they fix the grasp's depth passed it at 0.74."""
    import cv2

    scene = scene_cache.get("dark", 8)
    left, right = (cv2.convertScaleAbs(x, alpha=0.4, beta=90) for x in (scene.left, scene.right))
    tr = scene.truth
    res = detect(left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=right, calib=scene.calib)
    assert np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(tr)["point"])) > 2e-3  # the premise
    verdict = res.verdict
    assert not verdict.ok
    assert "grasp_patch" in verdict.failed
