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

"""The appearance checks of ``verify``: does the clicked structure look like a suture's cut end, or like a vessel
or another dark line of the tissue that clicks on no thread found? ``tip_run_widths``: how far the structure's
dark ridge goes on past the left tip (a cut thread stops there; a vessel found part-way goes on).
``tissue_hue``: whether the structure darkens the tissue as more of the tissue's own pigment does (a vessel: least
in the tissue's brightest channel) or as a dyed or black thread does. What each check measures: the ``verify``
module docstring. Pure core: numpy + OpenCV."""
from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..geometry.polyline import arc_length
from ..left.darkness import sample_across
from .verify_image import ThreadMask, _end_direction, normals

if TYPE_CHECKING:  # only named in annotations
    from ..params import BinarizeConfig, VerifyConfig


def _head(uv: np.ndarray, arc: float) -> int:
    """How many points of ``uv`` from its start span ``arc`` (px) and one more (at least two)."""
    step = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    return max(int(np.searchsorted(np.cumsum(step), arc)) + 2, 2)


def _own_darkness(mask: ThreadMask, uv: np.ndarray, width: float, half: np.ndarray) -> float:
    """The thread's darkness near its tip: the median, over one to five widths of ``uv`` from the tip, of the
    darkest value of ``mask.r`` within ``half`` across the curve."""
    s = arc_length(uv)
    near = (s >= width) & (s <= 5.0 * width + 2.0)
    near = near if near.sum() >= 2 else np.ones(len(uv), bool)
    return float(np.median(sample_across(mask.r, (mask.x0, mask.y0), uv[near], normals(uv)[near], half).max(axis=1)))


def tip_run_widths(image: np.ndarray, binarize: "BinarizeConfig", uv: np.ndarray, width: float, level: float,
                   band, cfg: "VerifyConfig") -> float:
    """How far (thread widths) the dark ridge of the left darkness ``r`` goes on past the tip ``uv[0]`` of the
    curve ``uv`` (tip first) at ``verify.tip_run_share`` or more of the thread's own darkness near the tip
    (``_own_darkness``): followed a pixel at a time along the tip's direction, half way onto the darkest value
    within half a width plus a pixel across (the direction turns with the ridge), out to the larger of the
    check's levels. A cut thread stops within about a width (a frayed end's fibres: a few); a vessel or a
    texture line found part-way goes on."""
    stop = max(cfg.tip_run_fail, cfg.tip_run_pass)
    uv = uv[:_head(uv, 5.0 * width + 2.0)]  # the stretch near the tip is all that counts
    d = _end_direction(uv[::-1], 2.0 * width)
    reach = stop * width + 2.0
    mask = ThreadMask(image, binarize, np.vstack([uv, uv[0] + reach * d]), level, reach + width + 2.0, band)
    half = np.arange(-np.ceil(0.5 * width + 1.0), np.ceil(0.5 * width + 1.0) + 1.0)
    floor = cfg.tip_run_share * _own_darkness(mask, uv, width, half)
    p, steps = uv[0].astype(float), 0
    while steps < int(np.ceil(stop * width)):
        ahead, across = p + d, np.array([-d[1], d[0]])
        v = sample_across(mask.r, (mask.x0, mask.y0), ahead[None], across[None], half)[0]
        k = int(np.argmax(v))
        if v[k] < floor:
            break
        step = ahead + 0.5 * half[k] * across - p
        d = 0.7 * d + 0.3 * step / max(float(np.linalg.norm(step)), 1e-9)
        d /= max(float(np.linalg.norm(d)), 1e-9)
        p, steps = p + step, steps + 1
    return steps / max(width, 1e-9)


def tissue_hue(image: np.ndarray, uv: np.ndarray, width: float, cfg: "VerifyConfig", polarity: str = "dark") -> float:
    """The structure's darkening of the tissue in the tissue's brightest channel over its largest in another
    (1: alike), from the colour deficit summed over a band ``verify.hue_margin_px`` wider than the thread on
    either side along its first ``verify.hue_span_widths`` widths (one width past the tip on), each sample
    against the median of a 4 px ring just outside that band. A sum across the band is kept by blur and by
    compressed, subsampled colour (the deficit is only spread), where a thin thread's own pixels take the
    tissue's colour. A vessel is more of the tissue's own pigment: it darkens the tissue's brightest channel
    least (below 1); a black, blue, green or violet thread darkens it about as much as another or more.
    1 (no evidence) for a grey image; a tissue whose brightest channel exceeds a third of the sum by less
    than ``verify.hue_min_saturation`` (white, grey: no pigment to tell) or whose darkest channel is below
    ``verify.hue_min_channel`` of its brightest (too little light in it, or a black level taken off: the
    ratio is noise); a structure that darkens no other channel. A ``bright`` thread (``binarize.polarity``) is
    judged on the image's negative, where it is dark."""
    if image.ndim != 3 or image.shape[2] < 3 or len(uv) < 2:
        return 1.0
    uv = uv[:_head(uv, max(cfg.hue_span_widths * width, 2.0 * width + 8.0))]
    s = arc_length(uv)
    keep = (s >= width) & (s <= max(cfg.hue_span_widths * width, 2.0 * width + 8.0))
    keep = keep if keep.sum() >= 3 else np.ones(len(uv), bool)
    pts, nrm = uv[keep], normals(uv)[keep]
    half = np.ceil(0.5 * width + cfg.hue_margin_px)
    band = np.arange(-half, half + 1.0)
    ring = np.concatenate([np.arange(-half - 4.0, -half), np.arange(half + 1.0, half + 5.0)])
    h, w = image.shape[:2]
    lo = np.maximum(np.floor(pts.min(axis=0) - half - 6.0), 0).astype(int)
    hi = np.minimum(np.ceil(pts.max(axis=0) + half + 7.0), (w, h)).astype(int)
    crop = image[lo[1]:hi[1], lo[0]:hi[0], :3]
    crop = (cv2.bitwise_not(crop) if polarity == "bright" else crop).astype(np.float32)
    v = sample_across(crop, lo, pts, nrm, np.concatenate([ring, band]))  # (samples, offsets, channels)
    around = np.median(v[:, :len(ring)], axis=1)
    deficit = np.sum(around[:, None, :] - v[:, len(ring):], axis=(0, 1))
    tissue = np.sum(around, axis=0) * len(band)
    share = deficit / np.maximum(tissue, 1e-9)
    top = int(np.argmax(tissue))
    other = float(np.max(np.delete(share, top)))
    pigment = tissue[top] / max(float(tissue.sum()), 1e-9) - 1.0 / 3.0
    if pigment < cfg.hue_min_saturation or tissue.min() < cfg.hue_min_channel * tissue[top] or other <= 1e-3:
        return 1.0
    return float(share[top] / other)
