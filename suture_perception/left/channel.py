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


"""The image binarisation reads (``left/binarize.py``'s docstring): the channel for ``binarize.channel:
auto`` (``choose_channel``), and for haze the image with its black level removed (``remove_black_level``)
and the thread's contrast over the noise (``noise_contrast``)."""
from __future__ import annotations

import cv2
import numpy as np

from ..params import BinarizeConfig, CcicConfig
from .darkness import ImageDarkness, clip_box, contrast_peak, darkness, gray_channel

AUTO_CHANNELS = ("b", "g", "r", "max")  # the choices of ``binarize.channel: auto``


def remove_black_level(image: np.ndarray, cfg: BinarizeConfig) -> np.ndarray | None:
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
    if cfg.haze_percentile <= 0:
        return None
    g = gray_channel(image[::2, ::2], cfg.channel, cfg.polarity).ravel()
    k = min(int(cfg.haze_percentile / 100.0 * g.size), g.size - 1)
    part = np.partition(g, (k, g.size - 1 - k))
    level, white = float(part[k]), float(part[g.size - 1 - k])
    if level == 0 or white - level > cfg.haze_max_range * white:
        return None
    # the grey channel of a bright thread is mirrored: its black level is the image's white level
    op = cv2.add if cfg.polarity == "bright" else cv2.subtract
    return op(image, (level,) * 4)


def choose_channel(image: np.ndarray, tip_click, cfg: BinarizeConfig, ccic: CcicConfig,
                   ranked: bool = False) -> str | list[str]:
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
    there shows the tissue's texture and highlights with a contrast close to the thread's.
    ``ranked``: the order to try them in (``_ranked``), the choice first."""
    if image.ndim == 2:
        return ["max"] if ranked else "max"
    h, w = image.shape[:2]
    x0, y0, x1, y1 = clip_box(tip_click[0], tip_click[1], ccic.roi_size / 2.0, w, h)
    m = int(cfg.kernel_px)
    cx0, cy0 = max(x0 - m, 0), max(y0 - m, 0)
    cx1, cy1 = min(x1 + m, w), min(y1 + m, h)
    cx1, cy1 = cx1 - (cx1 - cx0) % 2, cy1 - (cy1 - cy0) % 2  # even sides: exact halving below
    crop = image[cy0:cy1, cx0:cx1]
    if cfg.polarity == "bright":  # the thread dark in the mirror image (``gray_channel``)
        crop = cv2.bitwise_not(crop)
    grey = gray_channel(crop, "max")
    planes = cv2.cvtColor(crop, cv2.COLOR_BGR2BGRA)  # B, G, R and their max: ``AUTO_CHANNELS``
    cv2.insertChannel(grey, planes, 3)
    # share of each channel clipped at its top level (none in a colour channel where max has none)
    top = float(np.iinfo(grey.dtype).max)
    clipped = np.zeros(4)
    if cv2.countNonZero(cv2.compare(grey, top, cv2.CMP_GE)) > cfg.auto_clip_gap * grey.size:
        clipped = np.array(cv2.mean(cv2.compare(planes, np.full(4, top), cv2.CMP_GE))) / 255.0
    # 2x2 minimum (as ``ImageDarkness.coarse``; OpenCV is faster on four channels): the minimum of
    # the block from each pixel, taken at the even pixels
    planes = cv2.erode(planes, np.ones((2, 2), np.uint8), anchor=(0, 0))
    planes = cv2.resize(planes, ((cx1 - cx0) // 2, (cy1 - cy0) // 2), interpolation=cv2.INTER_NEAREST)
    box = ((x0 - cx0) // 2, (y0 - cy0) // 2, (min(x1, cx1) - cx0 + 1) // 2, (min(y1, cy1) - cy0 + 1) // 2)
    r = darkness(planes, m // 2 + 1, float(cfg.eps)).ratio(box)
    peaks = contrast_peak(r, max(int(cfg.peak_pixels) // 4, 1))
    peaks[:3][clipped[:3] < clipped[3] - cfg.auto_clip_gap] = -np.inf  # texture that max clips away
    best = int(np.argmax(peaks))
    choice = AUTO_CHANNELS[best] if peaks[best] > cfg.auto_margin * peaks[-1] else "max"
    return _ranked(peaks, choice, float(cfg.auto_margin)) if ranked else choice


def _ranked(peaks: np.ndarray, choice: str, margin: float) -> list[str]:
    """The channels to try: ``choice``, then the other colour channels whose contrast at the tip click is
    within ``margin`` of the best one's (a red thread is about as dark in B as in G: which one shows its
    pale or glinting stretches whole is not told by the contrast peak, which the darkest stretch in the
    box sets), best first, then max."""
    order = [AUTO_CHANNELS[i] for i in np.argsort(-peaks[:3], kind="stable")
             if np.isfinite(peaks[i]) and peaks[i] * margin >= np.max(peaks[:3])]
    return list(dict.fromkeys([choice] + (order if choice != "max" else []) + ["max"]))


def noise_contrast(image: np.ndarray, tip_click, cfg: BinarizeConfig, ccic: CcicConfig) -> float:
    """The thread's black-hat contrast in grey levels at the tip click (the ``peak_pixels``-th
    largest ``closing(g) - g`` in its box, ``ccic.roi_size``) over the noise of the grey channel
    ``g`` there (robust: ``1.4826 median |g(x + 1) - g(x)| / sqrt(2)``, at least one grey level).
    Taking a black level off (``remove_black_level``) changes neither (but for pixels under the
    level, clipped at 0), while it lifts the relative darkness ``r`` of plain sensor noise as
    much as a thread's: noise peaks at about 5 times its own level in a box of 200 x 200 pixels."""
    h, w = image.shape[:2]
    box = clip_box(tip_click[0], tip_click[1], ccic.roi_size / 2.0, w, h)
    d = ImageDarkness(image, cfg).box(box)
    g = d.closed.astype(np.int32) - d.diff               # the grey channel of the box
    step = 257.0 if image.dtype == np.uint16 else 1.0
    noise = max(1.4826 / np.sqrt(2.0) * float(np.median(np.abs(np.diff(g, axis=1)))), step)
    return contrast_peak(d.diff.astype(np.float32), cfg.peak_pixels) / noise
