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


"""Left tip where a glint cuts the last pixels off the thread's mask: the piece beyond the gap is too
short for ``gaps.bridge_gaps`` (and for a CCIC candidate) and the tip is followed onto it
(``gaps.tip_across_gaps``) instead of staying on the gap's end. Local renders (``left_scene``) with
a patch of background-coloured light painted across the thread."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from left_scene import arc, render
from suture_perception.left.gaps import ThreadEnd, facing_ends
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect


@pytest.fixture(scope="module")
def params():
    return load_params()


def _with_glint(curve: np.ndarray, width: float, start: float, length: float, seed: int = 3) -> np.ndarray:
    """The thread along ``curve`` with a glint of ``length`` px of arc, ``start`` px from its tip,
    painted over its whole width (a clean gap in its mask)."""
    img = render(curve, width=width, seed=seed).astype(np.float32)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    i, j = np.searchsorted(s, [start, start + length])
    glint = np.zeros(img.shape[:2], np.uint8)
    cv2.polylines(glint, [np.round(curve[i:j + 1] * 16).astype(np.int32)], False, 1, int(round(width + 2)),
                  cv2.LINE_AA, 4)
    img[glint > 0] = (190.0, 200.0, 240.0)  # the background's colour, lighter
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("width,start,length", [(3.0, 8.0, 3.0), (3.0, 12.0, 5.0), (4.0, 12.0, 3.0),
                                                (6.0, 8.0, 5.0)])
def test_left_tip_follows_the_thread_across_a_glint_near_its_end(params, width, start, length):
    """Before, the tip was the gap's end (15-22 px off); now the free end beyond it."""
    curve = arc()
    img = _with_glint(curve, width, start, length)
    res = detect(img, curve[0] + [12.0, -10.0], curve[1000] + [0.0, 8.0], params).left
    assert np.linalg.norm(res.tip - curve[0]) < 1.5
    assert np.linalg.norm(res.keypoints[0] - curve[0]) < 1.5


def test_left_tip_stays_at_the_end_without_a_piece_beyond(params):
    """The same thread cut at the glint (nothing beyond it): the tip is the end before the gap."""
    curve = arc()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    cut = curve[int(np.searchsorted(s, 15.0)):]
    res = detect(render(cut, width=4.0, seed=3), curve[0] + [12.0, -10.0], curve[1000] + [0.0, 8.0], params).left
    assert np.linalg.norm(res.tip - cut[0]) < 1.5


def test_left_tip_does_not_follow_a_piece_away_from_the_click(params):
    """The tip click is evidence: with the click beside the thread 15 px behind the gap's end, the
    piece beyond the gap (a vessel or a strand lying in line with the thread) would take the tip
    farther from it and is not followed; the tip stays at the gap's end."""
    curve = arc()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    img = _with_glint(curve, 4.0, 12.0, 5.0)
    k = int(np.searchsorted(s, 35.0))
    tan = (curve[k + 5] - curve[k - 5]) / np.linalg.norm(curve[k + 5] - curve[k - 5])
    res = detect(img, curve[k] + 10.0 * np.array([-tan[1], tan[0]]), curve[1000] + [0.0, 8.0], params).left
    near = int(np.argmin(np.linalg.norm(curve - res.tip, axis=1)))
    assert np.linalg.norm(curve[near] - res.tip) < 1.0
    assert 17.0 <= s[near] <= 17.0 + 4.0 + 2.0  # the glint's end (painted 3 px past it) and the round cap's inset


def test_left_tip_follows_at_most_bridge_tip_pieces(params):
    """``keypoints.bridge_tip_pieces`` counts the pieces the tip is followed across: with none, the
    tip stays at the end before a glint near the thread's end (with the default, the free end
    beyond it: ``test_left_tip_follows_the_thread_across_a_glint_near_its_end``)."""
    curve = arc()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    img = _with_glint(curve, 4.0, 12.0, 5.0)
    clicks = curve[0] + [12.0, -10.0], curve[1000] + [0.0, 8.0]
    res = detect(img, *clicks, params.replace(keypoints__bridge_tip_pieces=0)).left
    near = int(np.argmin(np.linalg.norm(curve - res.tip, axis=1)))
    assert np.linalg.norm(curve[near] - res.tip) < 1.0
    assert 17.0 <= s[near] <= 17.0 + 4.0 + 2.0  # the glint's end (painted 3 px past it) and the round cap's inset
    assert np.linalg.norm(detect(img, *clicks, params).left.tip - curve[0]) < 1.5


def _with_oblique_glint(curve: np.ndarray, width: float, start: float, seed: int = 3) -> np.ndarray:
    """The thread along ``curve`` with a glint crossing it obliquely ``start`` px of arc from its tip:
    a 2 px wide band of light at 30 deg to the thread, so each piece ends in a taper and the two
    tapers overlap along the thread."""
    img = render(curve, width=width, seed=seed).astype(np.float32)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    k = int(np.searchsorted(s, start))
    tan = (curve[k + 5] - curve[k - 5]) / np.linalg.norm(curve[k + 5] - curve[k - 5])
    rot = np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6)], [np.sin(np.pi / 6), np.cos(np.pi / 6)]])
    d = rot @ tan
    a, b = curve[k] - 2.0 * width * d, curve[k] + 2.0 * width * d
    glint = np.zeros(img.shape[:2], np.uint8)
    cv2.line(glint, tuple(np.round(a * 16).astype(int)), tuple(np.round(b * 16).astype(int)), 1, 2, cv2.LINE_AA, 4)
    img[glint > 0] = (190.0, 200.0, 240.0)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("width", [3.0, 4.0, 5.0])
def test_left_tip_follows_the_thread_across_an_oblique_glint(params, width):
    """An oblique glint 30 px from the tip: the piece beyond it is too long to be followed as a speck,
    and its tapered end is not facing the other across the gap (the apexes lie side by side) - before,
    the tip was the gap's end (about 30 px off); ``bridge_gaps(short=True)`` joins the two."""
    curve = arc()
    img = _with_oblique_glint(curve, width, 30.0)
    res = detect(img, curve[0] + [12.0, -10.0], curve[1000] + [0.0, 8.0], params).left
    assert np.linalg.norm(res.tip - curve[0]) < 1.5


def test_facing_ends_pairs_tapered_ends_side_by_side_only_near_the_click(params):
    """Two tapering ends 2 px apart, side by side (the direction between the apexes across the
    thread) and of widths 2.4 and 0.4 px (a sliver along a glint's edge): paired with ``short`` when
    both lie within its box round the tip click, not otherwise (nor by the plain facing test)."""
    a = ThreadEnd(0, np.array([100.0, 100.0]), np.array([1.0, 0.0]), 2.4, np.zeros((2, 2)))
    b = ThreadEnd(1, np.array([101.0, 98.3]), np.array([-0.94, 0.34]), 0.4, np.zeros((2, 2)))
    angle, ratio = np.radians(30.0), params.keypoints.bridge_width_ratio
    assert facing_ends([a, b], 4.0, angle, ratio) == []
    assert facing_ends([a, b], 4.0, angle, ratio, short=(np.array([150.0, 120.0]), 100.0)) == [(a, b)]
    assert facing_ends([a, b], 4.0, angle, ratio, short=(np.array([250.0, 120.0]), 100.0)) == []
