"""CCIC (Algorithm 2): Eq. 5 tips, Eq. 6 penalty, Eq. 7 selection, closure and the centreline tip."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, outline
from suture_perception import ccic
from suture_perception.contour import three_layer_contour, trace_contours
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def _contours(mask: np.ndarray) -> list[np.ndarray]:
    return [c.astype(float) for c in trace_contours(three_layer_contour(mask))]


def test_angle_change_eq5_at_a_right_angle():
    pts = np.vstack([np.stack([np.arange(0, 20.0), np.zeros(20)], 1), np.stack([np.full(20, 20.0), np.arange(0, 20.0)], 1)])
    ang = np.degrees(ccic.angle_change(pts, 8.0))
    k = int(np.nanargmax(ang))
    assert abs(ang[k] - 90.0) < 1e-6 and np.allclose(pts[k], [20, 0])
    assert np.isnan(ang[:7]).all() and np.nanmin(ang) == 0.0
    signed = ccic.angle_change(pts, 8.0, signed=True)
    assert np.nanmax(signed) > 0 > np.nanmin(-signed)     # x -> y turn is positive


def test_penalty_eq6():
    assert ccic.penalty(10.0, 20.0, 100.0, 10.0, 0.05, 200.0) == pytest.approx(1.0 + 1.0 + 2.0)


def test_sharpest_corner_is_the_candidate_tip(params):
    m = np.zeros((200, 200), np.uint8)
    tri = np.array([[20, 60], [20, 140], [150, 100]], np.int32)   # acute corner at (150, 100)
    cv2.fillPoly(m, [tri], 1)
    cands = ccic.roi_candidates(_contours(m), (0, 0, 200, 200), np.array([140.0, 100.0]), params, 1)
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
    cands = ccic.roi_candidates(_contours(m), (20, 20, 220, 220), click, params, 1)
    best = ccic.select_candidate(cands)
    assert best is not None and best.d1 < 8.0
    cs = _contours(m)
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [150, 150]) < 3.0
    shadow = [c for c in cands if c.contour != best.contour]
    assert shadow and min(c.d1 for c in shadow) > 20.0


def test_near_tip_beats_far_tip(params):
    m = _thread_mask((300, 300), (100, 120), (100, 299), 4)
    m |= _thread_mask((300, 300), (200, 200), (200, 299), 4)
    click = np.array([110.0, 130.0])
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (10, 30, 290, 299), click, params, 1))
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [100, 120]) < 3.0


def test_lint_speck_loses_to_the_thread_end(params):
    m = _thread_mask((300, 300), (150, 150), (150, 299), 4)
    m |= _thread_mask((300, 300), (120, 120), (128, 124), 2)        # a short fibre right at the click
    click = np.array([122.0, 120.0])
    cs = _contours(m)
    best = ccic.select_candidate(ccic.roi_candidates(cs, (22, 20, 222, 220), click, params, 1))
    assert np.linalg.norm(cs[best.contour][best.tip_index] - [150, 150]) < 3.0


def test_nothing_tip_like_gives_no_candidate(params):
    m = _thread_mask((300, 300), (0, 150), (299, 150), 4)           # thread crossing the RoI, no end
    best = ccic.select_candidate(ccic.roi_candidates(_contours(m), (50, 50, 250, 250), np.array([150.0, 130.0]),
                                                     params, 1))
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
    tip, w, axis = ccic.centreline_tip(ring, scale=10 ** 6, tip_offset=0.5)   # exact outline: no pixel offsets
    assert np.linalg.norm(tip - curve[0]) < 0.35
    assert abs(w - width) < 0.1
    t0 = curve[0] - curve[20]
    assert np.dot(axis, t0 / np.linalg.norm(t0)) > 0.99
