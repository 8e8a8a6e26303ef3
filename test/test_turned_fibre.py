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

"""A frayed tip's loose fibre nearly as wide as the thread that turns off its axis (``ccic_tip.turned_fibre``,
``ccic.fibre_turn_deg``): the tip is where the fibre leaves the body, not the fibre's point."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.left import ccic, ccic_tip
from suture_perception.left.contour import three_layer_contour, trace_contours
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params(None)


def _tip(mask: np.ndarray, click, cfg) -> np.ndarray:
    """The centreline tip of the candidate nearest ``click`` on ``mask``'s outline."""
    cs = [c.astype(float) for c in trace_contours(three_layer_contour(mask), 8)]
    x, y = click
    best = ccic.select_candidate(ccic.roi_candidates(cs, (x - 100, y - 100, x + 100, y + 100), np.array(click, float),
                                                     cfg, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    return ccic_tip.centreline_tip(closed, 1, cfg.tip_offset, cfg.fibre_ratio, body=ccic_tip.body_of(cfg))[0]


def _fibred_end(width: int, turn_deg: float, share: float = 0.65, length: float = 4.0) -> np.ndarray:
    """A ``width`` px thread coming up from the bottom and ending at (150, 150), with a fibre ``share`` of its
    width wide leaving its end at ``turn_deg`` to its axis for ``length`` widths."""
    m = np.zeros((300, 300), np.uint8)
    cv2.line(m, (150, 150), (150, 299), 1, width)
    a = np.radians(turn_deg)
    end = (int(round(150 + length * width * np.sin(a))), int(round(150 - length * width * np.cos(a))))
    cv2.line(m, (150, 150), end, 1, max(int(round(share * width)), 1))
    return m


@pytest.mark.parametrize("width", [5, 9, 16])
@pytest.mark.parametrize("turn", [50.0, 70.0])
def test_a_wide_fibre_turning_off_the_axis_is_not_the_thread(params, width, turn):
    """The fibre (0.65 widths: wider than ``ccic.fibre_ratio``) runs off at 50 or 70 deg for four widths: the
    tip stays within 0.8 widths of the thread's end (where the mid-points leave the body's line); with
    ``fibre_turn_deg`` off it is out on the fibre, over two widths away."""
    m = _fibred_end(width, turn)
    known = params.replace(ccic__body_width_px=float(width))  # the body's width as the working scale estimates it
    on = _tip(m, (150.0, 140.0), known.ccic)
    off = _tip(m, (150.0, 140.0), known.replace(ccic__fibre_turn_deg=0.0).ccic)
    assert np.linalg.norm(on - [150, 150]) < 0.8 * width + 1.0, on
    assert np.linalg.norm(off - [150, 150]) > 2.0 * width, off


@pytest.mark.parametrize("width", [5, 9])
def test_ends_without_a_turned_fibre_stay(params, width):
    """A plain round end, a fibre running straight on (no turn to see), an oblique cut and a thread curving
    round towards its end (a radius of eight widths): the same tip with and without the test."""
    plain = np.zeros((300, 300), np.uint8)
    cv2.line(plain, (150, 150), (150, 299), 1, width)
    straight = _fibred_end(width, 0.0)
    oblique = plain.copy()
    cv2.fillPoly(oblique, [np.array([[140, 120], [170, 120], [170, 155], [140, 140]], np.int32)], 0)
    r = 8.0 * width
    t = np.linspace(0.0, np.pi / 2, 200)
    arc = np.stack([150 + r - r * np.cos(t), 150 + r * np.sin(t)], 1)[::-1]
    bent = cv2.polylines(np.zeros((300, 300), np.uint8), [np.round(arc).astype(np.int32)], False, 1, width)
    for m, click in ((plain, (150.0, 140.0)), (straight, (150.0, 140.0)), (oblique, (150.0, 150.0)),
                     (bent, (150.0 + r, 150.0 - 10.0))):
        for known in (params, params.replace(ccic__body_width_px=float(width))):
            on = _tip(m, click, known.ccic)
            off = _tip(m, click, known.replace(ccic__fibre_turn_deg=0.0).ccic)
            np.testing.assert_array_equal(on, off)


def test_the_generated_frayed_scene_34_tip_is_off_its_fibre(scene_cache):
    """Generated scene ``frayed_1x`` seed 34: a fibre bundle nearly as wide as the thread runs on from its
    tip at about 45 deg; the published left and right tips lie within 3 px of the true ones and the length
    within 3 % (with the test off: 14 and 12 px off, +5 %)."""
    from tip_errors import tip_errors

    scene = scene_cache("frayed_1x", 34)
    for turn, near in ((None, True), (0.0, False)):
        p = load_params(None) if turn is None else load_params(None).replace(ccic__fibre_turn_deg=turn)
        left, right, err = tip_errors(scene, p)
        assert (left < 3.0 and right < 3.0 and err < 0.03) == near, (left, right, err)


def test_the_right_tip_leaves_a_turned_fibre_only_when_the_left_did(params):
    """``right_tip._fibres_as_left``: the right outline's tip test for a turned fibre stays on when the left
    tip was taken off a fibre (its outline's apex over 1.5 widths from it) and is off otherwise."""
    from types import SimpleNamespace

    from suture_perception.params import ThreadConfigs
    from suture_perception.stereo.right_tip import _fibres_as_left

    cfg = ThreadConfigs.of(params)
    tip = np.array([100.0, 100.0])
    off_fibre = SimpleNamespace(tip=tip, tip_contour=tip + [0.0, 8.0], thread_width=4.0)
    plain = SimpleNamespace(tip=tip, tip_contour=tip + [0.0, 2.0], thread_width=4.0)
    assert _fibres_as_left(off_fibre, cfg).ccic.fibre_turn_deg == params.ccic.fibre_turn_deg > 0.0
    assert _fibres_as_left(plain, cfg).ccic.fibre_turn_deg == 0.0
    assert _fibres_as_left(plain, cfg).ipdic == cfg.ipdic
