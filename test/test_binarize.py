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

"""Binarisation before the contour layers: relative black-hat, threshold, band, mask cleaning."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, centreline_distance, render
from suture_perception.left import binarize as binarize_module
from suture_perception.pipeline import detect as detect_module
from suture_perception.left.binarize import binarize, clean_mask, darkness_image, well_composed
from suture_perception.left.channel import choose_channel, noise_contrast, remove_black_level
from suture_perception.left.darkness import ImageDarkness, darkness, gray_channel
from suture_perception.left.threshold import band_hysteresis, exposure_clipped, hysteresis, threshold_level
from suture_perception.pipeline.detect import detect
from suture_perception.errors import NotFoundError
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_darkness_is_a_contrast_ratio_unchanged_by_exposure():
    curve = arc()
    img = render(curve, width=3.0, noise=0.0)
    g = gray_channel(img, "max")
    bright = darkness(g, 15, 0.0).ratio((0, 0, 800, 600))
    dim = darkness((g * 0.3).astype(np.uint8), 15, 0.0).ratio((0, 0, 800, 600))
    on = np.round(curve[::50]).astype(int)
    np.testing.assert_allclose(dim[on[:, 1], on[:, 0]], bright[on[:, 1], on[:, 0]], atol=0.03)
    assert bright[on[:, 1], on[:, 0]].min() > 0.6          # the thread: ~80 % darker than around it
    assert np.median(bright) < 0.02                         # flat background: no response


def test_black_level_removal_restores_the_contrast_haze_takes(params):
    """Haze (``0.3 I + 120``) more than halves the ratio on the thread, below ``min_peak``; with the
    black level removed the thread is at least as dark relative to its surroundings as before."""
    curve = arc()
    img = render(curve, width=3.0, noise=0.0)
    on = np.round(curve[::50]).astype(int)

    def ratio(im):
        return darkness(gray_channel(im, "max"), 15, params.binarize.eps).ratio((0, 0, 800, 600))[on[:, 1], on[:, 0]]

    hazy = cv2.convertScaleAbs(img, alpha=0.3, beta=120)
    assert ratio(hazy).max() < params.binarize.min_peak < 0.5 * ratio(img).min()
    assert ratio(remove_black_level(hazy, params.binarize)).min() >= ratio(img).min()


def test_black_level_is_kept_on_a_clear_scene_with_a_wide_range(params):
    """A clear, bright scene (``1.2 I + 50``: its black level near 100, its white saturated) spans
    more than half its white level: its image is kept; the same scene in haze (``0.3 I + 120``,
    compressed under half its white level) loses its black level."""
    img = render(arc(), width=3.0, noise=0.0)
    bright = cv2.convertScaleAbs(img, alpha=1.2, beta=50)
    floor, white = np.percentile(bright.max(axis=2), [0.1, 99.9])
    assert floor > 90 and white - floor > params.binarize.haze_max_range * white
    assert remove_black_level(bright, params.binarize) is None
    assert remove_black_level(cv2.convertScaleAbs(img, alpha=0.3, beta=120), params.binarize) is not None


def test_plain_noise_stands_out_of_itself_alike_at_any_level_and_a_thread_far_more(params):
    """``noise_contrast`` of plain noise: about 5 whatever its sigma (under ``haze_min_snr``); a
    thread's contrast in grey levels is many times the noise beside it."""
    rng = np.random.default_rng(2)
    for sigma in (3.0, 8.0, 20.0):
        noise = np.clip(128 + rng.normal(0, sigma, (300, 300)), 0, 255).astype(np.uint8)
        level = noise_contrast(noise, (150, 150), params.binarize, params.ccic)
        assert 4.0 < level < 6.5 < params.binarize.haze_min_snr
    thread = noise_contrast(render(arc(), noise=4.0), arc()[0] + (25, 30), params.binarize, params.ccic)
    assert thread > 3 * params.binarize.haze_min_snr


def test_max_channel_keeps_a_red_vessel_bright_and_a_black_thread_dark():
    img = np.full((100, 100, 3), (150, 160, 200), np.uint8)
    cv2.line(img, (10, 30), (90, 30), (40, 40, 150), 3)     # dark red vessel (BGR)
    cv2.line(img, (10, 70), (90, 70), (30, 30, 30), 3)      # black thread
    r = darkness(gray_channel(img, "max"), 15, 8.0).ratio((0, 0, 100, 100))
    assert r[70, 50] > 0.7 and r[30, 50] < 0.3
    r_gray = darkness(gray_channel(img, "gray"), 15, 8.0).ratio((0, 0, 100, 100))
    assert r_gray[30, 50] > 0.4                             # luminance would pick the vessel up


def test_uint16_and_grey_images_give_the_same_ratio_as_uint8():
    img = render(arc(), width=3.0, seed=2)
    r8 = darkness(gray_channel(img, "max"), 15, 8.0).ratio((100, 200, 700, 450))
    img16 = img.astype(np.uint16) * 257
    r16 = darkness(gray_channel(img16, "max"), 15, 8.0).ratio((100, 200, 700, 450))
    np.testing.assert_allclose(r16, r8, atol=1e-3)
    grey = gray_channel(img, "max")
    np.testing.assert_array_equal(gray_channel(grey, "max"), grey)


def test_max_channel_is_taken_in_blocks_of_rows_exactly(params):
    # taller than one block of rows, odd sizes, uint8 and uint16, a view of a larger image, BGRA
    rng = np.random.default_rng(4)
    big = rng.integers(0, 256, (1031, 777, 3), dtype=np.uint8)
    for img in (big, big[5:1030, 3:700], big.astype(np.uint16) * 257, big[:1, :1]):
        np.testing.assert_array_equal(gray_channel(img, "max"), img.max(axis=2))
    np.testing.assert_array_equal(gray_channel(np.dstack([big, big[:, :, :1] // 2 + 128]), "max"), big.max(axis=2))
    # the half-resolution darkness starts from the 2x2 minimum of that channel
    r = ImageDarkness(big, params.binarize, (1, 2, 600, 1031))
    g = np.pad(big[2:1031, 1:600].max(axis=2), ((0, 1), (0, 1)), mode="edge")
    g2 = g.reshape(515, 2, 300, 2).min(axis=(1, 3))
    np.testing.assert_array_equal(r.coarse().diff, darkness(g2, params.binarize.kernel_px // 2 + 1, 0.0).diff)


def test_colour_channels_and_their_mirror_images():
    img = np.random.default_rng(3).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    for i, name in enumerate("bgr"):
        np.testing.assert_array_equal(gray_channel(img, name), img[..., i])
        np.testing.assert_array_equal(gray_channel(img, name, "bright"), 255 - img[..., i])
    np.testing.assert_array_equal(gray_channel(img, "auto"), img.max(axis=2))  # not resolved by detect: max


def _dyed_thread(colour) -> np.ndarray:
    """A 3 px thread of BGR ``colour`` along ``arc()`` on red tissue (BGR 150, 160, 200)."""
    img = np.full((600, 800, 3), (150, 160, 200), np.float32) + np.random.default_rng(1).normal(0, 3, (600, 800, 3))
    img = np.clip(img, 0, 255).astype(np.uint8)
    cv2.polylines(img, [np.round(arc()).astype(np.int32)], False, colour, 3, cv2.LINE_AA)
    return img


@pytest.mark.parametrize("colour, channel", [((190, 110, 30), "r"), ((175, 50, 130), "g"), ((80, 150, 40), "r")])
def test_auto_channel_finds_a_dyed_thread_that_max_misses(params, colour, channel):
    # blue, violet, green on red tissue: bright in B or G (so in max), dark in R or G
    img = _dyed_thread(colour)
    curve = arc()
    tip, grasp = curve[0] + (25, 30), curve[1200] + (0, 30)
    auto = params.replace(binarize__channel="auto")
    assert choose_channel(img, tip, auto.binarize, auto.ccic) == channel
    # too little contrast in max, without the black level repeat (the flat red tissue's range looks hazy)
    plain_max = params.replace(binarize__channel="max", binarize__min_peak=0.4, binarize__haze_percentile=0.0)
    with pytest.raises(NotFoundError):
        detect(img, tip, grasp, plain_max)
    res = detect(img, tip, grasp, auto.replace(binarize__min_peak=0.4))
    assert np.linalg.norm(res.left.tip - curve[0]) < 3.0
    assert centreline_distance(res.left.grasp, curve).max() < 1.0


def test_auto_channel_keeps_max_for_a_dark_thread_and_a_mono_image(params):
    auto = params.replace(binarize__channel="auto")
    img = render(arc(), width=3.0)
    tip = arc()[0] + (25, 30)
    assert choose_channel(img, tip, auto.binarize, auto.ccic) == "max"
    grey = cv2.cvtColor(_dyed_thread((190, 110, 30)), cv2.COLOR_BGR2GRAY)
    assert choose_channel(grey, tip, auto.binarize, auto.ccic) == "max"


def test_auto_channel_leaves_out_a_channel_that_clips_far_less_than_max(params):
    # over-exposed tissue: G and R clipped at 255, B not (with its texture); a thread darker in B.
    # B beats max by far, but it would show the texture that max clips away: max is kept
    rng = np.random.default_rng(5)
    img = np.full((600, 800, 3), 255, np.uint8)
    img[..., 0] = np.clip(200 + rng.normal(0, 6, (600, 800)), 0, 255).astype(np.uint8)
    cv2.polylines(img, [np.round(arc()).astype(np.int32)], False, (40, 120, 120), 3, cv2.LINE_AA)
    tip = arc()[0] + (25, 30)
    auto = params.replace(binarize__channel="auto")
    assert choose_channel(img, tip, auto.binarize, auto.ccic) == "max"
    assert choose_channel(img, tip, auto.replace(binarize__auto_clip_gap=1.0).binarize, auto.ccic) == "b"
    # every channel clipped alike (a white background): the colour channel with the contrast wins
    white = np.full((600, 800, 3), 255, np.uint8)
    cv2.polylines(white, [np.round(arc()).astype(np.int32)], False, (190, 110, 30), 3, cv2.LINE_AA)
    assert choose_channel(white, tip, auto.binarize, auto.ccic) == "r"


def test_auto_channel_that_finds_no_thread_gives_way_to_max(params, monkeypatch):
    # a dark thread on tissue whose B is as dark as the thread: no thread in B, one in max
    img = np.full((600, 800, 3), (40, 200, 200), np.uint8)
    cv2.polylines(img, [np.round(arc()).astype(np.int32)], False, (40, 40, 40), 3, cv2.LINE_AA)
    curve = arc()
    tip, grasp = curve[0] + (25, 30), curve[1200] + (0, 30)
    with pytest.raises(NotFoundError):
        detect(img, tip, grasp, params.replace(binarize__channel="b"))
    # as if the statistic chose B (and no other colour channel came near it)
    monkeypatch.setattr(detect_module, "choose_channel", lambda *a, ranked=False: ["b", "max"] if ranked else "b")
    res = detect(img, tip, grasp, params.replace(binarize__channel="auto"))
    assert np.linalg.norm(res.left.tip - curve[0]) < 3.0
    assert centreline_distance(res.left.grasp, curve).max() < 1.0


def test_texture_at_the_clicks_is_no_thread(params):
    # a dense dark weave (a line every 5 px both ways): its mask covers far more of the tip click's
    # box and of the band than a thread's could; without the limit its pieces go on to the contour stages
    img = np.full((600, 800, 3), 200, np.uint8)
    img[::5, :] = 60
    img[:, ::5] = 60
    with pytest.raises(NotFoundError, match="texture"):
        detect(img, (400, 300), (450, 330), params)
    r = darkness_image(img, params.binarize)
    with pytest.raises(NotFoundError, match="tip click's box"):  # the coarse stage already
        binarize_module.band_extent(r, params.binarize, params.ccic, params.keypoints, (400, 300), (450, 330))
    loose = params.replace(binarize__max_mask_share=1.0)
    t, floor, box = binarize_module.band_extent(r, loose.binarize, loose.ccic, loose.keypoints, (400, 300), (450, 330))
    with pytest.raises(NotFoundError, match="of the band"):     # and the fine stage
        binarize_module.band_mask(r, params.binarize, params.contour, t, floor, box)
    assert binarize_module.band_mask(r, loose.binarize, loose.contour, t, floor, box).mask.mean() > 0.5
    # a straight thread as wide as the working scale keeps (12 px) covers little of its band,
    # and under a tenth of the tip click's box in the coarse stage
    line = np.column_stack([np.linspace(100, 700, 1200), np.full(1200, 300.0)])
    thread = render(line, width=12.0)
    clicks = line[0] + (20, 15), line[900] + (0, 15)
    strict = params.replace(binarize__max_mask_share=0.1).binarize
    binarize_module.band_extent(darkness_image(thread, params.binarize), strict, params.ccic, params.keypoints, *clicks)
    band = binarize(thread, params.binarize, params.contour, params.ccic, params.keypoints, *clicks)
    assert 0.02 < band.mask.mean() < 0.1


def test_threshold_is_a_fraction_of_the_thread_contrast(params):
    img = render(arc(), width=4.0, noise=2.0)
    r = darkness_image(img, params.binarize)
    t, floor = threshold_level(r, (50, 200, 250, 400), params.binarize)
    # the thread is 80 % darker than around it; the threshold is threshold_frac of that
    assert t == pytest.approx(params.binarize.threshold_frac * 0.8, abs=0.03)
    assert floor == pytest.approx(params.binarize.floor_frac * 0.8, abs=0.03)
    with pytest.raises(NotFoundError):   # a box of plain background: no thread contrast
        threshold_level(r, (600, 500, 780, 590), params.binarize)


def test_local_threshold_follows_a_fading_thread_but_drops_a_faint_shadow(params):
    img = np.full((200, 400, 3), 200, np.uint8)
    fade = np.linspace(40, 100, 300)                        # thread contrast fades from 80 % to 50 %
    for k, x in enumerate(range(50, 350)):
        img[99:102, x] = int(fade[k])
    img[104:110, 60:120] = 150                              # a soft shadow right beside the dark end
    band = binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, (60, 80), (300, 120))
    m = band.mask
    s = band.scale
    cols = (np.arange(55, 345) - band.x0) * s
    assert m[(100 - band.y0) * s, cols].all()               # the whole thread, faint end included
    assert not m[(108 - band.y0) * s, (np.arange(70, 110) - band.x0) * s].any()   # no shadow


def test_band_mask_width_and_mid_line_match_the_thread(params):
    curve = arc()
    img = render(curve, width=4.0, seed=5)
    band = binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, curve[0] + [25, -20],
                    curve[1200] + [0, 30])
    assert band.scale == params.contour.upsample
    x0, y0, x1, y1 = band.box
    assert x0 <= 150 and x1 >= 650                      # the band follows the whole thread
    ys, xs = np.nonzero(band.mask)
    pts = band.to_original(np.stack([xs, ys], 1))
    d = centreline_distance(pts, curve)
    assert d.max() < 4.0 / 2 + 1.5                     # nothing but the thread (+ one grown pixel)
    # area / length ~ mask width: the threshold width plus the 1-upsampled-pixel growth per side
    width = len(xs) / band.scale ** 2 / 560.0
    assert 3.5 < width < 5.5


def test_band_of_an_even_cornered_view_is_the_whole_image_band(params):
    # binarize = band_mask(band_extent); on a view (crop) whose corner is on even pixels the
    # half-resolution blocks are those of the whole image, so a band inside it is the same
    from suture_perception.left.binarize import band_extent, band_mask
    curve = arc()
    img = render(curve, width=4.0, seed=5)
    tip, grasp = curve[0] + [25, -20], curve[1200] + [0, 30]
    whole = binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, tip, grasp)
    corner = np.array([whole.x0 - 40, whole.y0 - 30]) // 2 * 2
    view = darkness_image(img, params.binarize).view((*corner, whole.box[2] + 40, whole.box[3] + 30))
    t, floor, box = band_extent(view, params.binarize, params.ccic, params.keypoints, tip - corner, grasp - corner)
    band = band_mask(view, params.binarize, params.contour, t, floor, box)
    assert (band.x0 + corner[0], band.y0 + corner[1]) == (whole.x0, whole.y0) and band.threshold == whole.threshold
    np.testing.assert_array_equal(band.darkness, whole.darkness)
    np.testing.assert_array_equal(band.mask, whole.mask)


def test_band_to_original_maps_pixel_centres():
    from suture_perception.left.binarize import Band
    b = Band(mask=np.zeros((20, 20), np.uint8), darkness=np.zeros((10, 10), np.float32), x0=100, y0=50,
             scale=2, threshold=0.3)
    np.testing.assert_allclose(b.to_original([[0, 0], [1, 1], [19, 3]]), [[99.75, 49.75], [100.25, 50.25],
                                                                          [109.25, 51.25]])


def test_clean_mask_fills_small_holes_keeps_loops_and_drops_specks():
    m = np.zeros((100, 100), np.uint8)
    cv2.rectangle(m, (10, 10), (40, 20), 1, -1)
    m[14:16, 20:22] = 0                                   # highlight hole, 4 px
    cv2.circle(m, (70, 60), 20, 1, 4)                     # a loop: big hole
    m[90, 10] = m[91, 11] = 1                             # speck
    out = clean_mask(m.copy(), max_hole_area=40, min_blob_area=12)
    assert out[14:16, 20:22].all()
    assert out[60, 70] == 0
    assert out[90, 10] == 0 and out[91, 11] == 0


def test_well_composed_joins_diagonal_contacts():
    m = np.zeros((6, 6), np.uint8)
    m[1:3, 1:3] = 1
    m[3:5, 3:5] = 1                                       # touches only at a corner
    well_composed(m)
    a, b, c, d = m[:-1, :-1], m[:-1, 1:], m[1:, :-1], m[1:, 1:]
    assert not (a & d & (1 - b) & (1 - c)).any() and not (b & c & (1 - a) & (1 - d)).any()
    assert cv2.connectedComponents(m, connectivity=4)[0] == 2


def test_well_composed_fixes_both_diagonals_anywhere_and_only_adds_pixels():
    rng = np.random.default_rng(7)
    for _ in range(5):
        m = (rng.random((120, 90)) < 0.15).astype(np.uint8)
        out = well_composed(m.copy(), max_passes=50)
        a, b, c, d = out[:-1, :-1], out[:-1, 1:], out[1:, :-1], out[1:, 1:]
        assert not (a & d & (1 - b) & (1 - c)).any() and not (b & c & (1 - a) & (1 - d)).any()
        assert (out >= m).all() and set(np.unique(out)) <= {0, 1}


def test_blank_image_has_no_thread(params):
    img = np.full((300, 400, 3), 120, np.uint8)
    with pytest.raises(NotFoundError):
        binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, (200, 150), (250, 200))


def test_band_of_a_box_inside_a_dark_piece_uses_labels(params):
    from suture_perception.left.binarize import select_band
    m = np.zeros((400, 400), np.uint8)                   # sparse (1 %): outlines first
    m[10:50, 10:50] = 1                                  # a box inside the piece, away from its outline
    m[5, 395] = 1                                        # a speck elsewhere
    sparse = params.binarize.outline_density
    assert select_band(m, [(40, 40, 60, 60)], 4, (800, 800), sparse) == (16, 16, 104, 104)
    assert select_band(m, [(788, 8, 794, 14)], 4, (800, 800), sparse) == (784, 4, 798, 18)
    with pytest.raises(NotFoundError):
        select_band(m, [(0, 790, 10, 800)], 4, (800, 800), sparse)


def test_band_of_a_dense_mask_is_labelled_with_the_same_result():
    """Clutter (a mask denser than ``binarize.outline_density``) is labelled instead of outlined: same boxes."""
    from suture_perception.left.binarize import select_band
    rng = np.random.default_rng(3)
    m = (rng.random((300, 400)) < 0.04).astype(np.uint8)   # specks, 4 % of the mask
    m[150, 20:380] = 1                                       # a line through them
    m[30:90, 300:360] = 1                                    # a piece holding a box away from its outline
    boxes = [[(100, 280, 140, 320)], [(620, 100, 660, 140)], [(5, 5, 9, 9)],
             [(100, 280, 140, 320), (640, 500, 700, 560)]]
    for dense in (False, True):
        got = []
        for b in boxes:
            try:
                got.append(select_band(m, b, 4, (600, 800), 0.0 if dense else 1.0))
            except NotFoundError:
                got.append(None)
        if not dense:
            expected = got
    assert got == expected
    assert expected[0][0] <= 36 and expected[0][2] >= 764        # the band spans the line (and what it touches)
    assert None not in expected[:2]


def test_hysteresis_keeps_pixels_joined_to_the_mask_and_drops_detached_ones():
    q = np.zeros((9, 30), np.float32)
    q[4, 2:10] = 1.5                                        # the thread
    q[4, 10:18] = 0.8                                       # a stretch of lower contrast (highlight)
    q[4, 18:28] = 1.5                                       # the thread again
    q[7, 5:12] = 0.9                                        # something faint, not touching it
    assert hysteresis(q, 1.0) is q          # 1 = off
    out = hysteresis(q, 0.75)
    assert (out[4, 2:28] > 1.0).all()                       # the dip is bridged
    np.testing.assert_array_equal(out[7], q[7])             # detached faint pixels unchanged
    assert not (hysteresis(q, 0.85)[4, 10:18] > 1.0).any()  # dip below the low level


def test_retry_hysteresis_joins_a_thread_cut_by_a_low_contrast_stretch(params):
    img = np.full((200, 400, 3), 200, np.uint8)
    img[99:102, 50:350] = 40                                # a thread 80 % darker than the background
    img[99:102, 180:220] = 100                              # a stretch of 50 % contrast (highlight)
    tip, grasp = (60, 80), (300, 120)
    s = params.contour.upsample

    def row(band):
        return band.mask[(100 - band.y0) * s, (np.arange(55, 345) - band.x0) * s]
    textured = params.replace(binarize__plain_hysteresis=1.0)  # as on texture: no plain-background hysteresis
    first = binarize(img, textured.binarize, textured.contour, textured.ccic, textured.keypoints, tip, grasp)
    assert not row(first).all()                                                 # the first pass: cut
    retry = textured.replace(binarize__hysteresis=params.binarize.retry_hysteresis)
    again = binarize(img, retry.binarize, retry.contour, retry.ccic, retry.keypoints, tip, grasp)
    assert row(again).all()                                                     # with hysteresis: continuous


def test_plain_background_hysteresis_follows_texture(params):
    """On a plain background the first pass already joins a thread across a low-contrast stretch
    (binarize.plain_hysteresis); on texture whose darkness reaches a third of the threshold it
    does not (the hysteresis would join the texture)."""
    img = np.full((200, 400, 3), 200, np.uint8)
    img[99:102, 50:350] = 40
    img[99:102, 180:220] = 100
    tip, grasp = (60, 80), (300, 120)
    s = params.contour.upsample

    def row(band):
        return band.mask[(100 - band.y0) * s, (np.arange(55, 345) - band.x0) * s]
    assert row(binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, tip, grasp)).all()
    rng = np.random.default_rng(0)
    spots = cv2.GaussianBlur(rng.normal(0.0, 60.0, (200, 400)).astype(np.float32), (0, 0), 1.5)
    tex = np.clip(img.astype(np.float32) + spots[..., None], 0, 255).astype(np.uint8)
    tex[99:102, 50:350] = img[99:102, 50:350]
    band = binarize(tex, params.binarize, params.contour, params.ccic, params.keypoints, tip, grasp)
    assert band_hysteresis(band.darkness, band.threshold, params.binarize) == params.binarize.hysteresis


def _thread_with_shadow(background: np.ndarray) -> np.ndarray:
    """A dark thread along row 100 and, beside it, a fainter line (a lifted stretch's shadow) joined
    to it at both ends, on ``background`` (200 x 400 x 3)."""
    img = background.copy()
    img[99:102, 50:350] = 40
    img[106:108, 120:280] = (150, 150, 150)
    img[101:107, 118:121] = (150, 150, 150)
    img[101:107, 279:282] = (150, 150, 150)
    return img


def test_exposure_clipped_tissue_is_not_a_plain_background(params):
    """Over-exposed tissue (red clipped at 255, texture left in green and blue) is as flat as a
    white background in the max channel; the plain-background hysteresis joins the faint line to
    the thread on white but not on the clipped tissue, whose texture the clipping hid
    (threshold.exposure_clipped)."""
    rng = np.random.default_rng(1)
    white = np.full((200, 400, 3), 255, np.uint8)
    tissue = white.copy()
    spots = cv2.GaussianBlur(rng.normal(0.0, 40.0, (200, 400)).astype(np.float32), (0, 0), 2.0)
    tissue[..., :2] = np.clip(170.0 + spots[..., None], 0, 255).astype(np.uint8)
    tip, grasp = (60, 80), (300, 120)
    s = params.contour.upsample
    for background, joined in ((white, True), (tissue, False)):
        img = _thread_with_shadow(background)
        band = binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, tip, grasp)
        level = band_hysteresis(band.darkness, band.threshold, params.binarize,
                                lambda: exposure_clipped(img, band.box, params.binarize))
        assert level == (params.binarize.plain_hysteresis if joined else params.binarize.hysteresis)
        shadow = band.mask[(106 - band.y0) * s, (np.arange(140, 260) - band.x0) * s]
        assert shadow.all() == joined
    grey = np.full((50, 50), 255, np.uint8)
    assert exposure_clipped(grey, (0, 0, 50, 50), params.binarize) is None  # no colour: no hint
