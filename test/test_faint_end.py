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

"""Loose fibres too wide for the width test and running straight on from the thread, but thinner and fainter
than it (``faint_end``, ``ccic.fibre_fade_share``): the tip is where the thread's body ends, not where the fibres
do."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.left import ccic, ccic_tip
from suture_perception.left.contour import three_layer_contour, trace_contours
from suture_perception.params import load_params

pytestmark = pytest.mark.unit

END = (150, 150)  # where the thread's body ends


@pytest.fixture(scope="module")
def params():
    return load_params(None)


def _tip(mask: np.ndarray, darkness: np.ndarray, cfg) -> np.ndarray:
    """The centreline tip of the candidate nearest the top of ``mask``'s outline, with the darkness test."""
    cs = [c.astype(float) for c in trace_contours(three_layer_contour(mask), 8)]
    click = np.array([150.0, 100.0])
    best = ccic.select_candidate(ccic.roi_candidates(cs, (50, 0, 250, 200), click, cfg, 1))
    closed = ccic.close_from_tip(cs[best.contour], best.tip_index)
    band = type("Band", (), {"darkness": darkness, "x0": 0, "y0": 0})()
    return ccic_tip.centreline_tip(closed, 1, cfg.tip_offset, cfg.fibre_ratio, body=ccic_tip.body_of(cfg),
                                   fade=ccic_tip.fade_of(cfg, band))[0]


def _scene(width: int, fibre_dark: float, length: float = 5.0, ramp: bool = False, share: float = 0.65
           ) -> tuple[np.ndarray, np.ndarray]:
    """(mask, darkness): a ``width`` px thread of darkness 0.8 coming up from the bottom and ending at ``END``,
    continued straight on for ``length`` widths by fibres ``share`` of its width wide and of darkness
    ``fibre_dark`` (``ramp``: that darkness rising linearly to the body's over the stretch instead, a thread
    paling towards its end); the darkness blurred by a one-pixel Gaussian."""
    mask = np.zeros((300, 300), np.uint8)
    top = int(round(END[1] - length * width))
    cv2.line(mask, (END[0], END[1]), (END[0], 299), 1, width)
    if length > 0.0:
        cv2.line(mask, (END[0], top), (END[0], END[1]), 1, max(int(round(share * width)), 1))
    rows = np.arange(300, dtype=float)[:, None]
    level = np.where(rows >= END[1], 0.8, fibre_dark)
    if ramp:
        level = np.where(rows >= END[1], 0.8, fibre_dark + (0.8 - fibre_dark) * np.clip(
            (rows - top) / max(END[1] - top, 1), 0.0, 1.0))
    dark = cv2.GaussianBlur((mask * level).astype(np.float32), (0, 0), 1.0)
    return mask, dark


@pytest.mark.parametrize("width, length", [(6, 3.5), (10, 3.0), (14, 3.5)])
def test_thin_faint_fibres_straight_on_are_not_the_thread(params, width, length):
    """Fibres 0.65 of the thread's width wide (too wide for ``ccic.fibre_ratio``) and half as dark (0.45 of 0.8),
    running straight on for three to three and a half widths (beyond ``fibre_fade_widths``, within the reach of
    the fibre test): the tip lies within a width of the body's end; with ``fibre_fade_share`` 0 it is out near
    the fibres' point."""
    mask, dark = _scene(width, 0.45, length)
    on = _tip(mask, dark, params.ccic)
    off = _tip(mask, dark, params.replace(ccic__fibre_fade_share=0.0).ccic)
    assert np.linalg.norm(on - END) < width + 1.0, on
    assert END[1] - off[1] > 2.5 * width, off


@pytest.mark.parametrize("width", [4, 6, 10])
def test_dark_ends_and_paling_ends_stay(params, width):
    """A plain end (nothing beyond the body), a short faint cap of one width (within ``fibre_fade_widths``),
    a faint end as wide as the thread (above ``fibre_fade_width``: a thin thread's pale or blurred end) and
    a thread whose darkness rises gradually from 0.6 to the body's over five widths (its median above
    ``fibre_fade_peak``): the same tip with and without the test."""
    for mask, dark in (_scene(width, 0.8, 0.0), _scene(width, 0.45, 1.0), _scene(width, 0.45, 5.0, share=1.0),
                       _scene(width, 0.6, 5.0, ramp=True)):
        on = _tip(mask, dark, params.ccic)
        off = _tip(mask, dark, params.replace(ccic__fibre_fade_share=0.0).ccic)
        np.testing.assert_array_equal(on, off)


def test_the_generated_frayed_scene_21_tip_is_off_its_fibres(scene_cache):
    """Generated scene ``frayed_1x`` seed 21: fibres over half the thread's width run on from its tip, fainter;
    the published left tip lies within 4 px of the true one and the length within 5 % (with the test off:
    10 px along the fibres, +6 %)."""
    from tip_errors import tip_errors

    scene = scene_cache("frayed_1x", 21)
    for share, near in ((None, True), (0.0, False)):
        p = load_params(None) if share is None else load_params(None).replace(ccic__fibre_fade_share=share)
        left, _, err = tip_errors(scene, p)
        assert (left < 4.0 and err < 0.05) == near, (left, err)


def test_the_right_tip_leaves_faint_fibres_only_when_the_left_did(params):
    """``right_tip._fibres_as_left``: the right outline's faint-fibre test is on (any fainter protrusion over a
    width) only when the left tip was taken off faint fibres (``LeftDetection.tip_faint``), off otherwise."""
    from types import SimpleNamespace

    from suture_perception.params import ThreadConfigs
    from suture_perception.stereo.right_tip import _fibres_as_left

    cfg = ThreadConfigs.of(params)
    tip = np.array([100.0, 100.0])
    faint = SimpleNamespace(tip=tip, tip_contour=tip + [0.0, 16.0], thread_width=4.0, tip_faint=True)
    plain = SimpleNamespace(tip=tip, tip_contour=tip + [0.0, 2.0], thread_width=4.0, tip_faint=False)
    on = _fibres_as_left(faint, cfg).ccic
    assert on.fibre_fade_share == params.ccic.fibre_fade_share > 0.0
    assert (on.fibre_fade_peak, on.fibre_fade_widths) == (1.0, 1.0)
    assert _fibres_as_left(plain, cfg).ccic.fibre_fade_share == 0.0
