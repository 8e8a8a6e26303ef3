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

"""``detect`` (left path): validation, accuracy on local renders and synthetic scenes, prior, timing."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, centreline_distance, render
from suture_perception.pipeline.results import DetectionResult
from suture_perception.pipeline.detect import detect
from suture_perception.errors import InputError, NotFoundError
from suture_perception.params import load_params
from suture_perception.synth import grasp_truth

STAGES = {"binarize_s", "contour_s", "ccic_s", "keypoints_s", "total_s"}


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def scene():
    curve = arc()
    return curve, render(curve, width=3.0, seed=11)


def _normal_click(curve, i, dist):
    tan = curve[i + 5] - curve[i - 5]
    tan /= np.linalg.norm(tan)
    return curve[i] + dist * np.array([-tan[1], tan[0]])


@pytest.mark.parametrize("width", [2.5, 4.0, 7.0])
def test_local_render_accuracy(params, width):
    curve = arc()
    img = render(curve, width=width, seed=int(width * 7))
    res = detect(img, curve[0] + [35.0, -30.0], _normal_click(curve, 1100, -40.0), params)
    assert isinstance(res, DetectionResult)
    left = res.left
    assert np.linalg.norm(left.tip - curve[0]) < 1.5
    assert centreline_distance(left.grasp, curve)[0] < 0.7
    assert np.linalg.norm(left.grasp - curve[1100]) < 2.0
    d = centreline_distance(left.keypoints, curve)
    assert d.mean() < 0.5
    assert np.allclose(left.keypoints[0], left.tip) and np.allclose(left.keypoints[-1], left.grasp)
    assert abs(left.thread_width - width) < 2.5
    # the closed contour starts at the contour tip and surrounds the thread
    assert left.tip_index == 0 and np.allclose(left.contour[0], left.tip_contour)
    assert centreline_distance(left.contour, curve).max() < width / 2 + 2.0
    assert STAGES <= set(res.timing) and all(v >= 0 for v in res.timing.values())
    js = res.to_json()
    assert js["ok"] and len(js["keypoints_left"]) == len(left.keypoints)


def test_grey_and_uint16_inputs(params, scene):
    curve, img = scene
    tip, grasp = curve[0] + [20.0, 20.0], _normal_click(curve, 900, 30.0)
    ref = detect(img, tip, grasp, params).left
    grey = img.max(axis=2)
    assert np.linalg.norm(detect(grey, tip, grasp, params).left.tip - ref.tip) < 0.2
    img16 = img.astype(np.uint16) * 257
    assert np.linalg.norm(detect(img16, tip, grasp, params).left.tip - ref.tip) < 0.2


@pytest.mark.parametrize("bad", [
    lambda img: img.astype(np.float32),
    lambda img: img[..., :2],
    lambda img: img[None],
    lambda img: img[:10, :10],
    lambda img: "left.png",
])
def test_bad_images_raise_input_error(params, scene, bad):
    curve, img = scene
    with pytest.raises(InputError):
        detect(bad(img), curve[0], curve[900], params)


@pytest.mark.parametrize("click", [(np.nan, 10.0), (1e9, 5.0), (-1.0, 10.0), (10.0,), "a,b", None])
def test_bad_clicks_raise_input_error(params, scene, click):
    curve, img = scene
    with pytest.raises(InputError):
        detect(img, click, curve[900], params)


def test_blank_and_noise_images_have_no_thread(params):
    rng = np.random.default_rng(0)
    blank = np.full((400, 500, 3), 140, np.uint8)
    noise = np.clip(140 + rng.normal(0, 8, (400, 500, 3)), 0, 255).astype(np.uint8)
    for img in (blank, noise):
        with pytest.raises(NotFoundError):
            detect(img, (250, 200), (300, 250), params)


def test_texture_at_the_clicks_does_not_give_way_to_the_larger_roi(params):
    """A weave patch at the clicks, joined to long dark lines: the tip click's box is texture
    (``binarize.max_mask_share``); the retry RoI twice as large would dilute the patch's share
    under the limit and send its pieces on to the contour stages (a quarter of a second here,
    seconds on clutter), so the texture verdict of the first RoI stands."""
    from suture_perception.left.binarize import TextureError, band_extent, darkness_image
    img = np.full((800, 1200, 3), 200, np.uint8)
    patch = img[300:520, 400:620]
    patch[::5, :] = 60
    patch[:, ::5] = 60
    img[410:414, 100:1150] = 60
    img[50:780, 500:504] = 60
    tip, grasp = np.array([510.0, 410.0]), np.array([560.0, 450.0])
    band_extent(darkness_image(img, params.binarize), params.binarize, params.ccic, params.keypoints, tip, grasp,
                roi_size=params.ccic.retry_roi_size)  # diluted
    with pytest.raises(TextureError):
        detect(img, tip, grasp, params)


def test_noise_is_no_hazy_thread_but_a_hazy_mono_thread_is_found(params):
    """Flat grey with noise N(0, 8) has a compressed grey range, like haze: with its black level
    removed (the haze repeat) the noise is as dark relative to its surroundings as a thread, but
    its contrast in grey levels stays about 5 times its noise (``channel.noise_contrast``), under
    ``haze_min_snr``. A mono thread in haze (``0.3 I + 120``) stands out far more: found."""
    noise = np.clip(140 + np.random.default_rng(0).normal(0, 8, (400, 500)), 0, 255).astype(np.uint8)
    clicks = (250, 200), (300, 250)
    # a "thread" in plain noise without either guard (nor the check that the thread nearest the grasp
    # click is the tip's: the grasp foot fit without side branches sees the noise blob's outline as
    # another thread); the mask of that noise also covers more of its band than a thread's
    # (``binarize.max_mask_share``)
    detect(noise, *clicks, params.replace(binarize__haze_min_snr=0.0, binarize__max_mask_share=1.0,
                                          keypoints__nearer_ratio=0.0))
    with pytest.raises(NotFoundError):
        detect(noise, *clicks, params.replace(binarize__max_mask_share=1.0))
    with pytest.raises(NotFoundError, match="texture"):
        detect(noise, *clicks, params.replace(binarize__haze_min_snr=0.0))
    curve = arc()
    hazy = cv2.convertScaleAbs(cv2.cvtColor(render(curve, seed=5), cv2.COLOR_BGR2GRAY), alpha=0.3, beta=120)
    tip, grasp = curve[0] + [20.0, 20.0], _normal_click(curve, 900, 30.0)
    with pytest.raises(NotFoundError):  # without the haze repeat (and the plain-background rules)
        detect(hazy, tip, grasp, params.replace(binarize__haze_percentile=0.0, binarize__plain_hysteresis=1.0))
    res = detect(hazy, tip, grasp, params)
    assert np.linalg.norm(res.left.tip - curve[0]) < 3.0
    assert centreline_distance(res.left.keypoints, curve).mean() < 1.0


def test_sudden_drop_uses_the_previous_tip(params):
    """Fig. 9: the tip moves ~120 px; the previous detection is the tip click."""
    curve = arc()
    first = detect(render(curve, seed=3), curve[0] + [30.0, 30.0], _normal_click(curve, 1000, 30.0), params)
    pivot, a = 700, np.radians(-40.0)          # the part before the pivot swings by 40 degrees
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    dropped = curve.copy()
    dropped[:pivot] = (curve[:pivot] - curve[pivot]) @ rot.T + curve[pivot]
    img2 = render(dropped, seed=4)
    assert np.linalg.norm(dropped[0] - first.left.tip) > 100
    res = detect(img2, None, None, params, prior=first)
    assert np.linalg.norm(res.left.tip - dropped[0]) < 2.0
    assert centreline_distance(res.left.keypoints, dropped).mean() < 0.6
    # a mapping works as prior too
    res2 = detect(img2, None, None, params, prior={"tip": first.left.tip, "grasp": first.left.grasp})
    assert np.allclose(res2.left.tip, res.left.tip)


SCENARIOS = ["1x", "2x", "noisy_1x", "noisy_2x", "dark", "strong", "tilted", "cloth_15", "cloth_25", "cloth_40",
             "tissue_40", "circle_132", "heart_132", "crossing"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_synthetic_scenes_within_8_px(scene_cache, params, scenario):
    scene = scene_cache.get(scenario, 0)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params)
    assert np.linalg.norm(res.left.tip - np.asarray(tr["tip_left"])) < 8.0
    assert np.linalg.norm(res.left.grasp - np.asarray(grasp_truth(tr)["left"])) < 7.0
    kp = np.vstack([res.left.keypoints, res.left.keypoints_extra])
    assert centreline_distance(kp, np.asarray(tr["centreline_left"])).mean() < 1.0


@pytest.mark.parametrize("scenario, seed, blur, first_off", [("1x", 17, 0.0, 5.0), ("tissue_40", 1, 1.5, 20.0)])
def test_mask_broken_at_the_grasp_is_retried(scene_cache, params, scenario, seed, blur, first_off):
    """The mask breaks just before the grasp click's foot and the first pass's outline ends there:
    1x seed 17, where the thread fades, and tissue_40 seed 1 defocused (Gaussian blur, sigma 1.5 px),
    where the lifted thread's contrast dips and the end cap points at the click beyond it
    (``_broken_at_grasp``). The retry (lower floor, hysteresis) follows the thread on to the foot."""
    scene = scene_cache.get(scenario, seed)
    tr = scene.truth
    left = cv2.GaussianBlur(scene.left, (0, 0), blur) if blur else scene.left
    foot = np.asarray(grasp_truth(tr)["left"])
    no_retry = params.replace(binarize__retry_floor_frac=params.binarize.floor_frac,  # (no gap bridging either:
                              binarize__retry_hysteresis=params.binarize.hysteresis,  # it closes the break
                              keypoints__bridge_widths=0.0)                           # in the first pass)
    first = detect(left, tr["clicks"]["tip"], tr["clicks"]["grasp"], no_retry)
    assert np.linalg.norm(first.left.grasp - foot) > first_off
    res = detect(left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params)
    assert np.linalg.norm(res.left.grasp - foot) < 3.0


def test_closed_shape_both_clicks_pick_the_ends(params):
    """A long thread laid round with its exit point (the grasp) near its cut tip (Sec. IV-D):
    the tip click is nearer the grasp end than the tip, but the two clicks jointly still assign
    tip and grasp to the right ends."""
    a = np.radians(np.linspace(0.0, 330.0, 3000))
    centre, radius = np.array([400.0, 300.0]), 110.0
    curve = centre + radius * np.stack([np.cos(a), np.sin(a)], 1)
    img = render(curve, width=3.5, seed=6)
    tip, grasp = curve[0], curve[-1]
    tip_click = 0.3 * tip + 0.7 * grasp + 20.0 * (tip - centre) / radius
    grasp_click = grasp + 50.0 * (grasp - centre) / radius
    assert np.linalg.norm(tip_click - grasp) < np.linalg.norm(tip_click - tip)
    left = detect(img, tip_click, grasp_click, params).left
    assert np.linalg.norm(left.tip - tip) < 1.5
    assert np.linalg.norm(left.grasp - grasp) < 1.5
    assert centreline_distance(left.keypoints, curve).max() < 1.0
    along = np.unwrap(np.arctan2(*(left.keypoints - centre).T[::-1]))  # angle along the circle
    assert np.all(np.diff(along) > 0)


def _exit_scene():
    """A thread laid round so that its exit point (the grasp, thread below it) lies about 65 px
    from its cut tip (thread to the left of it), the two ends at a right angle (as in a heart)."""
    from scipy.ndimage import gaussian_filter1d

    corners = np.array([[400.0, 300.0], [200.0, 300.0], [200.0, 550.0], [440.0, 550.0], [440.0, 340.0]])
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1], 0.25)
    curve = np.stack([np.interp(t, s, corners[:, 0]), np.interp(t, s, corners[:, 1])], 1)
    curve = gaussian_filter1d(curve, 60, axis=0, mode="nearest")   # round corners, straight ends
    return curve, render(curve, width=3.5, seed=9)


@pytest.mark.parametrize("exit_widths, at_tip", [(None, True), (0.0, False)])
def test_grasp_short_of_an_end_marks_it_as_the_cut_tip(params, exit_widths, at_tip):
    """The grasp click lies beside the exit end; its foot on the tip's strand is 9 px (3 widths)
    short of the tip. By click distances alone the exit end would be the tip; the exit-point
    rule (Sec. IV-D: grasp at the exit point, never just short of a cut tip) assigns the ends
    right. ``0`` turns the rule off (the click-distance assignment, wrong here)."""
    curve, img = _exit_scene()
    tip, exit_point = curve[0], curve[-1]
    tip_click, grasp_click = np.array([433.0, 310.0]), np.array([385.0, 343.0])
    assert np.linalg.norm(tip_click - exit_point) < np.linalg.norm(tip_click - tip)
    p = params if exit_widths is None else params.replace(ccic__exit_widths=exit_widths)
    left = detect(img, tip_click, grasp_click, p).left
    assert (np.linalg.norm(left.tip - tip) < 1.5) == at_tip
    if at_tip:
        assert np.linalg.norm(left.grasp - exit_point) < 6.0
        assert centreline_distance(left.keypoints, curve).max() < 1.0


def _gap_scene(fade: float = 0.0, smear_width: float = 0.0, smear_depth: float = 0.0):
    """The arc with a long stretch (30-55 % of it, about 150 px) at ``fade`` of the thread's
    contrast, optionally with a dark smear ``smear_width`` px wide along the straight chord of the
    stretch (up to 8 px off the thread). Returns the curve, the image and the clicks."""
    curve = arc()
    n = len(curve)
    part = curve[int(0.3 * n):int(0.55 * n)]
    full = render(curve, width=3.0, seed=5).astype(float)
    bg = render(curve, width=3.0, seed=5, depth=0.0).astype(float)  # the same background, no thread
    stretch = np.zeros(full.shape[:2], np.uint8)
    cv2.polylines(stretch, [np.round(part).astype(np.int32).reshape(-1, 1, 2)], False, 1, 12)
    img = full.copy()
    img[stretch > 0] = (bg + fade * (full - bg))[stretch > 0]
    if smear_width > 0:
        chord = part[0] + np.linspace(0.0, 1.0, 400)[:, None] * (part[-1] - part[0])
        img *= render(chord, width=smear_width, seed=5, depth=smear_depth).astype(float) / np.maximum(bg, 1.0)
    clicks = (curve[0] + [30.0, -25.0], curve[int(0.8 * n)] + [0.0, 30.0])
    return curve, np.clip(img, 0, 255).astype(np.uint8), clicks


def test_long_faded_stretch_is_rescued(params):
    """A long stretch at 45 % contrast (strong light) breaks the mask in both passes; the third
    pass (``binarize.rescue_hysteresis``) bridges it, and its key point chain follows the thread's
    darkness ridge, so it stands."""
    curve, img, clicks = _gap_scene(fade=0.45)
    with pytest.raises(NotFoundError):  # no third pass (nor gap bridging): both passes miss the grasp click
        detect(img, *clicks, params.replace(binarize__rescue_hysteresis=params.binarize.retry_hysteresis,
                                            keypoints__bridge_widths=0.0))
    left = detect(img, *clicks, params).left
    assert np.linalg.norm(left.tip - curve[0]) < 1.5
    assert centreline_distance(left.grasp, curve).max() < 1.0
    assert np.linalg.norm(left.grasp - clicks[1]) < 35.0
    assert centreline_distance(left.keypoints, curve).max() < 1.0
    assert np.linalg.norm(np.diff(left.keypoints, axis=0), axis=1).max() < 2.0 * params.keypoints.eta_2


@pytest.mark.parametrize("smear_width", [9.0, 12.0])
def test_bridge_that_is_no_thread_is_rejected(params, smear_width):
    """The thread is missing over the stretch and a smear 3-4 thread widths wide lies across the
    gap. The rescue's hysteresis joins the thread's two pieces through it (used as the second
    pass, unchecked, it gives a thread), but the bridge is no thread-wide ridge followed by key
    points: the rescue is rejected and ``detect`` fails rather than return it."""
    curve, img, clicks = _gap_scene(smear_width=smear_width, smear_depth=0.4)
    rescue_h = params.binarize.rescue_hysteresis
    unchecked = detect(img, *clicks, params.replace(binarize__retry_hysteresis=rescue_h,
                                                    binarize__rescue_hysteresis=rescue_h)).left
    assert np.linalg.norm(unchecked.tip - curve[0]) < 1.5  # the same thread end, bridged to the grasp
    with pytest.raises(NotFoundError):
        detect(img, *clicks, params)


def _spiral_scene(fade: float, lo: float, hi: float):
    """A thread spiralling out from its tip (turns 63 px apart), the stretch ``lo``-``hi`` of it
    at ``fade`` of its contrast; the grasp click 12 px inside the outer turn at 85 % of the thread,
    so the inner turn passes 50 px from it. Returns the curve, the image, the clicks and the
    grasp's true place."""
    th = np.linspace(0.6 * np.pi, 4.0 * np.pi, 4000)
    curve = np.stack([400 + 10.0 * th * np.cos(th), 300 + 10.0 * th * np.sin(th)], 1)
    n = len(curve)
    full = render(curve, width=3.0, seed=5).astype(float)
    bg = render(curve, width=3.0, seed=5, depth=0.0).astype(float)  # the same background, no thread
    stretch = np.zeros(full.shape[:2], np.uint8)
    cv2.polylines(stretch, [np.round(curve[int(lo * n):int(hi * n)]).astype(np.int32).reshape(-1, 1, 2)], False, 1,
                  12)
    img = full.copy()
    img[stretch > 0] = (bg + fade * (full - bg))[stretch > 0]
    grasp = curve[int(0.85 * n)]
    inward = (np.array([400.0, 300.0]) - grasp) / np.linalg.norm(np.array([400.0, 300.0]) - grasp)
    clicks = (curve[0] + [15.0, -12.0], grasp + 12.0 * inward)
    return curve, np.clip(img, 0, 255).astype(np.uint8), clicks, grasp


@pytest.mark.parametrize("fade, lo, hi", [(0.6, 0.35, 0.5),   # a faded stretch: the outer turn its own piece
                                          (0.45, 0.4, 1.0)])  # the outer turn fainter: not in the first mask
def test_spiral_grasp_is_on_the_turn_nearest_the_grasp_click(params, fade, lo, hi):
    """The first pass's outline ends where the spiral fades, holding only the inner turn, 50 px
    from the grasp click; the outer turn 12 px from it is the thread the click designates. The
    retry pass joins it to the tip, and the grasp lands there, not on the inner turn."""
    curve, img, clicks, grasp = _spiral_scene(fade, lo, hi)
    off = detect(img, *clicks, params.replace(keypoints__nearer_ratio=0.0)).left  # without the check
    assert np.linalg.norm(off.grasp - grasp) > 40.0  # on the inner turn
    left = detect(img, *clicks, params).left
    assert np.linalg.norm(left.tip - curve[0]) < 1.5
    assert np.linalg.norm(left.grasp - grasp) < 3.0
    assert centreline_distance(left.keypoints, curve).max() < 1.5


def test_spiral_outer_turn_not_connected_to_the_tip_is_refused(params):
    """The spiral is missing over a long stretch (no pass bridges it): the grasp click's nearest
    thread, the outer turn, is not reachable from the tip, so ``detect`` refuses with that reason
    instead of answering on the inner turn."""
    curve, img, clicks, grasp = _spiral_scene(0.0, 0.35, 0.5)
    off = detect(img, *clicks, params.replace(keypoints__nearer_ratio=0.0)).left
    assert np.linalg.norm(off.grasp - grasp) > 40.0
    with pytest.raises(NotFoundError, match="nearest the grasp click"):
        detect(img, *clicks, params)
