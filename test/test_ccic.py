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

"""CCIC (Algorithm 2): Eq. 5 tips, Eq. 6 penalty, Eq. 7 selection, closure and the centreline tip."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, outline
from suture_perception.left import ccic, ccic_tip
from suture_perception.geometry import polyline
from suture_perception.left.contour import three_layer_contour, trace_contours
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def _contours(mask: np.ndarray) -> list[np.ndarray]:
    return [c.astype(float) for c in trace_contours(three_layer_contour(mask), 8)]


def test_angle_change_eq5_at_a_right_angle():
    pts = np.vstack([np.stack([np.arange(0, 20.0), np.zeros(20)], 1),
                     np.stack([np.full(20, 20.0), np.arange(0, 20.0)], 1)])
    ang = np.degrees(ccic.angle_change(pts, 8.0))
    k = int(np.nanargmax(ang))
    assert abs(ang[k] - 90.0) < 1e-6 and np.allclose(pts[k], [20, 0])
    assert np.isnan(ang[:7]).all() and np.nanmin(ang) == 0.0
    signed = ccic.angle_change(pts, 8.0, signed=True)
    assert np.nanmax(signed) > 0 > np.nanmin(-signed)     # x -> y turn is positive


def test_median_is_numpys():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 16, 17, 40):
        for values in (rng.random(n) * 30.0, np.round(rng.random(n) * 4.0), rng.random(n).astype(np.float32)):
            assert ccic_tip.median(values) == float(np.median(values))


def test_runs_inside_are_the_cyclic_runs():
    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 40):
        for inside in (rng.random(n) < 0.6, np.ones(n, bool), np.zeros(n, bool)):
            runs = ccic._runs_inside(inside)
            # every inside index once, each run consecutive (cyclically) and bounded by outside points
            got = np.concatenate(runs) if runs else np.zeros(0, int)
            assert sorted(got.tolist()) == np.flatnonzero(inside).tolist()
            for r in runs:
                assert np.all(np.diff(r) % n == 1)
                if not inside.all():
                    assert not inside[(r[0] - 1) % n] and not inside[(r[-1] + 1) % n]


def test_nearest_distance_is_nearests():
    rng = np.random.default_rng(6)
    a, b = np.round(rng.random((30, 2)) * 20.0, 1), np.round(rng.random((50, 2)) * 20.0, 1)
    d, j = ccic_tip._nearest(a, b)
    assert np.array_equal(ccic_tip._nearest_distance(a, b), d)
    assert np.array_equal(d, np.linalg.norm(a - b[j], axis=1))


def test_penalty_eq6():
    assert ccic.penalty(10.0, 20.0, 100.0, 10.0, 0.05, 200.0) == pytest.approx(1.0 + 1.0 + 2.0)


def test_sharpest_corner_is_the_candidate_tip(params):
    m = np.zeros((200, 200), np.uint8)
    tri = np.array([[20, 60], [20, 140], [150, 100]], np.int32)   # acute corner at (150, 100)
    cv2.fillPoly(m, [tri], 1)
    cands = ccic.roi_candidates(_contours(m), (0, 0, 200, 200), np.array([140.0, 100.0]), params.ccic, 1)
    cs = _contours(m)
    corners = sorted(cands, key=lambda c: -c.angle)
    assert len(corners) == 3                                          # one hypothesis per corner
    assert np.linalg.norm(cs[0][corners[0].tip_index] - [150, 100]) < 3.0   # the sharpest first
    assert corners[0].angle > 120 > corners[1].angle
    assert ccic.select_candidate(cands).tip_index == corners[0].tip_index


def _thread_mask(shape, start, end, width):
    m = np.zeros(shape, np.uint8)
    cv2.line(m, start, end, 1, width)
    return m


def test_wide_shadow_loses_by_d1(params):
    m = _thread_mask((300, 300), (150, 150), (150, 299), 4)           # thread ending at (150, 150)
    cv2.rectangle(m, (20, 60), (110, 299), 1, -1)                     # 90 px wide shadow, corner near click
    click = np.array([120.0, 120.0])
    cands = ccic.roi_candidates(_contours(m), (20, 20, 220, 220), click, params.ccic, 1)
    best = ccic.select_candidate(cands)
    assert best is not None and best.d1 < 8.0
    cs = _contours(m)
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [150, 150]) < 3.0
    shadow = [c for c in cands if c.contour != best.contour]
    assert shadow and min(c.d1 for c in shadow) > 20.0


def test_contour_boxes_skip_only_contours_outside_the_roi(params):
    # many small pieces (texture) and two threads: the box test gives the same candidates for any RoI
    rng = np.random.default_rng(2)
    m = _thread_mask((300, 400), (100, 120), (100, 299), 4) | _thread_mask((300, 400), (250, 40), (390, 200), 5)
    for x, y in rng.integers(0, (400, 300), (60, 2)):
        cv2.circle(m, (int(x), int(y)), int(rng.integers(2, 6)), 1, -1)
    cs = _contours(m)
    boxes = ccic.contour_boxes(cs)
    np.testing.assert_array_equal(boxes, [[*c.min(axis=0), *c.max(axis=0)] for c in cs])
    for roi in ((0, 0, 400, 300), (60, 80, 260, 280), (240, 30, 300, 90), (0, 0, 5, 5)):
        click = np.array([(roi[0] + roi[2]) / 2.0, (roi[1] + roi[3]) / 2.0])
        got, all_ = (ccic.roi_candidates(cs, roi, click, params.ccic, 1, b) for b in (boxes, None))
        key = [(c.contour, c.tip_index, c.penalty, c.valid, c.indices.tolist()) for c in all_]
        assert [(c.contour, c.tip_index, c.penalty, c.valid, c.indices.tolist()) for c in got] == key
        assert roi[2] < 10 or key  # the RoIs other than the empty corner hold candidates
    assert len(ccic.contour_boxes([])) == 0


def test_near_tip_beats_far_tip(params):
    m = _thread_mask((300, 300), (100, 120), (100, 299), 4)
    m |= _thread_mask((300, 300), (200, 200), (200, 299), 4)
    click = np.array([110.0, 130.0])
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (10, 30, 290, 299), click, params.ccic, 1))
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [100, 120]) < 3.0


def test_lint_speck_loses_to_the_thread_end(params):
    m = _thread_mask((300, 300), (150, 150), (150, 299), 4)
    m |= _thread_mask((300, 300), (120, 120), (128, 124), 2)        # a short fibre right at the click
    click = np.array([122.0, 120.0])
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (22, 20, 222, 220), click, params.ccic, 1))
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [150, 150]) < 3.0


def test_nothing_tip_like_gives_no_candidate(params):
    m = _thread_mask((300, 300), (0, 150), (299, 150), 4)           # thread crossing the RoI, no end
    best = ccic.select_candidate(ccic.roi_candidates(_contours(m), (50, 50, 250, 250), np.array([150.0, 130.0]),
                                                     params.ccic, 1))
    assert best is None


def test_closure_starts_and_ends_at_the_tip():
    ring = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 1], [0, 1]], float)
    closed = ccic.close_from_tip(ring, 3)
    np.testing.assert_array_equal(closed[0], ring[3])
    np.testing.assert_array_equal(closed[-1], ring[2])
    assert len(closed) == len(ring)


@pytest.mark.parametrize("width", [2.5, 4.0, 8.0])
def test_centreline_tip_is_half_a_width_behind_the_contour_tip(width):
    curve = arc()
    ring = outline(curve, width)
    tip, w, axis = ccic_tip.centreline_tip(ring, scale=10 ** 6, tip_offset=0.5)   # exact outline: no pixel offsets
    assert np.linalg.norm(tip - curve[0]) < 0.35
    assert abs(w - width) < 0.1
    t0 = curve[0] - curve[20]
    assert np.dot(axis, t0 / np.linalg.norm(t0)) > 0.99
    # the outline's arc length passed in (as ``Rings`` holds it) gives the same result, bit for bit
    again = ccic_tip.centreline_tip(ring, 10 ** 6, 0.5, 0.5, polyline.arc_length(ring))
    for a, b in zip(again, ccic_tip.centreline_tip(ring, 10 ** 6, 0.5, 0.5)):
        np.testing.assert_array_equal(a, b)


def test_blob_inside_the_roi_is_scored_by_its_width(params):
    """Eq. 6's d_1 of an outline wholly inside the RoI is its width at the tip, not 0: a short
    wide dark piece (a vessel) right at the click loses to the thread end leaving the RoI."""
    m = _thread_mask((300, 300), (150, 160), (150, 299), 4)          # thread ending at (150, 160)
    cv2.line(m, (95, 95), (135, 125), 1, 13)                          # 13 px wide blob, all inside
    click = np.array([128.0, 125.0])
    cs = _contours(m)
    cands = ccic.roi_candidates(cs, (28, 25, 228, 225), click, params.ccic, 1)
    blob = [c for c in cands if np.all(cs[c.contour][:, 0] < 145)]
    assert blob and min(c.d1 for c in blob) > 8.0
    best = ccic.select_candidate(cands)
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [150, 158]) < 3.0


@pytest.mark.parametrize("ratio, near", [(0.5, True), (0.0, False)])
def test_frayed_fibre_is_not_the_tip(params, ratio, near):
    """A thin fibre sticking 18 px out of a 7 px thread: with ``fibre_ratio`` the tip is where the
    full-width thread ends; without it, the fibre's point is taken (the paper's sharpest point)."""
    m = _thread_mask((300, 300), (150, 150), (150, 299), 7)           # round end, centreline end (150, 150)
    cv2.line(m, (151, 149), (157, 132), 1, 2)                         # the fibre
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (50, 50, 250, 250), np.array([140.0, 130.0]), params.ccic, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    assert np.linalg.norm(closed[0] - [157, 132]) < 3.0               # Eq. 5: the fibre's point is sharpest
    tip, width, _ = ccic_tip.centreline_tip(closed, 1, params.ccic.tip_offset, ratio)
    assert (np.linalg.norm(tip - [150, 150]) < 2.0) == near
    assert (abs(width - 7.0) < 1.5) == near                           # the fibre's width is no thread width


@pytest.mark.parametrize("body, near", [((9.0, 8.0), True), ((0.0, 0.0), False)])
def test_fibre_bundle_longer_than_four_widths_is_not_the_tip(params, body, near):
    """Two fibres laid side by side stick 45 px out of a 9 px thread: the bundle (4 px) is wider
    than a fibre and longer than four of its own widths, so against the width at the tip it looks
    like the thread; against the body's width (``body``: the working scale's estimate) and followed
    eight body widths, it is a fibre and the tip is where the body ends."""
    m = _thread_mask((300, 300), (150, 150), (150, 299), 9)           # body end (150, 150)
    cv2.line(m, (149, 152), (147, 105), 1, 2)
    cv2.line(m, (151, 152), (151, 105), 1, 2)                         # a 4-5 px bundle up to y = 105
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (50, 50, 250, 250), np.array([150.0, 110.0]), params.ccic, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    assert closed[0][1] < 110.0                                       # the outline's apex is the bundle's end
    tip, width, _ = ccic_tip.centreline_tip(closed, 1, params.ccic.tip_offset, params.ccic.fibre_ratio, body=body)
    assert (np.linalg.norm(tip - [150, 150]) < 3.0) == near
    assert (abs(width - 9.0) < 1.5) == near


def _fanned_end(width: int, fan: float, fibre: float) -> np.ndarray:
    """A ``width`` px thread ending (round) at (150, 150), going down; out of its end a wedge of fibres
    fanning in (0.9 of its width at the end, to a point ``fan`` widths beyond it) and a 2 px fibre on
    from the wedge's point, ``fibre`` widths long."""
    m = _thread_mask((300, 300), (150, 150), (150, 299), width)
    half, apex = 0.45 * width, 150.0 - fan * width
    cv2.fillPoly(m, [np.round([[150 - half, 151], [150 + half, 151], [150, apex]]).astype(np.int32)], 1)
    cv2.line(m, (150, int(apex) + 1), (151, int(apex - fibre * width)), 1, 2)
    return m


@pytest.mark.parametrize("width, share, near", [(5, None, True), (9, None, True), (16, None, True),
                                                (9, 0.0, False), (16, 0.0, False)])
def test_fibres_fanning_out_of_the_end_are_not_the_thread(params, width, share, near):
    """A frayed end whose fibres fan in a wedge out of the thread's end (the outline widening gradually from
    the fibre to the thread): the tip is where the outline reaches ``ccic.fibre_body_share`` of the body's
    width (the full-width thread), at any width; with the share off, where the fibre ends - out on the wedge,
    over half a width beyond the thread's end (at 9 and 16 px; a 5 px thread's wedge is too short to tell)."""
    cs = _contours(_fanned_end(width, 3.5, 1.0))
    best = ccic.select_candidate(ccic.roi_candidates(cs, (50, 20, 250, 220), np.array([145.0, 110.0]), params.ccic, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    assert closed[0][1] < 150.0 - 4.0 * width                        # the outline's apex is the fibre's point
    # the body's width as the working scale estimates it (``ccic.body_width_px``)
    cfg = params.replace(ccic__body_width_px=float(width),
                         **({} if share is None else {"ccic__fibre_body_share": share})).ccic
    tip, found_width, _ = ccic_tip.centreline_tip(closed, 1, cfg.tip_offset, cfg.fibre_ratio,
                                                  body=ccic_tip.body_of(cfg))
    off = float(np.linalg.norm(tip - [150, 150]))
    assert (off < 0.35 * width + 1.0) == near, off
    assert near or off > 0.6 * width
    assert not near or abs(found_width - width) < 0.25 * width + 1.0


def test_body_share_leaves_a_plain_end_alone(params):
    """Without a fibre the share changes nothing: a plain round end's tip is the same with and without it."""
    cs = _contours(_thread_mask((300, 300), (150, 150), (150, 299), 7))
    best = ccic.select_candidate(ccic.roi_candidates(cs, (50, 50, 250, 250), np.array([150.0, 130.0]), params.ccic, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    on = ccic_tip.centreline_tip(closed, 1, params.ccic.tip_offset, params.ccic.fibre_ratio, body=(0.0, 8.0, 0.85))
    off = ccic_tip.centreline_tip(closed, 1, params.ccic.tip_offset, params.ccic.fibre_ratio, body=(0.0, 8.0, 0.0))
    for a, b in zip(on, off):
        np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(on[0] - [150, 150]) < 2.0


@pytest.mark.parametrize("p_4, dark_wins", [(None, True), (0.0, False)])
def test_pale_candidate_loses_by_contrast(params, p_4, dark_wins):
    """``with_contrast``: a pale end (a vessel, r = 0.4) right at the click against the thread's
    end (r = 0.8) 30 px away; Eq. 6 alone takes the pale one, the contrast term the thread."""
    pale = _thread_mask((300, 300), (120, 120), (120, 299), 4)
    dark = _thread_mask((300, 300), (170, 100), (170, 299), 4)
    darkness = (0.4 * pale + 0.8 * dark).astype(np.float32)
    cs = _contours(pale | dark)
    click = np.array([122.0, 118.0])
    p = params if p_4 is None else params.replace(ccic__p_4=p_4)
    cands = [c for c in ccic.roi_candidates(cs, (22, 18, 222, 218), click, p.ccic, 1) if c.valid]
    cands = ccic.with_contrast(cands, cs, darkness, (0.0, 0.0), 0.8, p.ccic)
    best = ccic.select_candidate(cands)
    assert best.contrast == pytest.approx(1.0 if dark_wins else 0.5, abs=0.05)
    assert (np.linalg.norm(cs[best.contour][best.tip_index] - [170, 100]) < 3.0) == dark_wins
