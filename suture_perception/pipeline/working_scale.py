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

"""Working resolution: thick threads are detected in reduced copies of the images (addition to the paper).

The paper's parameters are pixel sizes tuned to threads 2-9 px wide (its 1X and 2X images): the
closing of ``binarize`` (``binarize.kernel_px``) must be wider than the thread, and eta_1, eta_2
and the RoI sizes assume that width. A thread much wider than that (a closer camera, a larger
sensor, a thicker suture) leaves a hollow mask - the closing no longer fills the thread's middle -
and the detection fails or follows one of the thread's edges. So ``detect`` first estimates the
thread's width near the tip click (``thread_width_estimate``); above ``scale.max_width_px`` both
images, the clicks and the calibration are reduced by an integer factor ``f`` (``working_scale``:
the width becomes about ``scale.target_width_px``), the pipeline runs on the reduced pair, and
every 2D result is mapped back to original pixels (``to_original``). 3D results need no mapping:
the reduced calibration describes the same rays (``reduced_calibration``).

Pixel ``u`` of the original maps to ``(u + 0.5) s - 0.5`` in a copy resized by ``s = w' / w``
(``to_scaled``; pixel centres, as ``cv2.resize`` samples them; ``s > 1`` enlarges, as
``synth.enlarged_scene`` does); intrinsics and projection matrices change by
``S = [[s_x, 0, (s_x - 1) / 2], [0, s_y, (s_y - 1) / 2], [0, 0, 1]]`` from the left, the distortion
coefficients (normalised coordinates) not at all.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..left.darkness import clip_box, darkness, gray_channel
from ..geometry.calibration import CalibrationCache, StereoCalibration
from ..geometry.camera import CameraModel
from ..params import BinarizeConfig, CcicConfig, ScaleConfig


def thread_width_estimate(image: np.ndarray, tip_click: np.ndarray, b: BinarizeConfig, cc: CcicConfig,
                          sc: ScaleConfig) -> float:
    """Width (px) of the dark structure near the tip click: ``2 area / perimeter`` of the pixels
    darker than their surroundings by more than half the box's peak contrast, the darkness taken
    with a closing ``scale.wide_kernels`` times as wide as ``binarize.kernel_px`` (so it also fills a
    thread too wide for that kernel), in the box of ``ccic.roi_size`` around the click, at half
    resolution (2 x 2 pixel means: a rough figure for ``working_scale``, a quarter of the work).
    For an elongated piece of width ``w`` and length ``L``, ``2 L w / (2 L + 2 w)`` is close to
    ``w``; the thread's body without its loose fibres (``_body_width``) when that is wider.
    0 when nothing in the box is darker than its surroundings."""
    return max(thread_widths(image, tip_click, b, cc, sc))


def thread_widths(image: np.ndarray, tip_click: np.ndarray, b: BinarizeConfig, cc: CcicConfig,
                  sc: ScaleConfig) -> tuple[float, float]:
    """(mean width, body width) of ``thread_width_estimate`` (px; the body's 0 when the opening
    leaves less than half of the dark structure: a thread no wider than ``scale.max_width_px``)."""
    h, w = image.shape[:2]
    kernel = sc.wide_kernels * int(b.kernel_px) + 1
    half = cc.roi_size / 2.0
    x0, y0, x1, y1 = clip_box(tip_click[0], tip_click[1], half + kernel, w, h)  # the box plus one kernel
    bx0, by0, bx1, by1 = clip_box(tip_click[0], tip_click[1], half, w, h)
    g = cv2.resize(gray_channel(image[y0:y1, x0:x1], b.channel, b.polarity), ((x1 - x0) // 2, (y1 - y0) // 2),
                   interpolation=cv2.INTER_AREA)
    d = darkness(g, kernel // 2 + 1, float(b.eps))
    r = d.ratio(((bx0 - x0) // 2, (by0 - y0) // 2, (bx1 - x0) // 2, (by1 - y0) // 2))
    flat = r.ravel()
    k = max(flat.size - int(b.peak_pixels) // 4, 0)
    peak = float(np.partition(flat, k)[k]) if flat.size else 0.0
    if peak <= 0.0:
        return 0.0, 0.0
    mask = (r > 0.5 * peak).view(np.uint8)
    return _mean_width(mask), _body_width(mask, sc.max_width_px / 2.0, sc.body_min_widths)


def _mean_width(mask: np.ndarray) -> float:
    """``4 area / perimeter`` of a half-resolution mask: the mean width in original pixels (0: empty)."""
    outlines, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    perimeter = sum(cv2.arcLength(c, True) for c in outlines)
    return 4.0 * float(cv2.countNonZero(mask)) / perimeter if perimeter > 0 else 0.0


def _body_width(mask: np.ndarray, diameter: float, min_widths: float = 0.0) -> float:
    """The mean width (``_mean_width``) of what an opening with a disc of ``diameter`` (half-resolution
    px) keeps of ``mask``, when that holds at least half of its area, else 0. Loose fibres and
    frayed strands splaying from a thick thread's tip (1-4 px) add perimeter but little area and
    pull ``4 area / perimeter`` far under the thread's width (8-12 px for a 16 px thread); the
    opening removes everything thinner than the working scale's limit (``scale.max_width_px``) and
    keeps the thread's body. A thread thinner than that limit loses most of its area, so a dark
    speck beside it cannot speak for it. Thin lint or a vessel crossing the box can hold most of the
    dark area beside a thick thread too: the body's largest piece still speaks for it when its least
    bounding rectangle is at least ``min_widths`` times as long as wide (``scale.body_min_widths``; a
    round speck, or the knot where fibres meet, is about as long as wide) and wider than the limit
    (it is there to recognise a thread the working scale must reduce, nothing narrower)."""
    k = int(diameter) - 1 + int(diameter) % 2  # the odd side below the diameter
    if k < 3:
        return 0.0
    body = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    kept = cv2.countNonZero(body)
    if 2 * kept >= cv2.countNonZero(mask):
        return _mean_width(body)
    if min_widths <= 0.0 or kept == 0:
        return 0.0
    _, labels, stats, _ = cv2.connectedComponentsWithStats(body, connectivity=8)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    piece = (labels == largest).view(np.uint8)
    ys, xs = np.nonzero(piece)
    (_, _), (a, b), _ = cv2.minAreaRect(np.stack([xs, ys], 1).astype(np.float32))
    long_side, short_side = max(a, b) + 1.0, min(a, b) + 1.0  # pixel extents (centres + one pixel)
    width = _mean_width(piece)
    # only a body too wide for the paper's pixel sizes (2 diameter: the limit in original px) overrules the share
    return width if long_side >= min_widths * short_side and width > 2.0 * diameter else 0.0


def working_scale(image: np.ndarray, tip_click: np.ndarray, b: BinarizeConfig, cc: CcicConfig,
                  sc: ScaleConfig) -> int:
    """The reduction factor ``f`` (1: the original images) for the thread at the tip click:
    ``round(width / scale.target_width_px)``, at least 2, when the estimated width exceeds ``scale.max_width_px``."""
    return scale_estimate(image, tip_click, b, cc, sc).factor


@dataclass(frozen=True)
class ScaleEstimate:
    """The working scale's reduction ``factor`` and the thread body's width (``body_width_px``,
    original px; 0 when the estimate has none: ``thread_widths``)."""

    factor: int
    body_width_px: float


def scale_estimate(image: np.ndarray, tip_click: np.ndarray, b: BinarizeConfig, cc: CcicConfig,
                   sc: ScaleConfig) -> ScaleEstimate:
    """``working_scale``'s factor with the body width it saw."""
    mean, body = thread_widths(image, tip_click, b, cc, sc)
    width = max(mean, body)
    if width <= sc.max_width_px:
        return ScaleEstimate(1, body)
    return ScaleEstimate(max(int(round(width / sc.target_width_px)), 2), body)


def reduced_size(shape: tuple[int, ...], factor: int) -> tuple[int, int]:
    """(width, height) of an image of ``shape`` reduced by ``factor`` (at least 16 x 16)."""
    h, w = shape[:2]
    return max(int(round(w / factor)), 16), max(int(round(h / factor)), 16)


def reduce_image(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The image resampled to ``size`` (width, height) by pixel-area averaging."""
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def pixel_factors(full: tuple[int, int], size: tuple[int, int]) -> np.ndarray:
    """(s_x, s_y) = resized / original size ((width, height) each)."""
    return np.array([size[0] / full[0], size[1] / full[1]], dtype=float)


def to_scaled(points, s: np.ndarray) -> np.ndarray:
    """Original pixels -> pixels of the copy resized by ``s`` = (s_x, s_y) (module docstring)."""
    return (np.asarray(points, dtype=float) + 0.5) * s - 0.5


def to_original(points, s: np.ndarray) -> np.ndarray:
    """Pixels of the copy resized by ``s`` -> original pixels (NaN rows stay NaN)."""
    return (np.asarray(points, dtype=float) + 0.5) / s - 0.5


def _scaled_camera(cam: CameraModel, size: tuple[int, int], s: np.ndarray) -> CameraModel:
    S = np.array([[s[0], 0.0, 0.5 * (s[0] - 1.0)], [0.0, s[1], 0.5 * (s[1] - 1.0)], [0.0, 0.0, 1.0]])
    return CameraModel(size[0], size[1], S @ cam.K, cam.D, cam.distortion_model, cam.R, S @ cam.P, cam.name)


def scaled_calibration(calib: StereoCalibration, size: tuple[int, int]) -> StereoCalibration:
    """The calibration of both cameras for images resized to ``size`` (same rays, same ``R, T``)."""
    s = pixel_factors(calib.left.size, size)
    return StereoCalibration(_scaled_camera(calib.left, size, s), _scaled_camera(calib.right, size, s),
                             calib.R, calib.T)


_REDUCED = CalibrationCache()


def reduced_calibration(calib: StereoCalibration, size: tuple[int, int]) -> StereoCalibration:
    """``scaled_calibration`` for the working scale, one object per calibration and size (kept while
    ``calib`` lives), so the virtual points built for it (``ipdic.stereo_geometry``) are reused from
    frame to frame."""
    return _REDUCED.get(calib, size, lambda: scaled_calibration(calib, size))


def _outlines(rings: list, s: np.ndarray) -> list:
    return [to_original(c, s) for c in rings]


def result_to_original(result, full: tuple[int, int], size: tuple[int, int], factor: int) -> None:
    """Map every 2D field of a ``DetectionResult`` found in the reduced pair back to original
    pixels, in place (widths and the reprojection error scale with ``1 / s``). The binarised
    bands (``left.band``, ``right_thread.band``) stay in reduced pixels; ``result.working_scale``
    records ``factor``."""
    result.working_scale = factor
    s = pixel_factors(full, size)
    left = result.left
    x0, y0, x1, y1 = left.roi
    lo, hi = to_original([x0, y0], s), to_original([x1, y1], s)
    w, h = full
    result.left = replace(
        left, tip=to_original(left.tip, s), grasp=to_original(left.grasp, s),
        keypoints=to_original(left.keypoints, s),
        keypoints_extra=to_original(np.asarray(left.keypoints_extra, dtype=float).reshape(-1, 2), s),
        contour=to_original(left.contour, s), holes=_outlines(left.holes, s),
        roi=(max(int(round(lo[0])), 0), max(int(round(lo[1])), 0),
             min(int(round(hi[0])), w), min(int(round(hi[1])), h)),
        thread_width=float(left.thread_width / s.mean()),
        tip_contour=None if left.tip_contour is None else to_original(left.tip_contour, s))
    if result.tip_right is None:
        return
    result.tip_right, result.grasp_right = to_original(result.tip_right, s), to_original(result.grasp_right, s)
    result.keypoints_right = to_original(result.keypoints_right, s)
    result.keypoints_extra_right = to_original(np.asarray(result.keypoints_extra_right, dtype=float).reshape(-1, 2), s)
    result.reprojection_error = float(result.reprojection_error / s.mean())
    th = result.right_thread
    result.right_thread = replace(
        th, tip=to_original(th.tip, s), tip_contour=to_original(th.tip_contour, s),
        contour=to_original(th.contour, s), holes=_outlines(th.holes, s), width=float(th.width / s.mean()),
        epipolar=to_original(th.epipolar, s), windows=[to_original(c, s) for c in th.windows],
        scores=[(to_original(p, s), c) for p, c in th.scores], cache={})
    rec = result.reconstruction
    result.reconstruction = replace(rec, reprojection_error=result.reprojection_error,
                                    point_errors=np.asarray(rec.point_errors) / s.mean())
