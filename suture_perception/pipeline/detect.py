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

"""The single entry point of the pure core: ``detect(...)`` (results: ``pipeline.results``; the passes:
``pipeline.left_pass``, ``pipeline.stereo_pass``).

Pipeline (paper section in brackets):
  left:  binarize -> three-layer contour [II-A] -> CCIC [II-B, Alg. 2] -> centreline tip
         -> key points [III-A, Alg. 3/4, stop criteria]
  right: tip search along the epipolar line [III-B, Eq. 8-9] -> IPdIC iteration
         [III-C, Eq. 10-13, Updates 1-2]
  3D:    triangulation, smoothing, length, grasp pose [III-C end]

No rclpy here: the node, the CLI and the benchmarks all call ``detect``.
Raises ``InputError`` (bad input) or ``NotFoundError`` (no thread near the clicks).
"""
from __future__ import annotations

import functools
import time
from typing import Any, Mapping

import numpy as np

from . import working_scale as scale_mod
from ..left.channel import choose_channel, noise_contrast, remove_black_level
from ..errors import InputError, NotFoundError
from ..stereo.verify import verify
from .results import DetectionResult, LeftDetection
from .left_pass import _tick, detect_left
from .stereo_pass import check_stereo_inputs, detect_stereo


def _as_point(value: Any, name: str, shape: tuple[int, int]) -> np.ndarray:
    """A finite (u, v) inside an image of ``shape`` (h, w), else ``InputError``."""
    try:
        p = np.asarray(value, dtype=np.float64).reshape(2)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a (u, v) pair, got {value!r}") from None
    if not np.isfinite(p).all():
        raise InputError(f"{name} must be finite, got {p.tolist()}")
    h, w = shape
    if not (0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1):
        raise InputError(f"{name} {p.tolist()} is outside the {w}x{h} image")
    return p


def validate_image(image: Any, name: str = "left image") -> np.ndarray:
    """uint8/uint16, 2-D or H x W x 3 (BGR), at least 16 x 16; else ``InputError``."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{name} must be uint8 or uint16, got {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise InputError(f"{name} must be 2-D or H x W x 3, got shape {image.shape}")
    if min(image.shape[:2]) < 16:
        raise InputError(f"{name} is too small: {image.shape}")
    return image


def _prior_points(prior: Any) -> tuple[Any, Any]:
    """(tip, grasp) of a previous result: ``LeftDetection``, ``DetectionResult`` or a mapping."""
    if prior is None:
        return None, None
    if isinstance(prior, DetectionResult):
        prior = prior.left
    if isinstance(prior, LeftDetection):
        return prior.tip, prior.grasp
    if isinstance(prior, Mapping):
        return prior.get("tip", prior.get("tip_left")), prior.get("grasp", prior.get("grasp_left"))
    raise InputError(f"prior must be a detection result or a mapping with 'tip'/'grasp', got {type(prior).__name__}")


@functools.lru_cache(maxsize=16)
def _with_channel(params, channel: str):
    """``params`` with ``binarize.channel`` = ``channel`` (kept: a replace validates every parameter)."""
    return params.replace(binarize__channel=channel)


def _with_body_width(options: list, est) -> list:
    """``options`` with ``ccic.body_width_px`` (given, else the working scale's estimate ``est``) in
    the pixels of the images ``detect`` works on (reduced by ``est.factor``)."""
    body = options[0].ccic.body_width_px or est.body_width_px
    if body <= 0.0 and est.factor == 1:
        return options
    return [o.replace(ccic__body_width_px=body / est.factor) for o in options]


def detect(left, tip_click, grasp_click, params, right=None, calib=None, prior=None) -> DetectionResult:
    """Detect the thread: left half always, stereo stages when ``right`` and ``calib`` are given.

    ``prior`` (a previous ``DetectionResult``/``LeftDetection`` or ``{"tip": ..., "grasp": ...}``)
    replaces missing clicks: the previous tip is used as the tip click (paper Fig. 9) when none is given.
    With ``binarize.channel: auto`` a colour channel chosen by ``choose_channel`` that finds no
    thread gives way to max (the channel's statistic is taken at the tip click only, and compressed
    images add chroma artefacts to it).
    A detection that finds no thread is repeated once with the black level removed from each
    image whose grey range is compressed (``channel.remove_black_level``: haze), when
    ``binarize.haze_percentile`` > 0 and one of them is, and when the thread's contrast at the tip
    click in grey levels is ``binarize.haze_min_snr`` times the noise there (``noise_contrast``);
    that repeat needs the thread's contrast near the tip click to reach ``binarize.haze_min_peak``
    instead of ``min_peak``.
    Raises ``InputError`` for bad input and ``NotFoundError`` when no thread is found.
    ``timing`` holds computation time per stage and ``total_s``.
    """
    left, tip_click, grasp_click, right = _checked_inputs(left, tip_click, grasp_click, right, calib, prior)
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    options = [params]
    if params.binarize.channel == "auto":  # one channel for both images, chosen at the tip click; max next
        options = [_with_channel(params, c)
                   for c in dict.fromkeys((choose_channel(left, tip_click, params.binarize, params.ccic), "max"))]
    params = options[0]
    est = scale_mod.scale_estimate(left, tip_click, params)
    factor = est.factor
    options = _with_body_width(options, est)
    if factor > 1:  # a thread too wide for the paper's pixel sizes: run on reduced copies
        full, size = (left.shape[1], left.shape[0]), scale_mod.reduced_size(left.shape, factor)
        s = scale_mod.pixel_factors(full, size)
        left = scale_mod.reduce_image(left, size)
        tip_click, grasp_click = scale_mod.to_scaled(tip_click, s), scale_mod.to_scaled(grasp_click, s)
        if right is not None:
            right, calib = scale_mod.reduce_image(right, size), scale_mod.reduced_calibration(calib, size)
    _tick(timing, "scale_s", t0)
    try:
        result = _detect_channels(left, right, calib, tip_click, grasp_click, options, timing, prior is None)
    except NotFoundError:
        # haze lifts the grey levels and the thread's relative darkness drops under the thresholds:
        # once more on the hazy images with their black level removed (module binarize, "Threshold")
        hazy = _dehazed(left, right, tip_click, params, timing)
        if hazy is None:
            raise
        left, right = hazy
        # the removal lifts the contrast of textures too (stray clicks): a thread must stand out more
        strict = [o.replace(binarize__min_peak=o.binarize.haze_min_peak) for o in options]
        result = _detect_channels(left, right, calib, tip_click, grasp_click, strict, timing, prior is None)
    if factor > 1:
        _scaled_back(result, full, size, factor, s, timing)
    timing["total_s"] = time.perf_counter() - t0
    return result


def _checked_inputs(left, tip_click, grasp_click, right, calib, prior):
    """``detect``'s inputs validated (``InputError``), the clicks missing taken from ``prior``:
    (left, tip click, grasp click, right)."""
    left = validate_image(left, "left image")
    prior_tip, prior_grasp = _prior_points(prior)
    if prior is not None:  # the clicks given (tracking: the predicted tip and grasp) come first
        tip_click = tip_click if tip_click is not None else prior_tip
        grasp_click = grasp_click if grasp_click is not None else prior_grasp
    if tip_click is None or grasp_click is None:
        raise InputError("both a tip click and a grasp click (or a prior) are needed")
    shape = left.shape[:2]
    tip_click = _as_point(tip_click, "tip click", shape)
    grasp_click = _as_point(grasp_click, "grasp click", shape)
    if (right is None) != (calib is None):
        raise InputError("the right image and the calibration must be given together")
    if right is not None:
        right = validate_image(right, "right image")
        check_stereo_inputs(left.shape, right, calib)
    return left, tip_click, grasp_click, right


def _dehazed(left, right, tip_click, params, timing: dict):
    """The images with the black level removed (``remove_black_level``), or None when neither is hazy
    or the contrast at the tip click is sensor noise (below ``binarize.haze_min_snr``)."""
    t = time.perf_counter()
    clear = [None if im is None else remove_black_level(im, params.binarize) for im in (left, right)]
    if all(im is None for im in clear):
        return None
    left, right = (im if c is None else c for im, c in zip((left, right), clear))
    if noise_contrast(left, tip_click, params.binarize, params.ccic) < params.binarize.haze_min_snr:  # sensor noise
        return None
    _tick(timing, "binarize_s", t)
    return left, right


def _scaled_back(result, full, size, factor: int, s, timing: dict) -> None:
    """Move a result found on the reduced copies back to the original pixels."""
    t = time.perf_counter()
    scale_mod.result_to_original(result, full, size, factor)
    if result.verdict is not None:  # the verdict's right projection, for the overlay
        result.verdict.uv_right = scale_mod.to_original(result.verdict.uv_right, s)
    _tick(timing, "scale_s", t)


def _detect_channels(left, right, calib, tip_click, grasp_click, options: list, timing: dict,
                     clicked: bool = True) -> DetectionResult:
    """``_detect_pair`` with the first parameter set of ``options`` (they differ in ``binarize.channel``)
    that finds the thread; the first one's ``NotFoundError`` when none does."""
    first = None
    for params in options:
        try:
            return _detect_pair(left, right, calib, tip_click, grasp_click, params, timing, clicked)
        except NotFoundError as exc:
            first = exc if first is None else first
    raise first


def _detect_pair(left, right, calib, tip_click, grasp_click, params, timing: dict,
                 clicked: bool = True) -> DetectionResult:
    """Left half, then the stereo half when ``right`` is given, on validated inputs; ``clicked``: the
    clicks are the operator's (no tracking prior), which ``verify`` holds the result to."""
    result = DetectionResult(left=detect_left(left, tip_click, grasp_click, params, timing), timing=timing)
    if right is not None:
        detect_stereo(result, right, calib, params, timing, left.shape)
        t = time.perf_counter()
        result.verdict = verify(result, left, right, calib, params, grasp_click, tip_click if clicked else None)
        _tick(timing, "verify_s", t)
    return result
