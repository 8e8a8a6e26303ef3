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

"""The image-evidence checks of ``verify``: an independent thread mask of one image (``ThreadMask``), the
curve densified and its normals, whether the thread goes on beyond an end (``goes_on``) and the short unseen runs
the on-thread shares leave out (``bridged``). What each check measures: the ``verify`` module docstring. Pure core:
numpy + OpenCV."""
from __future__ import annotations

import cv2
import numpy as np

from ..left.darkness import ImageDarkness, gray_channel, sample_across
from ..params import BinarizeConfig


def densify(points: np.ndarray, uv: np.ndarray, step_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The 3D polyline ``points`` and its image ``uv`` resampled so that image steps are <= ``step_px``."""
    seg = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step_px)) + 1, 2)
    at = np.linspace(0.0, s[-1], n)
    i = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1)
    f = ((at - s[i]) / np.maximum(seg[i], 1e-12))[:, None]
    return points[i] + f * (points[i + 1] - points[i]), uv[i] + f * (uv[i + 1] - uv[i])


def darkness(image: np.ndarray, binarize: BinarizeConfig, box: tuple[int, int, int, int], band=None) -> np.ndarray:
    """The relative darkness ``r`` of ``box`` (x0, y0, x1, y1) of ``image``: sliced from the darkness a
    ``binarize.Band`` already holds when the box lies inside it (the same values), else computed."""
    if band is not None:
        bx0, by0, bx1, by1 = band.box
        x0, y0, x1, y1 = box
        if bx0 <= x0 and by0 <= y0 and x1 <= bx1 and y1 <= by1:
            return band.darkness[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
    return ImageDarkness(image, binarize).ratio(box)


class ThreadMask:
    """Independent thread mask of one image, ``r > level`` over a box around some image points
    ``uv`` plus ``margin``. When ``band`` (a ``binarize.Band``) holds the points, the box is cut to
    it and its darkness serves (the band holds every dark piece connected to the thread there plus
    a margin: outside it no thread goes on)."""

    def __init__(self, image: np.ndarray, binarize: BinarizeConfig, uv: np.ndarray, level: float, margin: float,
                 band=None):
        h, w = image.shape[:2]
        lo = np.floor(np.nanmin(uv, axis=0) - margin).astype(int)
        hi = np.ceil(np.nanmax(uv, axis=0) + margin).astype(int) + 1
        if band is not None:
            bx0, by0, bx1, by1 = band.box
            if bx0 <= uv[:, 0].min() - 2 and by0 <= uv[:, 1].min() - 2 and uv[:, 0].max() + 3 <= bx1 \
                    and uv[:, 1].max() + 3 <= by1:
                lo, hi = np.maximum(lo, (bx0, by0)), np.minimum(hi, (bx1, by1))
        self.x0, self.y0 = int(np.clip(lo[0], 0, w - 1)), int(np.clip(lo[1], 0, h - 1))
        x1, y1 = int(np.clip(hi[0], self.x0 + 1, w)), int(np.clip(hi[1], self.y0 + 1, h))
        self.r = darkness(image, binarize, (self.x0, self.y0, x1, y1), band)  # float32
        self.level = level
        self._image, self._box, self._binarize = image, (self.x0, self.y0, x1, y1), binarize

    def highlight(self, uv: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
        """Which points of ``uv`` are lighter, in the channel where the thread is dark, than the image
        ``offset`` px to both sides along their ``normal`` by the mask's level (a share): a glint,
        where the thread cannot be seen, not tissue beside it."""
        x0, y0, x1, y1 = self._box
        b = self._binarize
        grey = gray_channel(self._image[y0:y1, x0:x1], b.channel, b.polarity).astype(np.float32)
        at = np.stack([uv, uv + offset * normal, uv - offset * normal]) - (x0, y0)
        v = cv2.remap(grey, at[..., 0].astype(np.float32), at[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)
        return v[0] >= (1.0 + self.level) * np.maximum(v[1], v[2])

    def distance(self, uv: np.ndarray, normal: np.ndarray, reach: float) -> np.ndarray:
        """Distance (px) from each point of ``uv`` along its unit ``normal`` to the mask, searched
        out to ``reach`` px on both sides (pixel steps); inf where none is that near."""
        t = np.arange(-np.ceil(reach), np.ceil(reach) + 1.0)
        vals = sample_across(self.r, (self.x0, self.y0), uv, normal, t)
        return np.where(vals > self.level, np.abs(t)[None, :], np.inf).min(axis=1)


def normals(uv: np.ndarray) -> np.ndarray:
    """Unit normals of a polyline (N, 2), N >= 2."""
    d = np.gradient(uv, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return np.column_stack([-d[:, 1], d[:, 0]])


def _end_direction(uv: np.ndarray, back_px: float) -> np.ndarray:
    """Unit direction of the polyline ``uv`` at its last point, over its last ``back_px`` of arc."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    k = int(np.searchsorted(s, s[-1] - back_px))
    d = uv[-1] - uv[min(k, len(uv) - 2)]
    return d / max(float(np.linalg.norm(d)), 1e-9)


def goes_on(mask: ThreadMask, uv: np.ndarray, width: float, tol: float, end_widths: float) -> bool:
    """The thread of ``mask`` goes on beyond the end of ``uv``: a point on the mask (within ``tol``)
    between one width plus ``tol`` and ``end_widths`` widths past the end, along the end direction."""
    d = _end_direction(uv, 2.0 * width)
    start = width + tol
    t = np.linspace(start, max(end_widths * width, start), 8)
    probe = uv[-1] + t[:, None] * d
    normal = np.tile([-d[1], d[0]], (len(probe), 1))
    return bool(np.any(mask.distance(probe, normal, tol) <= tol))


def bridged(unseen: np.ndarray, uv: np.ndarray, max_px: float) -> np.ndarray:
    """The samples of ``uv`` in runs of ``unseen`` ones (no thread at all within reach, or a glint)
    that span at most ``max_px``: a glint or a cut breaking the thread that the detection bridged,
    not a curve beside the thread (which finds the thread farther off, on tissue)."""
    out = np.zeros(len(unseen), bool)
    none = np.asarray(unseen, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], none.view(np.int8), [0]])))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    for a, b in zip(edges[::2], edges[1::2]):
        if s[b - 1] - s[a] <= max_px:
            out[a:b] = True
    return out


def _component_at(labels: np.ndarray, origin, point: np.ndarray, radius: float) -> int:
    """The label of ``labels`` (0: none) nearest ``point`` within ``radius`` px (pixel (0, 0) at ``origin``)."""
    ys, xs = np.nonzero(labels)
    if not len(xs):
        return 0
    d = np.hypot(xs + origin[0] - point[0], ys + origin[1] - point[1])
    k = int(np.argmin(d))
    return int(labels[ys[k], xs[k]]) if d[k] <= radius else 0


def tip_hidden(image: np.ndarray, binarize: BinarizeConfig, uv: np.ndarray, width: float, tol: float, level: float,
               band, click, reach_widths: float, width_ratio: float, contrast: float) -> bool:
    """The curve ``uv`` (tip first) stops at something hiding the thread, not at its free end, while the tip
    ``click`` points past it: along the tip's direction, between one width plus ``tol`` and ``reach_widths``
    widths (or the click's own distance along it, the nearer) past the tip, the independent mask finds thread
    again on another piece than the tip's (a gap: an instrument, a glint), a piece as thick as the thread
    within ``width_ratio`` (``keypoints.bridge_width_ratio``; twice its largest inscribed radius) and at least
    two widths long (no loose fibre, lint or speck), as dark as ``contrast`` times the tip's piece within four
    widths of the tip (90th percentiles of the darkness: a fainter vessel beyond a free end is not the thread
    going on), and the click is nearer that piece than the tip. Clicks are tens of pixels off, so no distance
    from the tip alone tells this: the piece beyond the gap, on the thread's continuation, is what the click
    designates."""
    if click is None or reach_widths <= 0.0 or len(uv) < 2:
        return False
    click, tip = np.asarray(click, float), uv[0]
    d = _end_direction(uv[::-1], 2.0 * width)
    start, stop = width + tol, min(reach_widths * width, float((click - tip) @ d) + tol)
    if stop <= start:
        return False
    mask = ThreadMask(image, binarize, np.vstack([tip, tip + stop * d, click]), level, 2.0 * width + tol + 2.0, band)
    t = np.arange(start, stop + 1.0, 1.0)
    probe = tip + t[:, None] * d
    hit = np.flatnonzero(mask.distance(probe, np.tile([-d[1], d[0]], (len(probe), 1)), tol) <= tol)
    if not len(hit):
        return False
    _, labels = cv2.connectedComponents((mask.r > mask.level).astype(np.uint8), connectivity=8)
    origin = (mask.x0, mask.y0)
    beyond = _component_at(labels, origin, probe[hit[0]], tol + 1.0)
    own = _component_at(labels, origin, tip, 0.5 * width + tol + 1.0)
    if beyond == 0 or beyond == own or not _like_thread(mask, labels, beyond, own, tip, width, width_ratio, contrast):
        return False  # the same piece (the thread curls back, no gap), or no stretch of this thread
    ys, xs = np.nonzero(labels == beyond)
    to_piece = float(np.min(np.hypot(xs + mask.x0 - click[0], ys + mask.y0 - click[1])))
    return to_piece < float(np.linalg.norm(click - tip))


def _like_thread(mask: ThreadMask, labels: np.ndarray, piece: int, own: int, tip: np.ndarray, width: float,
                 width_ratio: float, contrast: float) -> bool:
    """Whether the component ``piece`` of ``labels`` (over ``mask``) can be the thread of the tip's component
    ``own`` going on: as thick within ``width_ratio``, two widths long, ``contrast`` times as dark as ``own``
    within four widths of ``tip`` (``tip_hidden``)."""
    inside = (labels == piece).astype(np.uint8)
    ys, xs = np.nonzero(inside)
    thick = 2.0 * float(cv2.distanceTransform(inside, cv2.DIST_L2, 3).max())
    if thick * width_ratio < width or max(np.ptp(xs), np.ptp(ys)) + 1 < 2.0 * width:
        return False  # a loose fibre, lint or a speck
    gx, gy = np.meshgrid(np.arange(labels.shape[1]) + mask.x0 - tip[0], np.arange(labels.shape[0]) + mask.y0 - tip[1])
    at_tip = (labels == own) & (np.hypot(gx, gy) <= 4.0 * width) if own else np.zeros(labels.shape, bool)
    if not at_tip.any():
        return True
    return bool(np.percentile(mask.r[ys, xs], 90) >= contrast * np.percentile(mask.r[at_tip], 90))
