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

"""The thread nearest the grasp click: other outlines or faint pixels nearer it than a pass's grasp."""
from __future__ import annotations

import cv2
import numpy as np

from ..errors import NotFoundError
from ..geometry.polyline import arc_length, closed_length
from ..geometry.rings import Rings
from ..left.darkness import clip_box
from ..left.grasp import refine_grasp
from ..params import BinarizeConfig, IpdicConfig, KeypointsConfig
from .hypotheses import _Hypothesis
from .results import LeftDetection, Outcome, PassResult


def _nearer_thread(contours: list, h: _Hypothesis, grasp_click: np.ndarray, b: BinarizeConfig, kp: KeypointsConfig,
                   ip: IpdicConfig, band) -> float | None:
    """Distance from the grasp click to a thread nearer it than ``h``'s grasp on another outline
    of the band, None if there is none.

    The grasp click designates the thread nearest it; ``h``'s outline runs from the tip, so a
    thread nearer the click that is not on it (nor one of its loop holes) is a part the mask
    did not connect to the tip - a spiral's outer turn past a faded stretch - or another thread.
    It counts when it is nearer than ``keypoints.nearer_ratio`` of the distance from the click
    to ``h``'s grasp and by more than two widths (the click errs by far more than the width; a
    shadow beside the thread lies within a width or two), and when it is a stretch of thread:
    an outline of at least ``4 eta_2`` (two key point spacings of thread) on which the click has
    a foot with an opposite edge within ``max_width_ratio`` of ``h``'s width (Algorithm 3, as
    for the grasp itself), the foot's mid-point within that reach, and as dark as the thread:
    its darkness there at least ``binarize.threshold_frac`` of the thread's at ``h``'s grasp (the
    mask's own relative cut; fainter thin lines near a click are vessels and tissue folds as often
    as a faded turn of the thread, which the retry pass may join to the tip: the nearer pass, ``_carries_on``).
    """
    reach = _nearer_reach(float(np.linalg.norm(grasp_click - h.grasp.point)), h.width, kp)
    if reach <= 0.0:
        return None
    own = {id(contours[h.cand.contour])} | {id(c) for c in h.holes}
    dark = _peak_near(band, h.grasp.point, h.width)
    for c in contours:
        if id(c) in own:
            continue
        d = np.hypot(c[:, 0] - grasp_click[0], c[:, 1] - grasp_click[1])
        if d.min() >= reach:
            continue
        ring = np.roll(c, -int(np.argmax(d)), axis=0)  # the tip zone of Algorithm 3 far from the click
        if closed_length(ring, arc_length(ring)) < 4.0 * kp.eta_2:
            continue
        try:
            g = refine_grasp(Rings([ring]), grasp_click, h.width, kp, ip)
        except NotFoundError:
            continue
        dist = float(np.linalg.norm(grasp_click - g.point))
        if g.foot and dist < reach and _peak_near(band, g.point, h.width) >= b.threshold_frac * dark:
            return dist
    return None


def _nearer_reach(d_h: float, width: float, kp) -> float:
    """How near the grasp click a thread must be to count as nearer it than a grasp ``d_h`` from it:
    ``keypoints.nearer_ratio`` of ``d_h``, and more than two widths nearer (``_nearer_thread``)."""
    return min(kp.nearer_ratio * d_h, d_h - 2.0 * width)


def _peak_near(band, point: np.ndarray, width: float) -> float:
    """The largest darkness of ``band`` within ``width`` of ``point`` (original pixels)."""
    h, w = band.darkness.shape
    x0, y0, x1, y1 = clip_box(point[0] - band.x0, point[1] - band.y0, max(width, 1.0), w, h)
    patch = band.darkness[y0:y1, x0:x1]
    return float(patch.max()) if patch.size else 0.0


def _faint_nearer(res: LeftDetection, r, grasp_click: np.ndarray, b: BinarizeConfig, kp: KeypointsConfig) -> bool:
    """Whether a faint thread, too faint for this pass's mask, may lie nearer the grasp click
    than ``res``'s grasp (``_nearer_thread``'s reach): pixels darker than the retry pass's floor
    (``binarize.retry_floor_frac`` of the thread's contrast, at least ``min_contrast``) within that
    reach of the click, more than two widths off ``res``'s outline, forming a piece of at least
    ``eta_2`` pixels. Only a hint that the retry pass, whose mask holds such a thread, is needed."""
    w = res.thread_width
    reach = _nearer_reach(float(np.linalg.norm(grasp_click - res.grasp)), w, kp)
    if reach <= 0.0:
        return False
    h, wd = r.shape
    x0, y0, x1, y1 = clip_box(grasp_click[0], grasp_click[1], reach, wd, h)
    level = max(b.min_contrast, min(b.retry_floor_frac, b.floor_frac) * res.band.threshold / b.threshold_frac)
    dark = (r.ratio((x0, y0, x1, y1)) > level).astype(np.uint8)
    own = np.zeros_like(dark)
    rings = [np.round(c - [x0, y0]).astype(np.int32).reshape(-1, 1, 2) for c in [res.contour] + list(res.holes)]
    cv2.fillPoly(own, rings[:1], 1)
    cv2.polylines(own, rings, True, 1, thickness=2 * int(np.ceil(2.0 * w)) + 1)
    dark[own > 0] = 0
    yy, xx = np.mgrid[y0:y1, x0:x1]
    dark[np.hypot(xx - grasp_click[0], yy - grasp_click[1]) >= reach] = 0
    n, _, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    return bool(n > 1 and stats[1:, cv2.CC_STAT_AREA].max() >= kp.eta_2)


def _check_nearest_thread(h: _Hypothesis, contours: list, grasp_click, b: BinarizeConfig, kp: KeypointsConfig,
                          ip: IpdicConfig, band) -> PassResult | None:
    """A NEARER_THREAD result when the thread nearest the grasp click (``_nearer_thread``) is not on
    ``h``'s outline: the tip is not connected to the thread the click designates along the mask.
    (Another tip candidate on that thread is no way out: the tip click chose ``h``'s end.) None otherwise."""
    nearer = _nearer_thread(contours, h, grasp_click, b, kp, ip, band)
    if nearer is None:
        return None
    d_h = float(np.linalg.norm(grasp_click - h.grasp.point))
    error = NotFoundError(f"the thread nearest the grasp click ({nearer:.0f} px from it) is not connected "
                          f"to the tip along the thread (the tip's thread passes {d_h:.0f} px from the click)")
    return PassResult(Outcome.NEARER_THREAD, error=error, pieces=((h.tip, h.width),))


def _carries_on(first: LeftDetection, second: LeftDetection, grasp_click: np.ndarray, kp: KeypointsConfig) -> bool:
    """Whether ``second`` (the retry pass after a ``_faint_nearer`` hint) continues ``first``'s thread to
    the nearer thread: its grasp within ``_nearer_reach`` of the click (as ``_faint_nearer`` measured
    from ``first``) and ``first``'s grasp on its path from the tip (``_on_path``: the thread from the tip
    passes the first grasp on to the new one - a spiral's turns - rather than turning off it onto a
    vessel at a crossing)."""
    reach = _nearer_reach(float(np.linalg.norm(grasp_click - first.grasp)), first.thread_width, kp)
    near = float(np.linalg.norm(grasp_click - second.grasp)) < reach
    return near and _on_path(second, first.grasp, first.thread_width)


def _on_path(res: LeftDetection, point: np.ndarray, width: float) -> bool:
    """``point`` lies on ``res``'s thread between its tip and its grasp: both stretches of its
    outline from the tip to the grasp's edge points (``grasp_edges``, the outline's two sides of
    that path) pass within a width of it. A side branch off the path - the thread beyond a crossing
    where the path turned onto a vessel - has both its sides on one of those stretches."""
    i1, i2 = res.grasp_edges if res.grasp_edges is not None else (None, None)
    if i2 is None:
        return False
    lo, hi = int(np.ceil(min(i1, i2))), int(np.floor(max(i1, i2)))
    d = np.linalg.norm(res.contour - np.asarray(point, float), axis=1)
    return bool(lo > 0 and hi < len(d) - 1 and d[:lo].min() <= width + 1.0 and d[hi:].min() <= width + 1.0)
