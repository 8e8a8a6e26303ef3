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

"""Thread mask before the contour layers (paper Sec. II-A leaves binarisation open).

Choice
------
A suture thread is a *thin dark* line; tissue, cloth and light vary on larger scales.
The response used is a **relative black-hat** on one grey channel ``g``::

    C = closing(g, k x k square)            # the image with dark structures narrower than k filled in
    r = (C - g) / (C + eps)                 # how much darker than its surroundings, as a fraction

* ``k`` (``binarize.kernel_px``) must exceed the thread width (1X: 2-4 px, 2X: 4-9 px) and
  stays small enough that shadows and large dark areas (wider than ``k``) give no response.
* Dividing by ``C`` makes ``r`` a contrast ratio: dark scenes, over-exposure and soft shadows
  (multiplicative light changes) leave it unchanged. ``eps`` damps the noise of very dark pixels.
* ``channel = "max"`` (max of B, G, R) keeps dark *red* vessels bright (their R is high) while a
  blue-black/green-black/brown thread stays dark in every channel; ``"gray"`` is plain luminance,
  ``"b"``, ``"g"``, ``"r"`` one colour channel. ``"auto"`` (``detect`` resolves it per detection,
  ``choose_channel``) takes a colour channel instead of max only where the thread at the tip click
  has a clearly higher contrast in it: a brightly dyed thread (violet, blue, green) on red tissue
  is bright in B or G, hence in max, but dark in G or R.
* ``polarity = "bright"`` detects a thread lighter than its surroundings (undyed, white) in the
  mirrored min of B, G, R (or luminance), where it is dark. Not automatic: specular highlights on
  tissue and on a dark thread's own core are bright, thin and frequent, so "the brighter of the two"
  would often pick them.

Threshold, local: ``t(x) = max(floor, threshold_frac * min(local_peak(x), peak))`` where
``local_peak`` is the largest ``r`` within ``local_px`` (a grey dilation; capped at ``peak`` so the
dark gaps between specular highlights cannot lift it) and ``floor = floor_frac * peak``, ``peak``
the ``peak_pixels``-th largest ``r`` in the box around the tip click (the thread's own contrast;
a pixel count, not a percentile: the tip may lie near the box edge). The cut is symmetric on both
sides of the thread profile, so the mask's mid-line stays on the centreline. A high fraction
(0.7) keeps the fainter things touching the thread - soft shadows of lifted parts, frayed fibres
at the tip - out of the mask, while the local peak lets the threshold follow the thread where its
contrast drops (over-exposure, highlights); the floor keeps texture and noise out. Holes from the
thread's lighter core highlight are filled (below). With ``peak`` below ``min_peak`` there is no
thread near the click (plain texture or sensor noise) -> NotFoundError. Haze (smoke, a fogged
lens: ``I -> a I + b``) lifts every grey level by ``b``, which a ratio does not cancel: ``r``
shrinks by about ``a C / (a C + b)``; ``detect`` then repeats a failed detection on
``remove_black_level`` copies of the images whose grey range is compressed that way
(``haze_max_range``), their grey channel starting at zero again, with ``haze_min_peak`` for
``min_peak`` (the removal lifts textures too), and only when the thread's contrast in grey levels,
which the removal does not change, stands out of the image's noise (``noise_contrast``,
``haze_min_snr``): a flat, noisy image has a compressed range too. The coarse mask that selects
the band (below) uses ``floor`` alone. ``detect`` repeats the left half once with
``retry_floor_frac`` when the thread found does not reach the grasp click; that pass is meant to
use hysteresis too (``retry_hysteresis``, below).

Hysteresis (``hysteresis`` < 1): band pixels above ``hysteresis * t(x)`` that are connected to
pixels above ``t(x)`` join the mask. It bridges a stretch of the thread whose contrast dips below
``t`` (a highlight on an over-exposed thread cuts the mask there), at the price of a slightly
wider mask and of faint things touching the thread (shadows) joining it - hence off in the first
pass and on in the second, which runs only when the first pass's thread misses the grasp click.

Band
----
Only the part of the image that can hold the thread is processed finely: the connected pieces of
a coarse mask that touch the box around the tip click (the thread from its tip onwards, however
far it runs) or the box around the grasp click, grown by ``band_margin``. The coarse mask is ``r >
floor`` at half resolution (2x2 minimum of the grey channel, half the closing kernel: a thin dark
line keeps its contrast), so the whole image is never processed at full resolution; the exact
``r`` is computed only in the tip box and the band (``ImageDarkness``). In that band ``r``
is upsampled ``contour.upsample`` times (bilinear) and thresholded again, so the closed outline of
a 2-4 px thread has room for an inside; the upsampled mask is dilated by one (upsampled) pixel so
no part of it is thinner than three pixels (a thinner region has no closed one-pixel outline),
and pieces touching only at a corner are joined (``well_composed``). Outside the band counts as
background, so every outline closes (along the band edge where the thread leaves it).
Only the bounding box of the band pixels above the threshold is upsampled and cleaned (upsampled
pixels between sub-threshold pixels cannot pass it), which gives the same mask.
Holes smaller than ``max_hole_area`` or thinner on average than ``max_hole_width`` (a highlight
on the thread) are filled and pieces smaller than ``min_blob_area`` (specks) removed. Areas are
in original pixels squared.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError, NotFoundError


@dataclass
class Band:
    """Upsampled binary mask of a rectangle of the image, and how to map it back.

    A band pixel ``(x, y)`` (column, row) covers original pixel
    ``(x0 + (x + 0.5) / scale - 0.5, y0 + (y + 0.5) / scale - 0.5)``.
    """

    mask: np.ndarray        # uint8 0/1, (scale*h, scale*w)
    darkness: np.ndarray    # float32 relative black-hat ``r`` of the band, original resolution (h, w)
    x0: int
    y0: int
    scale: int
    threshold: float        # the level ``t`` used on ``r``

    @property
    def box(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) of the band in original pixels (x1, y1 exclusive)."""
        h, w = self.darkness.shape
        return self.x0, self.y0, self.x0 + w, self.y0 + h

    def to_original(self, xy: np.ndarray) -> np.ndarray:
        """Band pixel coordinates (N, 2) -> original pixel coordinates (N, 2) float."""
        xy = np.asarray(xy, dtype=np.float64)
        return (xy + 0.5) / self.scale - 0.5 + np.array([self.x0, self.y0], dtype=np.float64)

    def may_hold(self, uv: np.ndarray) -> np.ndarray:
        """(N,) bool: the original pixels ``uv`` (N, 2) are on the mask, or outside the band (where it cannot tell)."""
        xy = np.rint((np.asarray(uv, dtype=np.float64) - [self.x0, self.y0] + 0.5) * self.scale - 0.5)
        h, w = self.mask.shape
        ok = np.all(np.isfinite(xy), axis=1)
        xy = np.where(ok[:, None], xy, -1).astype(np.int64)
        inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
        out = ~inside
        out[inside] = self.mask[xy[inside, 1], xy[inside, 0]] > 0
        return out | ~ok


_CHUNK_BYTES = 1 << 19  # image rows taken at a time by ``gray_channel``: they stay in the cache
_COLOUR_INDEX = {"b": 0, "g": 1, "r": 2}
AUTO_CHANNELS = ("b", "g", "r", "max")  # the choices of ``binarize.channel: auto``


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


def remove_black_level(image: np.ndarray, params) -> np.ndarray | None:
    """The image with its black level taken off every channel (saturating), or ``None`` when it
    does not look hazy or ``binarize.haze_percentile`` is 0. The black level ``L`` and the white
    level ``W`` are that percentile of the grey channel (``gray_channel``, every second row and
    column) from below and from above; the grey channel drops by ``L``, so that an additive haze
    offset is removed and ``r`` measures the contrast above the darkest part of the scene again.
    Hazy means a compressed range: ``(W - L) / W``, the largest ``r`` the image can hold, at most
    ``binarize.haze_max_range`` (haze ``a I + b`` turns a range ``L0..W0`` into ``a (W0 - L0) /
    (a W0 + b)``: 0.53 for ``0.4 I + 90`` on a full range, less on a scene with no black or no
    white). A clear scene with a high black level keeps its image: the removal would lift the
    contrast of every texture near a stray click over the thresholds, not only the thread's."""
    b = params.binarize
    if b.haze_percentile <= 0:
        return None
    g = gray_channel(image[::2, ::2], b.channel, b.polarity).ravel()
    k = min(int(b.haze_percentile / 100.0 * g.size), g.size - 1)
    part = np.partition(g, (k, g.size - 1 - k))
    level, white = float(part[k]), float(part[g.size - 1 - k])
    if level == 0 or white - level > b.haze_max_range * white:
        return None
    # the grey channel of a bright thread is mirrored: its black level is the image's white level
    op = cv2.add if b.polarity == "bright" else cv2.subtract
    return op(image, (level,) * 4)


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
    Box coordinates are relative to ``region``.
    """

    def __init__(self, image: np.ndarray, params, region: tuple[int, int, int, int] | None = None):
        b = params.binarize
        self.image, self.channel, self.polarity = image, b.channel, b.polarity
        self.kernel_px, self.eps = int(b.kernel_px), float(b.eps)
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


def _clip_box(cx: float, cy: float, half: float, w: int, h: int) -> tuple[int, int, int, int]:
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


def choose_channel(image: np.ndarray, tip_click, params) -> str:
    """The channel for ``binarize.channel: auto``: of ``AUTO_CHANNELS``, the one in which the thread
    at the tip click stands out most, i.e. with the highest ``contrast_peak`` in the tip click's box
    (``ccic.roi_size``); ``max`` unless another beats it by the factor ``binarize.auto_margin``.
    A brightly dyed thread (violet, blue, green) on red tissue is bright in B or G and shows
    little contrast in ``max``; one colour channel shows it far better. The contrasts are compared
    at half resolution, as ``ImageDarkness.coarse`` has them (2x2 minimum, half the closing kernel,
    a quarter of ``peak_pixels``), on the box plus one kernel only, all channels at once. A
    single-channel image has only one choice (``max``). A colour channel clipped at its top level
    on a share of the box more than ``binarize.auto_clip_gap`` below max's is left out: over-exposed
    tissue is flat white in max, the thread dark against it, while a channel that clips less
    there shows the tissue's texture and highlights with a contrast close to the thread's."""
    b = params.binarize
    if image.ndim == 2:
        return "max"
    h, w = image.shape[:2]
    x0, y0, x1, y1 = _clip_box(tip_click[0], tip_click[1], params.ccic.roi_size / 2.0, w, h)
    m = int(b.kernel_px)
    cx0, cy0 = max(x0 - m, 0), max(y0 - m, 0)
    cx1, cy1 = min(x1 + m, w), min(y1 + m, h)
    cx1, cy1 = cx1 - (cx1 - cx0) % 2, cy1 - (cy1 - cy0) % 2  # even sides: exact halving below
    crop = image[cy0:cy1, cx0:cx1]
    if b.polarity == "bright":  # the thread dark in the mirror image (``gray_channel``)
        crop = cv2.bitwise_not(crop)
    grey = gray_channel(crop, "max")
    planes = cv2.cvtColor(crop, cv2.COLOR_BGR2BGRA)  # B, G, R and their max: ``AUTO_CHANNELS``
    cv2.insertChannel(grey, planes, 3)
    # share of each channel clipped at its top level (none in a colour channel where max has none)
    top = float(np.iinfo(grey.dtype).max)
    clipped = np.zeros(4)
    if cv2.countNonZero(cv2.compare(grey, top, cv2.CMP_GE)) > b.auto_clip_gap * grey.size:
        clipped = np.array(cv2.mean(cv2.compare(planes, np.full(4, top), cv2.CMP_GE))) / 255.0
    # 2x2 minimum (as ``ImageDarkness.coarse``; OpenCV is faster on four channels): the minimum of
    # the block from each pixel, taken at the even pixels
    planes = cv2.erode(planes, np.ones((2, 2), np.uint8), anchor=(0, 0))
    planes = cv2.resize(planes, ((cx1 - cx0) // 2, (cy1 - cy0) // 2), interpolation=cv2.INTER_NEAREST)
    box = ((x0 - cx0) // 2, (y0 - cy0) // 2, (min(x1, cx1) - cx0 + 1) // 2, (min(y1, cy1) - cy0 + 1) // 2)
    r = darkness(planes, m // 2 + 1, float(b.eps)).ratio(box)
    peaks = contrast_peak(r, max(int(b.peak_pixels) // 4, 1))
    peaks[:3][clipped[:3] < clipped[3] - b.auto_clip_gap] = -np.inf  # texture that max clips away
    best = int(np.argmax(peaks))
    return AUTO_CHANNELS[best] if peaks[best] > b.auto_margin * peaks[-1] else "max"


def noise_contrast(image: np.ndarray, tip_click, params) -> float:
    """The thread's black-hat contrast in grey levels at the tip click (the ``peak_pixels``-th
    largest ``closing(g) - g`` in its box, ``ccic.roi_size``) over the noise of the grey channel
    ``g`` there (robust: ``1.4826 median |g(x + 1) - g(x)| / sqrt(2)``, at least one grey level).
    Taking a black level off (``remove_black_level``) changes neither (but for pixels under the
    level, clipped at 0), while it lifts the relative darkness ``r`` of plain sensor noise as
    much as a thread's: noise peaks at about 5 times its own level in a box of 200 x 200 pixels."""
    h, w = image.shape[:2]
    box = _clip_box(tip_click[0], tip_click[1], params.ccic.roi_size / 2.0, w, h)
    d = ImageDarkness(image, params).box(box)
    g = d.closed.astype(np.int32) - d.diff               # the grey channel of the box
    step = 257.0 if image.dtype == np.uint16 else 1.0
    noise = max(1.4826 / np.sqrt(2.0) * float(np.median(np.abs(np.diff(g, axis=1)))), step)
    return contrast_peak(d.diff.astype(np.float32), params.binarize.peak_pixels) / noise


def _quantile(values: np.ndarray, q: float) -> float:
    """The ``q`` quantile of a 1-D array (lower value; a partition, ~50x faster than ``np.quantile``)."""
    k = int(q * (values.size - 1))
    return float(np.partition(values, k)[k])


def plain_min_peak(box_r: np.ndarray, params) -> float:
    """The contrast a thread needs near the tip click: ``min_peak``, or on a plain background
    less, down to ``min_contrast``: ``plain_margin`` times the ``plain_quantile`` of the box's
    darkness ``box_r`` (thread included: a thread covers about a hundredth of its box), when
    ``plain_hysteresis`` < 1 (the plain-background rules are on). A faint thin thread on flat
    grey (0.14 of relative darkness, the background's 99th percentile 0.01) is found; on tissue
    or cloth that level is above ``min_peak``, which stays."""
    if params.plain_hysteresis >= 1.0:
        return float(params.min_peak)
    level = params.plain_margin * _quantile(box_r[::2, ::2].ravel(), params.plain_quantile)
    return float(max(params.min_contrast, min(params.min_peak, level)))


def threshold_level(r: ImageDarkness, box: tuple[int, int, int, int], params) -> tuple[float, float]:
    """(``t`` = ``max(min_contrast, threshold_frac * peak)``, floor ``max(min_contrast, floor_frac * peak)``),
    ``peak`` the ``contrast_peak`` of ``r`` in the box."""
    box_r = r.ratio(box)
    peak = contrast_peak(box_r, params.peak_pixels)
    least = plain_min_peak(box_r, params)
    if peak < least:
        raise NotFoundError(f"nothing near the tip click is darker than its surroundings by {least:.0%}")
    return (max(params.min_contrast, params.threshold_frac * peak),
            max(params.min_contrast, params.floor_frac * peak))


def local_threshold(band_r: np.ndarray, frac: float, floor: float, size: int, peak: float) -> np.ndarray:
    """Per-pixel threshold ``max(floor, frac * min(local peak, peak))``, local peak = max of ``r``
    in a ``size`` x ``size`` window (float32). The cap at the thread's own contrast ``peak`` stops
    the dark gaps between specular highlights (very high ``r``) from raising the threshold over
    the thread next to them."""
    local = cv2.dilate(band_r, cv2.getStructuringElement(cv2.MORPH_RECT, (size, size)))
    np.minimum(local, np.float32(peak), out=local)
    local *= np.float32(frac)
    return np.maximum(local, np.float32(floor), out=local)


def hysteresis(q: np.ndarray, low: float) -> np.ndarray:
    """Hysteresis on ``q = r / t(x)`` (mask = ``q > 1``): pixels above ``low`` joined (8-connected,
    through pixels above ``low``) to a pixel above 1 have their ``q`` divided by ``low``, i.e. the
    threshold drops to ``low t(x)`` along the thread, so a stretch whose contrast dips (a highlight
    on an over-exposed thread) does not cut the mask; unattached faint things keep ``t(x)``.
    ``low >= 1``: no change."""
    if low >= 1.0:
        return q
    weak = (q > low).view(np.uint8)
    x, y, w, h = cv2.boundingRect(weak)
    if w == 0:
        return q
    n, labels = cv2.connectedComponents(weak[y:y + h, x:x + w], connectivity=8)
    keep = np.zeros(n, bool)
    keep[labels[q[y:y + h, x:x + w] > 1.0]] = True
    keep[0] = False
    out = q.copy()
    sub = out[y:y + h, x:x + w]
    np.divide(sub, np.float32(low), out=sub, where=keep[labels])
    return out


def band_hysteresis(band_r: np.ndarray, t: float, b, hidden=None) -> float:
    """The hysteresis of a band: ``b.hysteresis``, or ``b.plain_hysteresis`` where the background
    is plain: the ``plain_quantile`` of the darkness of the band's pixels under the threshold ``t``
    (every fourth pixel of each axis) is under ``plain_level`` times ``t``. Texture and noise put
    that quantile near the threshold (tissue, cloth: 0.26-0.66 t), and the hysteresis stays (it
    would join texture and widen the mask); a flat grey or white background leaves it near 0
    (0-0.17 t), and a thin thread whose contrast fades along it (shading, a glint) stays one
    piece down to the lower level. ``hidden() -> uint8 | None``: the band's pixels whose texture
    the exposure clipped away (``exposure_clipped``), asked for only when the band looks plain, and
    left out of the sample (``plain_sample``; their darkness is 0, so leaving them out can only
    show texture)."""
    if b.plain_hysteresis >= b.hysteresis:
        return float(b.hysteresis)
    for mask in (None, hidden):
        below = plain_sample(band_r, t, mask() if callable(mask) else mask)
        if below.size == 0 or _quantile(below, b.plain_quantile) >= b.plain_level * t:
            return float(b.hysteresis)
    return float(b.plain_hysteresis)


def plain_sample(band_r: np.ndarray, t: float, hidden: np.ndarray | None) -> np.ndarray:
    """The darkness of the band's pixels under ``t`` that ``band_hysteresis`` judges: every fourth
    pixel of each axis, or, when some are ``hidden`` (clipped by the exposure: flat whatever the
    surface holds, their darkness 0 would make textured tissue under a bright light look plain),
    every pixel that is not (they may be few). Empty: nothing to judge by, no plain background."""
    sample = band_r[::4, ::4]
    if hidden is None or not cv2.countNonZero(hidden[::4, ::4]):
        return sample[sample < t]
    return band_r[(band_r < t) & (hidden == 0)]


def exposure_clipped(image: np.ndarray, box: tuple[int, int, int, int], params) -> np.ndarray | None:
    """uint8 mask of the pixels of ``image[box]`` (x0, y0, x1, y1) whose grey channel
    (``gray_channel``) is clipped at its top level while another colour channel is not: an
    over-exposed coloured surface (tissue), whose texture the clipping hid, not a white (or, for
    ``polarity: bright``, black) background, which is flat in every channel. ``None`` for a
    single-channel image or when nothing is clipped."""
    if image.ndim == 2:
        return None
    b = params.binarize
    x0, y0, x1, y1 = box
    crop = image[y0:y1, x0:x1]
    grey = gray_channel(crop, b.channel, b.polarity)
    top = np.iinfo(grey.dtype).max
    if cv2.minMaxLoc(grey)[1] < top:
        return None
    clipped = cv2.compare(grey, top, cv2.CMP_GE)
    # the other extreme of the channels, mirrored when the grey channel is not: flat where it is 0
    # (a dark thread: not(min(B, G, R)), the min at the top level; a bright one: max(B, G, R) at 0)
    flat = cv2.compare(gray_channel(crop, "max", "bright" if b.polarity == "dark" else "dark"), 0, cv2.CMP_LE)
    return cv2.bitwise_and(clipped, cv2.bitwise_not(flat))


class TextureError(NotFoundError):
    """The mask at the clicks is texture (cloth weave, dark clutter), not a thread
    (``binarize.max_mask_share``); a larger RoI around the same clicks holds the same texture."""


def _refuse_texture(mask: np.ndarray, size: int, params, covers: str) -> None:
    """``TextureError`` when ``mask`` covers more than ``binarize.max_mask_share`` of ``size`` pixels;
    ``covers`` (with ``{:.0%}`` for the share) completes the message."""
    share = cv2.countNonZero(mask) / max(size, 1)
    if share > params.binarize.max_mask_share:
        raise TextureError("the clicks are on texture, not on a thread: " + covers.format(share))


_OUTLINE_DENSITY = 0.02  # ``select_band``: a half-resolution mask denser than this is labelled, not outlined


def select_band(mask_half: np.ndarray, boxes: list[tuple[int, int, int, int]], margin: int,
                shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Bounding box (original pixels) of the connected pieces of the half-resolution mask
    ``mask_half`` touching any of ``boxes``, plus margin; ``shape`` = (h, w) of the original.

    Labelling at half resolution (4x fewer pixels) gives the box to within one pixel, which the
    margin covers. In a sparse mask (at most ``_OUTLINE_DENSITY`` of it set: a thin structure) the
    pieces are found by their outer outlines, far cheaper than labelling every pixel; a piece
    touches a box when its outline does, or - only if some box holds mask pixels but no outline
    point - by connected-component labels. A denser mask (clutter: thousands of pieces, whose
    outlines cost up to a hundred times the labelling) is labelled at once; both give the same box.
    """
    h, w = shape
    cboxes = [(x0 // 2, y0 // 2, (x1 + 1) // 2, (y1 + 1) // 2) for x0, y0, x1, y1 in boxes]
    exact = cv2.countNonZero(mask_half) <= _OUTLINE_DENSITY * mask_half.size
    if exact:
        outlines, _ = cv2.findContours(mask_half, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if outlines:
            pts = np.concatenate(outlines)[:, 0, :]
            ids = np.repeat(np.arange(len(outlines)), [len(c) for c in outlines])
        else:
            pts, ids = np.zeros((0, 2), np.int32), np.zeros(0, np.int64)
        keep = np.zeros(len(outlines), bool)
        for x0, y0, x1, y1 in cboxes:
            inside = (pts[:, 0] >= x0) & (pts[:, 0] < x1) & (pts[:, 1] >= y0) & (pts[:, 1] < y1)
            if inside.any():
                keep[ids[inside]] = True
            elif cv2.countNonZero(mask_half[y0:y1, x0:x1]):  # a box inside a piece, away from its outline
                exact = False
    if exact:
        if not keep.any():
            raise NotFoundError("no dark thin structure near the clicks")
        sel = pts[keep[ids]]
        bx0, by0 = 2 * sel.min(axis=0)
        bx1, by1 = 2 * (sel.max(axis=0) + 1)
    else:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask_half, connectivity=8)
        keep = np.zeros(n, bool)
        for x0, y0, x1, y1 in cboxes:
            keep[np.unique(labels[y0:y1, x0:x1])] = True
        keep[0] = False
        if not keep.any():
            raise NotFoundError("no dark thin structure near the clicks")
        st = stats[keep]
        bx0, by0 = 2 * st[:, cv2.CC_STAT_LEFT].min(), 2 * st[:, cv2.CC_STAT_TOP].min()
        bx1 = 2 * (st[:, cv2.CC_STAT_LEFT] + st[:, cv2.CC_STAT_WIDTH]).max()
        by1 = 2 * (st[:, cv2.CC_STAT_TOP] + st[:, cv2.CC_STAT_HEIGHT]).max()
    for x0, y0, x1, y1 in boxes:  # the click boxes themselves stay inside the band
        bx0, by0, bx1, by1 = min(bx0, x0), min(by0, y0), max(bx1, x1), max(by1, y1)
    return (max(int(bx0) - margin, 0), max(int(by0) - margin, 0),
            min(int(bx1) + margin, w), min(int(by1) + margin, h))


def well_composed(mask: np.ndarray, max_passes: int = 4) -> np.ndarray:
    """Fill one pixel of every 2x2 block whose two set pixels touch only diagonally (in place).

    A region joined through a corner has no closed outline with two neighbours per pixel; after
    this every 8-connection between set pixels is also a 4-connection. ``mask`` is uint8 0/1.
    """
    for _ in range(max_passes):
        a, b = mask[:-1, :-1], mask[:-1, 1:]
        c, d = mask[1:, :-1], mask[1:, 1:]
        # |a + d - b - c| is 2 exactly in the 2x2 blocks with only the two pixels of one diagonal
        # set (three OpenCV passes; the maximum tells whether there is any); the few such blocks
        # are listed within their bounding box (findNonZero is slow on a large image)
        s = cv2.add(a, d)
        cv2.absdiff(s, cv2.add(b, c), dst=s)
        if cv2.minMaxLoc(s)[1] < 2:
            break
        hit = cv2.threshold(s, 1, 1, cv2.THRESH_BINARY)[1]
        bx, by, bw, bh = cv2.boundingRect(hit)
        nz = cv2.findNonZero(hit[by:by + bh, bx:bx + bw])
        x, y = nz[:, 0, 0] + bx, nz[:, 0, 1] + by
        diag = a[y, x] > 0          # a and d set: fill b; else b and c set: fill a
        b[y[diag], x[diag]] = 1
        a[y[~diag], x[~diag]] = 1
    return mask


def clean_mask(mask: np.ndarray, max_hole_area: float, min_blob_area: float, max_hole_width: float = 0.0) -> np.ndarray:
    """Fill holes smaller than ``max_hole_area`` or thinner than ``max_hole_width`` (mean width
    ``2 area / perimeter``: a highlight stripe along the thread, not the inside of a loop) and drop
    pieces smaller than ``min_blob_area`` (px^2, px)."""
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return mask
    hier = hierarchy[0]
    areas = np.array([cv2.contourArea(c) for c in contours])
    holes = [c for c, hr, a in zip(contours, hier, areas) if hr[3] >= 0 and
             (a < max_hole_area or 2.0 * a < max_hole_width * cv2.arcLength(c, True))]
    specks = [c for c, hr, a in zip(contours, hier, areas) if hr[3] < 0 and a < min_blob_area]
    if holes:
        cv2.drawContours(mask, holes, -1, 1, thickness=cv2.FILLED)
    if specks:
        cv2.drawContours(mask, specks, -1, 0, thickness=cv2.FILLED)
        cv2.drawContours(mask, specks, -1, 0, thickness=1)
    return mask


def darkness_image(image: np.ndarray, params) -> ImageDarkness:
    """``r`` (module docstring) of the whole image, computed lazily per box (``ImageDarkness``)."""
    return ImageDarkness(image, params)


def band_extent(r: ImageDarkness, params, tip_click, grasp_click=None, roi_size: int | None = None
                ) -> tuple[float, float, tuple[int, int, int, int]]:
    """The coarse stage of ``binarize``: ``(t, floor, (x0, y0, x1, y1))``, the threshold, its floor and
    the band (module docstring, "Band") for the clicks, in the coordinates of ``r``. Raises
    ``NotFoundError`` when nothing dark and thin is near the clicks, ``TextureError`` when the coarse mask covers
    more than ``binarize.max_mask_share`` of the tip click's box: texture (cloth weave, dark
    clutter), whose thousands of pieces would cost seconds in the later stages (a thread covers a
    tenth of its box at most: the true clicks of the benchmark scenes)."""
    b = params.binarize
    h, w = r.shape
    roi = params.ccic.roi_size if roi_size is None else roi_size
    tip_box = _clip_box(tip_click[0], tip_click[1], roi / 2.0, w, h)
    t, floor = threshold_level(r, tip_box, b)
    boxes = [tip_box]
    if grasp_click is not None:
        boxes.append(_clip_box(grasp_click[0], grasp_click[1], params.keypoints.roi_size / 2.0, w, h))
    mask = r.coarse().mask(floor)
    x0, y0, x1, y1 = tip_box
    in_box = mask[y0 // 2:(y1 + 1) // 2, x0 // 2:(x1 + 1) // 2]
    _refuse_texture(in_box, in_box.size, params, "dark structure covers {:.0%} of the tip click's box")
    return t, floor, select_band(mask, boxes, b.band_margin, (h, w))


def _offset(box: tuple[int, int, int, int], region: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    return box[0] + region[0], box[1] + region[1], box[2] + region[0], box[3] + region[1]


def band_mask(r: ImageDarkness, params, t: float, floor: float, box: tuple[int, int, int, int]) -> Band:
    """The fine stage of ``binarize``: the thresholded, upsampled and cleaned mask of the band ``box``
    of ``r`` for the threshold ``t`` and floor ``floor`` of ``band_extent``. Raises ``TextureError``
    when the mask covers more than ``binarize.max_mask_share`` of the band: a thread is thin, and its
    band holds at least the click boxes (a straight thread of 12 px, the widest the working scale
    keeps, covers under a tenth of it: test_binarize); texture at the clicks (cloth, tissue at a
    low threshold) covers more, and its thousands of pieces would cost seconds in every later stage."""
    b = params.binarize
    s = int(params.contour.upsample)
    band_r = r.ratio(box)
    local = local_threshold(band_r, b.threshold_frac, floor, b.local_px, t / b.threshold_frac)

    def hidden():
        return exposure_clipped(r.image, _offset(box, r.region), params)
    q = hysteresis(np.divide(band_r, local, out=local), band_hysteresis(band_r, t, b, hidden))
    # upsampled pixels between band pixels that are all below the threshold stay background:
    # upsample and clean only the bounding box of the pixels above it (plus two pixels)
    bh, bw = q.shape
    mask = np.zeros((bh * s, bw * s), np.uint8)
    hx, hy, hw, hh = cv2.boundingRect((q > 1.0).view(np.uint8))
    if hw > 0:
        cx0, cy0, cx1, cy1 = max(hx - 2, 0), max(hy - 2, 0), min(hx + hw + 2, bw), min(hy + hh + 2, bh)
        qc = q[cy0:cy1, cx0:cx1]
        up = qc if s == 1 else cv2.resize(qc, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)
        crop = mask[cy0 * s:cy1 * s, cx0 * s:cx1 * s]  # a view: dilated into and cleaned in place
        cv2.dilate((up > 1.0).view(np.uint8), np.ones((3, 3), np.uint8), dst=crop)
        # before the cleaning, whose cost grows with the pieces of texture
        _refuse_texture(crop, mask.size, params, "the mask covers {:.0%} of the band around them")
        well_composed(clean_mask(crop, b.max_hole_area * s * s, b.min_blob_area * s * s, b.max_hole_width * s))
    return Band(mask=mask, darkness=band_r, x0=box[0], y0=box[1], scale=s, threshold=t)


def binarize(image: np.ndarray, params, tip_click, grasp_click=None, roi_size: int | None = None,
             r: ImageDarkness | None = None) -> Band:
    """Thread mask of the band around the clicks (module docstring), upsampled ``contour.upsample``x:
    ``band_mask`` of ``band_extent``.

    ``tip_click``/``grasp_click`` are original (u, v) pixels; ``roi_size`` is the side of the box
    around the tip click whose pieces seed the band (default ``ccic.roi_size``). ``r`` may pass a
    precomputed ``darkness_image`` (e.g. for a second RoI pass). Raises ``NotFoundError`` when
    nothing dark and thin is near the clicks.
    """
    if r is None:
        r = darkness_image(image, params)
    t, floor, box = band_extent(r, params, tip_click, grasp_click, roi_size)
    return band_mask(r, params, t, floor, box)
