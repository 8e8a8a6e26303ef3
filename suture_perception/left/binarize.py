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

from ..errors import NotFoundError
from ..params import BinarizeConfig, CcicConfig, ContourConfig, KeypointsConfig
from .darkness import ImageDarkness, clip_box
from .threshold import band_hysteresis, exposure_clipped, hysteresis, local_threshold, threshold_level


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


class TextureError(NotFoundError):
    """The mask at the clicks is texture (cloth weave, dark clutter), not a thread
    (``binarize.max_mask_share``); a larger RoI around the same clicks holds the same texture."""


def _refuse_texture(mask: np.ndarray, size: int, cfg: BinarizeConfig, covers: str) -> None:
    """``TextureError`` when ``mask`` covers more than ``binarize.max_mask_share`` of ``size`` pixels;
    ``covers`` (with ``{:.0%}`` for the share) completes the message."""
    share = cv2.countNonZero(mask) / max(size, 1)
    if share > cfg.max_mask_share:
        raise TextureError("the clicks are on texture, not on a thread: " + covers.format(share))


def select_band(mask_half: np.ndarray, boxes: list[tuple[int, int, int, int]], margin: int,
                shape: tuple[int, int], outline_density: float) -> tuple[int, int, int, int]:
    """Bounding box (original pixels) of the connected pieces of the half-resolution mask
    ``mask_half`` touching any of ``boxes``, plus margin; ``shape`` = (h, w) of the original.

    Labelling at half resolution (4x fewer pixels) gives the box to within one pixel, which the
    margin covers. In a sparse mask (at most ``outline_density`` of it set, ``binarize.outline_density``:
    a thin structure) the pieces are found by their outer outlines, far cheaper than labelling every pixel; a piece
    touches a box when its outline does, or - only if some box holds mask pixels but no outline
    point - by connected-component labels. A denser mask (clutter: thousands of pieces, whose
    outlines cost up to a hundred times the labelling) is labelled at once; both give the same box.
    """
    h, w = shape
    cboxes = [(x0 // 2, y0 // 2, (x1 + 1) // 2, (y1 + 1) // 2) for x0, y0, x1, y1 in boxes]
    exact = cv2.countNonZero(mask_half) <= outline_density * mask_half.size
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


def darkness_image(image: np.ndarray, cfg: BinarizeConfig) -> ImageDarkness:
    """``r`` (module docstring) of the whole image, computed lazily per box (``ImageDarkness``)."""
    return ImageDarkness(image, cfg)


def band_extent(r: ImageDarkness, cfg: BinarizeConfig, ccic: CcicConfig, kp: KeypointsConfig, tip_click,
                grasp_click=None, roi_size: int | None = None) -> tuple[float, float, tuple[int, int, int, int]]:
    """The coarse stage of ``binarize``: ``(t, floor, (x0, y0, x1, y1))``, the threshold, its floor and
    the band (module docstring, "Band") for the clicks, in the coordinates of ``r``. Raises
    ``NotFoundError`` when nothing dark and thin is near the clicks, ``TextureError`` when the coarse mask covers
    more than ``binarize.max_mask_share`` of the tip click's box: texture (cloth weave, dark
    clutter), whose thousands of pieces would cost seconds in the later stages (a thread covers a
    tenth of its box at most: the true clicks of the benchmark scenes). The tip click's box has the side
    ``roi_size`` (default ``ccic.roi_size``), the grasp click's ``keypoints.roi_size``."""
    h, w = r.shape
    roi = ccic.roi_size if roi_size is None else roi_size
    tip_box = clip_box(tip_click[0], tip_click[1], roi / 2.0, w, h)
    t, floor = threshold_level(r, tip_box, cfg)
    boxes = [tip_box]
    if grasp_click is not None:
        boxes.append(clip_box(grasp_click[0], grasp_click[1], kp.roi_size / 2.0, w, h))
    mask = r.coarse().mask(floor)
    x0, y0, x1, y1 = tip_box
    in_box = mask[y0 // 2:(y1 + 1) // 2, x0 // 2:(x1 + 1) // 2]
    _refuse_texture(in_box, in_box.size, cfg, "dark structure covers {:.0%} of the tip click's box")
    return t, floor, select_band(mask, boxes, cfg.band_margin, (h, w), cfg.outline_density)


def _offset(box: tuple[int, int, int, int], region: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    return box[0] + region[0], box[1] + region[1], box[2] + region[0], box[3] + region[1]


def band_mask(r: ImageDarkness, cfg: BinarizeConfig, contour: ContourConfig, t: float, floor: float,
              box: tuple[int, int, int, int]) -> Band:
    """The fine stage of ``binarize``: the thresholded, upsampled and cleaned mask of the band ``box``
    of ``r`` for the threshold ``t`` and floor ``floor`` of ``band_extent``. Raises ``TextureError``
    when the mask covers more than ``binarize.max_mask_share`` of the band: a thread is thin, and its
    band holds at least the click boxes (a straight thread of 12 px, the widest the working scale
    keeps, covers under a tenth of it: test_binarize); texture at the clicks (cloth, tissue at a
    low threshold) covers more, and its thousands of pieces would cost seconds in every later stage.
    The mask is upsampled ``contour.upsample`` times."""
    s = int(contour.upsample)
    band_r = r.ratio(box)
    local = local_threshold(band_r, cfg.threshold_frac, floor, cfg.local_px, t / cfg.threshold_frac)

    def hidden():
        return exposure_clipped(r.image, _offset(box, r.region), cfg)
    q = hysteresis(np.divide(band_r, local, out=local), band_hysteresis(band_r, t, cfg, hidden))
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
        _refuse_texture(crop, mask.size, cfg, "the mask covers {:.0%} of the band around them")
        well_composed(clean_mask(crop, cfg.max_hole_area * s * s, cfg.min_blob_area * s * s, cfg.max_hole_width * s))
    return Band(mask=mask, darkness=band_r, x0=box[0], y0=box[1], scale=s, threshold=t)


def binarize(image: np.ndarray, cfg: BinarizeConfig, contour: ContourConfig, ccic: CcicConfig, kp: KeypointsConfig,
             tip_click, grasp_click=None, roi_size: int | None = None, r: ImageDarkness | None = None) -> Band:
    """Thread mask of the band around the clicks (module docstring), upsampled ``contour.upsample``x:
    ``band_mask`` of ``band_extent``.

    ``tip_click``/``grasp_click`` are original (u, v) pixels; ``roi_size`` is the side of the box
    around the tip click whose pieces seed the band (default ``ccic.roi_size``). ``r`` may pass a
    precomputed ``darkness_image`` (e.g. for a second RoI pass). Raises ``NotFoundError`` when
    nothing dark and thin is near the clicks.
    """
    if r is None:
        r = darkness_image(image, cfg)
    t, floor, box = band_extent(r, cfg, ccic, kp, tip_click, grasp_click, roi_size)
    return band_mask(r, cfg, contour, t, floor, box)
