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

"""The sliding windows of the right-tip search (III-B, ``right_tip.find_right_tip``): the tip's epipolar curve in
the right image (``epipolar_path``), the windows where it passes dark thin structure (``_window_centres``), the crop
that holds their bands (``_search_crop``) and one window's band (``_window_band``)."""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ..errors import NotFoundError
from ..geometry.calibration import StereoCalibration
from ..left.binarize import Band, band_extent, band_mask
from ..left.darkness import ImageDarkness
from ..params import ThreadConfigs


def epipolar_path(calib: StereoCalibration, uv_left: np.ndarray, depth_range: tuple[float, float],
                  spacing: float = 1.0) -> np.ndarray:
    """The left pixel's epipolar curve inside the right image, about ``spacing`` px apart, ordered by depth."""
    z0, z1 = depth_range
    coarse = np.geomspace(z0, z1, 256)
    uv = calib.epipolar_curve(uv_left, coarse)
    ok = np.all(np.isfinite(uv), axis=1) & calib.right.inside(np.nan_to_num(uv, nan=-1e9))
    if ok.sum() < 2:
        raise NotFoundError("the tip's epipolar line does not cross the right image in the working depth range")
    zk = coarse[ok]
    seg = np.linalg.norm(np.diff(uv[ok], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(s[-1] / spacing) + 1, 2)
    z = np.interp(np.linspace(0.0, s[-1], n), s, np.log(zk))
    return calib.epipolar_curve(uv_left, np.exp(z))


def _window_centres(path: np.ndarray, source: ImageDarkness, level: float, tol: float, step: float) -> np.ndarray:
    """Sliding-window positions along ``path`` where it passes dark thin structure.

    The darkness (of the path's bounding box) is sampled on segments of +-``tol`` px across the
    path; path samples whose maximum exceeds ``level`` form runs; a window is placed at the
    centre of each run and every ``step`` px along long runs.
    """
    pad = int(np.ceil(tol)) + 2
    lo = np.maximum(np.floor(path.min(axis=0)).astype(int) - pad, 0)
    hi = np.minimum(np.ceil(path.max(axis=0)).astype(int) + pad + 1, source.shape[::-1])
    r = source.box((int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])))
    d = np.gradient(path, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    offs = np.arange(-np.ceil(tol), np.ceil(tol) + 1.0)
    mx, my = ((path[:, k, None] + offs * normal[:, k, None] - lo[k]).astype(np.float32) for k in (0, 1))
    diff = cv2.remap(r.diff, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    closed = cv2.remap(r.closed, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = diff.astype(np.float32) / (closed.astype(np.float32) + np.float32(r.eps))
    hot = prof.max(axis=1) > level
    edges = np.diff(np.concatenate([[0], hot.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    centres = []
    for a, b in zip(starts, ends):
        n = max(int(np.ceil((b - a) / step)), 1)
        for c in np.linspace(a, b - 1, n + 2)[1:-1] if n > 1 else [(a + b - 1) / 2.0]:
            centres.append(path[int(round(c))])
    return np.array(centres).reshape(-1, 2)


def _search_crop(centres: np.ndarray, left, window: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """The crop of the right image (x0, y0, x1, y1) that should hold the band of every sliding window.

    A window either holds the right thread's tip or crosses the thread elsewhere, so the right
    thread spans about the left band shifted by the offset of one of the windows from the left
    tip: the crop is the union of those shifted bands and of the windows, plus a margin of
    10 % + 32 px (the whole image without a left band). Its corner is on even pixels, so the
    half-resolution stage of ``binarize`` (2x2 blocks) has the blocks of the whole image and the
    band is the one the whole image would give.
    """
    h, w = shape
    if left.band is None:
        return 0, 0, w, h
    x0, y0, x1, y1 = left.band.box
    m = 0.1 * max(x1 - x0, y1 - y0) + 32.0
    half = window / 2.0 + 1.0
    shift = centres - left.tip
    lo = np.minimum(np.array([x0, y0]) + shift, centres - half).min(axis=0) - m
    hi = np.maximum(np.array([x1, y1]) + shift, centres + half).max(axis=0) + m
    return int(max(lo[0], 0)) & ~1, int(max(lo[1], 0)) & ~1, int(min(hi[0], w)), int(min(hi[1], h))


def _window_band(source: ImageDarkness, crop: ImageDarkness, cfg: ThreadConfigs, centre: np.ndarray,
                 window: int, reach: np.ndarray | None = None) -> Band | None:
    """``binarize`` for one sliding window, on the crop ``crop`` (a view of ``source``) where possible;
    ``reach``: a second point whose box's pieces join the band (as the grasp click's in ``binarize``).

    Binarising (connected pieces, contours) the crop instead of the whole image is several times
    faster; the windows share the crop's grey channel and coarse darkness. If the band reaches a
    crop edge that is not an image edge (thread cut off), the whole image is used instead: only the
    band's extent (``binarize.band_extent``) has then been computed in vain.
    """
    h, w = source.shape
    for r in (crop, source) if crop is not source else (source,):
        bx0, by0, bx1, by1 = r.region
        try:
            t, floor, extent = band_extent(r, cfg.binarize, cfg.ccic, cfg.keypoints, centre - (bx0, by0),
                                           None if reach is None else reach - (bx0, by0), roi_size=window)
        except NotFoundError:
            return None
        ex0, ey0, ex1, ey1 = extent
        cut = ((ex0 <= 0 < bx0) or (ey0 <= 0 < by0) or (ex1 >= bx1 - bx0 and bx1 < w)
               or (ey1 >= by1 - by0 and by1 < h))
        if not cut or r is source:
            try:
                band = band_mask(r, cfg.binarize, cfg.contour, t, floor, extent)
            except NotFoundError:  # texture in this window
                return None
            return replace(band, x0=band.x0 + bx0, y0=band.y0 + by0)
    return None


def _inside(box: tuple[int, int, int, int], roi: tuple[float, float, float, float]) -> bool:
    return box[0] <= roi[0] and box[1] <= roi[1] and roi[2] <= box[2] and roi[3] <= box[3]
