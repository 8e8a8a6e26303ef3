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


"""The relative black-hat ``r`` of binarisation (``left/binarize.py``'s docstring, "Choice"): the grey
channel in which the thread is dark (``gray_channel``), ``r`` of an image as integer parts (``Darkness``,
``darkness``), computed per box on demand (``ImageDarkness``), and the thread's contrast in a box
(``contrast_peak``) around a click (``clip_box``)."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..params import BinarizeConfig

_CHUNK_BYTES = 1 << 19  # image rows taken at a time by ``gray_channel``: they stay in the cache
_COLOUR_INDEX = {"b": 0, "g": 1, "r": 2}


def gray_channel(image: np.ndarray, channel: str, polarity: str = "dark") -> np.ndarray:
    """Single channel of the image's own dtype (uint8/uint16) in which the thread is dark: max of
    B, G, R, luminance or one colour channel (``b``, ``g``, ``r``); for a ``bright`` thread (undyed,
    white) the mirror image of the min of B, G, R, of the luminance or of the colour channel (a
    white thread is bright in every channel, red tissue is not). ``auto`` not resolved by ``detect``
    (``choose_channel``), e.g. in a direct call of ``binarize``, is max."""
    bright = polarity == "bright"
    if image.ndim == 2:
        g = np.ascontiguousarray(image)
    elif channel in _COLOUR_INDEX:
        g = cv2.extractChannel(image, _COLOUR_INDEX[channel])
    elif channel == "gray":
        g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    else:
        # extractChannel: a third of the time of cv2.split on a full frame; a block of rows at a
        # time, so that the three passes over it read it from the cache
        pick = cv2.min if bright else cv2.max
        h, w = image.shape[:2]
        g = np.empty((h, w), image.dtype)
        rows = max(_CHUNK_BYTES // max(image[:1].nbytes, 1), 1)
        spare = np.empty((min(rows, h), w), image.dtype)
        for y in range(0, h, rows):
            block, o, other = image[y:y + rows], g[y:y + rows], spare[:min(rows, h - y)]
            cv2.extractChannel(block, 0, dst=o)
            pick(o, cv2.extractChannel(block, 1, dst=other), dst=o)
            pick(o, cv2.extractChannel(block, 2, dst=other), dst=o)
    return cv2.bitwise_not(g) if bright else g


@dataclass
class Darkness:
    """Relative black-hat of a whole image, kept as integer parts: ``r = diff / (closed + eps)``."""

    closed: np.ndarray      # closing(g), dtype of the image
    diff: np.ndarray        # closing(g) - g
    eps: float              # in grey levels of the image's dtype

    @property
    def shape(self) -> tuple[int, int]:
        return self.diff.shape

    def ratio(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """``r`` of a box (x0, y0, x1, y1), float32."""
        x0, y0, x1, y1 = box
        c = self.closed[y0:y1, x0:x1].astype(np.float32)
        c += np.float32(self.eps)
        d = self.diff[y0:y1, x0:x1].astype(np.float32)
        return np.divide(d, c, out=d)

    def mask(self, t: float) -> np.ndarray:
        """``r > t`` over the whole image (uint8 0/1), in integer arithmetic (rounded)."""
        rhs = cv2.addWeighted(self.closed, t, self.closed, 0.0, t * self.eps)
        return (self.diff > rhs).view(np.uint8)


def darkness(gray: np.ndarray, kernel_px: int, eps: float) -> Darkness:
    """Relative black-hat parts of a grey image; ``eps`` in 8-bit grey levels (scaled for uint16)."""
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (kernel_px, kernel_px))
    closed = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    scale = 257.0 if gray.dtype == np.uint16 else 1.0
    return Darkness(closed=closed, diff=cv2.subtract(closed, gray), eps=eps * scale)


class ImageDarkness:
    """``r`` of one image (or of the rectangle ``region`` of it), computed per box on demand.

    ``box`` gives the exact values of the whole-image darkness: a box is processed with a margin
    of one kernel (the closing reaches less than that); the grey channel and the darkness of the
    whole image are computed at most once, when a box covers more than half of it. ``coarse`` is
    a half-resolution copy (2x2 minimum of the grey channel, so a thin dark line stays at full
    contrast; closing kernel halved) used only to find the band's extent.
    Box coordinates are relative to ``region``. ``cfg`` gives the grey channel (``channel``, ``polarity``)
    and the black-hat's ``kernel_px`` and ``eps``.
    """

    def __init__(self, image: np.ndarray, cfg: BinarizeConfig, region: tuple[int, int, int, int] | None = None):
        self.image, self.channel, self.polarity = image, cfg.channel, cfg.polarity
        self.kernel_px, self.eps = int(cfg.kernel_px), float(cfg.eps)
        full_h, full_w = image.shape[:2]
        self.region = (0, 0, full_w, full_h) if region is None else tuple(int(v) for v in region)
        self._shared: dict = {}  # whole-image grey channel / darkness, shared with the views
        self._coarse: Darkness | None = None
        self._gray_crop: tuple | None = None  # (x0, y0, x1, y1, grey) of the region plus a margin

    @property
    def shape(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.region
        return y1 - y0, x1 - x0

    def view(self, box: tuple[int, int, int, int]) -> "ImageDarkness":
        """The darkness of the rectangle ``box`` (relative to this one) as an ``ImageDarkness`` of its own."""
        ox, oy = self.region[:2]
        out = ImageDarkness.__new__(ImageDarkness)
        out.__dict__.update(self.__dict__)
        out.region = (ox + box[0], oy + box[1], ox + box[2], oy + box[3])
        out._coarse = out._gray_crop = None
        return out

    def _gray(self, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """Grey channel of a rectangle of the whole image: of the whole image once a request is
        large, else of this view's region plus one kernel (every box of the view lies in it)."""
        h, w = self.image.shape[:2]
        if "gray" not in self._shared and (x1 - x0) * (y1 - y0) > 0.5 * w * h:
            self._shared["gray"] = gray_channel(self.image, self.channel, self.polarity)
        if "gray" in self._shared:
            return self._shared["gray"][y0:y1, x0:x1]
        rx0, ry0, rx1, ry1 = self.region
        if (rx1 - rx0) * (ry1 - ry0) >= w * h:  # the whole image: just this rectangle
            return gray_channel(self.image[y0:y1, x0:x1], self.channel, self.polarity)
        cx0, cy0, cx1, cy1, g = self._gray_crop or (0, 0, 0, 0, None)
        if not (cx0 <= x0 and cy0 <= y0 and x1 <= cx1 and y1 <= cy1):
            m = self.kernel_px
            cx0, cy0 = max(min(rx0 - m, x0), 0), max(min(ry0 - m, y0), 0)
            cx1, cy1 = min(max(rx1 + m, x1), w), min(max(ry1 + m, y1), h)
            g = gray_channel(self.image[cy0:cy1, cx0:cx1], self.channel, self.polarity)
            self._gray_crop = (cx0, cy0, cx1, cy1, g)
        return g[y0 - cy0:y1 - cy0, x0 - cx0:x1 - cx0]

    def box(self, box: tuple[int, int, int, int]) -> Darkness:
        """Exact ``Darkness`` parts of ``box`` (x0, y0, x1, y1)."""
        ox, oy = self.region[:2]
        x0, y0, x1, y1 = box[0] + ox, box[1] + oy, box[2] + ox, box[3] + oy
        h, w = self.image.shape[:2]
        if "full" in self._shared or (x1 - x0) * (y1 - y0) > 0.5 * w * h:
            if "full" not in self._shared:
                self._shared["full"] = darkness(self._gray(0, 0, w, h), self.kernel_px, self.eps)
            f = self._shared["full"]
            return Darkness(closed=f.closed[y0:y1, x0:x1], diff=f.diff[y0:y1, x0:x1], eps=f.eps)
        return self._box_exact(x0, y0, x1, y1)

    def _box_exact(self, x0: int, y0: int, x1: int, y1: int) -> Darkness:
        """Darkness of a rectangle of the whole image, processed with a margin of one kernel."""
        h, w = self.image.shape[:2]
        m = self.kernel_px
        ex0, ey0, ex1, ey1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, w), min(y1 + m, h)
        d = darkness(self._gray(ex0, ey0, ex1, ey1), self.kernel_px, self.eps)
        sl = (slice(y0 - ey0, y1 - ey0), slice(x0 - ex0, x1 - ex0))
        return Darkness(closed=d.closed[sl], diff=d.diff[sl], eps=d.eps)

    def ratio(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """``r`` of a box (x0, y0, x1, y1), float32, exact."""
        d = self.box(box)
        return d.ratio((0, 0, d.diff.shape[1], d.diff.shape[0]))

    def coarse(self) -> Darkness:
        """Half-resolution darkness of the region: pixel (i, j) covers pixels (2i..2i+1, 2j..2j+1)."""
        if self._coarse is None:
            g = self._gray(*self.region)
            h, w = g.shape
            if h % 2 or w % 2:  # odd size: repeat the last row / column
                g = cv2.copyMakeBorder(g, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)
            rows = np.minimum(g[0::2], g[1::2])               # 2x2 minimum: of each pair of rows,
            g2 = np.minimum(rows[:, 0::2], rows[:, 1::2])     # then of each pair of columns
            self._coarse = darkness(g2, self.kernel_px // 2 + 1, self.eps)
        return self._coarse


def clip_box(cx: float, cy: float, half: float, w: int, h: int) -> tuple[int, int, int, int]:
    """The box (x0, y0, x1, y1) of half-side ``half`` around the pixel (cx, cy), clipped to a w x h image."""
    x0, y0 = max(int(np.floor(cx - half)), 0), max(int(np.floor(cy - half)), 0)
    x1, y1 = min(int(np.ceil(cx + half)) + 1, w), min(int(np.ceil(cy + half)) + 1, h)
    return x0, y0, x1, y1


def contrast_peak(r: np.ndarray, peak_pixels: int) -> float | np.ndarray:
    """The ``peak_pixels``-th largest value of ``r`` (h, w) (the thread's own contrast), or of each
    channel of ``r`` (h, w, c)."""
    flat = r.reshape(1, -1) if r.ndim == 2 else r.reshape(-1, r.shape[2]).T.copy()  # a row per channel
    if flat.size == 0:
        raise InputError("tip click box is empty")
    k = max(flat.shape[1] - int(peak_pixels), 0)
    peak = np.partition(flat, k, axis=1)[:, k]
    return float(peak[0]) if r.ndim == 2 else peak


def sample_across(image: np.ndarray, origin, points: np.ndarray, normals: np.ndarray,
                  taus: np.ndarray) -> np.ndarray:
    """``image`` (its pixel (0, 0) at ``origin``) sampled across a curve: at ``points + tau * normals``
    for each offset of ``taus``, bilinear, (N, len(taus)); 0 outside the image."""
    xy = points[:, None, :] + taus[None, :, None] * normals[:, None, :] - origin
    return cv2.remap(image, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
