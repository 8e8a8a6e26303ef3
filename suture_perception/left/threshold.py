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


"""Thresholds of binarisation (``left/binarize.py``'s docstring, "Threshold" and "Hysteresis"): the
level ``t`` and its floor from the contrast at the tip click (``threshold_level``, ``plain_min_peak``),
the local threshold ``t(x)`` (``local_threshold``), the hysteresis and when a plain background lowers it
(``hysteresis``, ``band_hysteresis``, ``plain_sample``), and the pixels the exposure clipped
(``exposure_clipped``)."""
from __future__ import annotations

import cv2
import numpy as np

from ..errors import NotFoundError
from ..params import BinarizeConfig
from .darkness import ImageDarkness, contrast_peak, gray_channel


def _quantile(values: np.ndarray, q: float) -> float:
    """The ``q`` quantile of a 1-D array (lower value; a partition, ~50x faster than ``np.quantile``)."""
    k = int(q * (values.size - 1))
    return float(np.partition(values, k)[k])


def plain_min_peak(box_r: np.ndarray, cfg: BinarizeConfig) -> float:
    """The contrast a thread needs near the tip click: ``min_peak``, or on a plain background
    less, down to ``min_contrast``: ``plain_margin`` times the ``plain_quantile`` of the box's
    darkness ``box_r`` (thread included: a thread covers about a hundredth of its box), when
    ``plain_hysteresis`` < 1 (the plain-background rules are on). A faint thin thread on flat
    grey (0.14 of relative darkness, the background's 99th percentile 0.01) is found; on tissue
    or cloth that level is above ``min_peak``, which stays."""
    if cfg.plain_hysteresis >= 1.0:
        return float(cfg.min_peak)
    level = cfg.plain_margin * _quantile(box_r[::2, ::2].ravel(), cfg.plain_quantile)
    return float(max(cfg.min_contrast, min(cfg.min_peak, level)))


def threshold_level(r: ImageDarkness, box: tuple[int, int, int, int], cfg: BinarizeConfig) -> tuple[float, float]:
    """(``t`` = ``max(min_contrast, threshold_frac * peak)``, floor ``max(min_contrast, floor_frac * peak)``),
    ``peak`` the ``contrast_peak`` of ``r`` in the box."""
    box_r = r.ratio(box)
    peak = contrast_peak(box_r, cfg.peak_pixels)
    least = plain_min_peak(box_r, cfg)
    if peak < least:
        raise NotFoundError(f"nothing near the tip click is darker than its surroundings by {least:.0%}")
    return (max(cfg.min_contrast, cfg.threshold_frac * peak),
            max(cfg.min_contrast, cfg.floor_frac * peak))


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


def band_hysteresis(band_r: np.ndarray, t: float, cfg: BinarizeConfig, hidden=None) -> float:
    """The hysteresis of a band: ``cfg.hysteresis``, or ``cfg.plain_hysteresis`` where the background
    is plain: the ``plain_quantile`` of the darkness of the band's pixels under the threshold ``t``
    (every fourth pixel of each axis) is under ``plain_level`` times ``t``. Texture and noise put
    that quantile near the threshold (tissue, cloth: 0.26-0.66 t), and the hysteresis stays (it
    would join texture and widen the mask); a flat grey or white background leaves it near 0
    (0-0.17 t), and a thin thread whose contrast fades along it (shading, a glint) stays one
    piece down to the lower level. ``hidden() -> uint8 | None``: the band's pixels whose texture
    the exposure clipped away (``exposure_clipped``), asked for only when the band looks plain, and
    left out of the sample (``plain_sample``; their darkness is 0, so leaving them out can only
    show texture)."""
    if cfg.plain_hysteresis >= cfg.hysteresis:
        return float(cfg.hysteresis)
    for mask in (None, hidden):
        below = plain_sample(band_r, t, mask() if callable(mask) else mask)
        if below.size == 0 or _quantile(below, cfg.plain_quantile) >= cfg.plain_level * t:
            return float(cfg.hysteresis)
    return float(cfg.plain_hysteresis)


def plain_sample(band_r: np.ndarray, t: float, hidden: np.ndarray | None) -> np.ndarray:
    """The darkness of the band's pixels under ``t`` that ``band_hysteresis`` judges: every fourth
    pixel of each axis, or, when some are ``hidden`` (clipped by the exposure: flat whatever the
    surface holds, their darkness 0 would make textured tissue under a bright light look plain),
    every pixel that is not (they may be few). Empty: nothing to judge by, no plain background."""
    sample = band_r[::4, ::4]
    if hidden is None or not cv2.countNonZero(hidden[::4, ::4]):
        return sample[sample < t]
    return band_r[(band_r < t) & (hidden == 0)]


def exposure_clipped(image: np.ndarray, box: tuple[int, int, int, int], cfg: BinarizeConfig) -> np.ndarray | None:
    """uint8 mask of the pixels of ``image[box]`` (x0, y0, x1, y1) whose grey channel
    (``gray_channel``) is clipped at its top level while another colour channel is not: an
    over-exposed coloured surface (tissue), whose texture the clipping hid, not a white (or, for
    ``polarity: bright``, black) background, which is flat in every channel. ``None`` for a
    single-channel image or when nothing is clipped."""
    if image.ndim == 2:
        return None
    x0, y0, x1, y1 = box
    crop = image[y0:y1, x0:x1]
    grey = gray_channel(crop, cfg.channel, cfg.polarity)
    top = np.iinfo(grey.dtype).max
    if cv2.minMaxLoc(grey)[1] < top:
        return None
    clipped = cv2.compare(grey, top, cv2.CMP_GE)
    # the other extreme of the channels, mirrored when the grey channel is not: flat where it is 0
    # (a dark thread: not(min(B, G, R)), the min at the top level; a bright one: max(B, G, R) at 0)
    flat = cv2.compare(gray_channel(crop, "max", "bright" if cfg.polarity == "dark" else "dark"), 0, cv2.CMP_LE)
    return cv2.bitwise_and(clipped, cv2.bitwise_not(flat))
