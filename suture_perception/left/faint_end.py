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

"""Where the thread's body ends under loose fibres too wide for the width test: the darkness along the outline.

Loose fibres laid side by side, or one running straight on from the thread, can leave an outline wider than
``ccic.fibre_ratio`` of the thread and in line with it, so neither the width test (``ccic_tip.fibre_end``)
nor the turn test (``ccic_tip.turned_fibre``) tells them from the thread. They are thinner and fainter,
though: each fibre is a fraction of the thread's diameter, so its darkness across the outline peaks below
the body's. Along the tip's outline every side-A point is paired with its nearest side-B point, and the
darkness ``r`` is sampled on the segment between them; its largest value is the outline's peak darkness
there, the segment's length its width. The body's peak and width are the medians from ``reach`` to
``2 reach`` px of arc from the contour tip (past where fibres may reach). The body starts at the first pair,
from the contour tip inwards, where most pairs over the next width of arc peak at ``share`` of the body's or
more (the first such pair of that width, within ``reach``). The protrusion before it is fibres, not thread,
when it sticks out more than ``gate`` widths (from that pair's mid-point to the contour tip), its median
peak is below ``fade`` of the body's and its median width below ``thin`` of the body's. A thread's own round
or flat end, blurred, fades over less than a width; a thread that pales towards its end (a lighter dye, a
shadow's edge, a thin thread's blurred end) stays about as wide as the body and rises to its darkness
gradually.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..geometry.polyline import closed_length

_SAMPLES = 9  # darkness samples on each side-A to side-B segment


def peak_darkness(a_pts: np.ndarray, b_pts: np.ndarray, darkness: np.ndarray, origin: tuple[float, float]
                  ) -> np.ndarray:
    """The largest darkness on the segment from each ``a_pts`` point to its paired ``b_pts`` point
    (``darkness`` covers the band whose corner is ``origin``; bilinear, 0 outside)."""
    t = np.linspace(0.0, 1.0, _SAMPLES)
    pts = a_pts[:, None, :] + t[None, :, None] * (b_pts - a_pts)[:, None, :]
    xs = (pts[..., 0] - origin[0]).astype(np.float32)
    ys = (pts[..., 1] - origin[1]).astype(np.float32)
    vals = cv2.remap(np.asarray(darkness, np.float32), xs, ys, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return vals.max(axis=1)


def _pairs(closed: np.ndarray, s: np.ndarray, reach: float, width: float):
    """(side-A points within ``2 reach`` px of arc of the contour tip, their arcs, their nearest side-B points),
    or None when the outline is too short for a body past ``reach``."""
    total = closed_length(closed, s)
    half = 0.5 * total
    far = min(2.0 * reach, half)
    n_a = int(np.searchsorted(s, far, "right"))
    b0 = int(np.searchsorted(s - total, -min(far + 2.0 * width, half), "left"))  # back = total - s descends
    a_pts, arc, b_pts = closed[:n_a], s[:n_a], closed[b0:]
    if len(a_pts) < 8 or len(b_pts) < 2 or far < reach + width:
        return None
    dx = a_pts[:, None, 0] - b_pts[None, :, 0]  # per axis: no (A, B, 2) array to sum
    dy = a_pts[:, None, 1] - b_pts[None, :, 1]
    return a_pts, arc, b_pts[np.argmin(dx * dx + dy * dy, axis=1)]


def faint_end(closed: np.ndarray, s: np.ndarray, darkness: np.ndarray, origin: tuple[float, float],
              width: float, shares: tuple[float, float, float, float], reach: float
              ) -> tuple[float, np.ndarray] | None:
    """(arc from the contour tip, mid-point) where the thread's body starts behind a faint protrusion at
    the tip of ``closed`` (which starts at its contour tip; ``s`` its ``arc_length``), or None when there
    is none (or the outline is too short to tell).

    ``width``: the thread's width (px; the body's pairs' median distance where that is wider); ``shares``:
    (``share``, ``fade``, ``gate``, ``thin``) of the module's docstring; ``reach``: px of arc (the body's peak
    is the median from ``reach`` to ``2 reach``)."""
    share, fade, gate, thin = shares
    pairs = _pairs(closed, s, reach, width)
    if pairs is None:
        return None
    a_pts, arc, paired = pairs
    peak = peak_darkness(a_pts, paired, darkness, origin)
    inner = arc >= reach  # the body, past where fibres may reach
    body = float(np.median(peak[inner]))
    if not body > 0.0:
        return None
    wide = np.linalg.norm(paired - a_pts, axis=1)
    width = max(width, float(np.median(wide[inner])))  # the body's, when fibres filled the stretch it came from
    # dark over the next width of arc (most of its pairs): a lone dark pixel on a fibre is no body
    flags = np.concatenate([[0], np.cumsum(peak >= share * body)])
    end = np.searchsorted(arc, arc + width, "right")
    dark = np.flatnonzero(2 * (flags[end] - flags[:-1]) > end - np.arange(len(arc)))
    if len(dark) == 0:
        return None
    k = int(dark[0]) + int(np.argmax(peak[dark[0]:] >= share * body))  # that width's first dark pair
    mid = 0.5 * (a_pts[k] + paired[k])
    if arc[k] > reach or float(np.linalg.norm(mid - closed[0])) < gate * width:
        return None
    if float(np.median(peak[:k])) >= fade * body:  # a thread paling towards its end, not fibres
        return None
    if float(np.median(wide[:k])) >= thin * width:  # the thread's own end
        return None
    return float(arc[k]), mid
