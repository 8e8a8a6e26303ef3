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
``pipeline.passes``, one left pass ``pipeline.left_pass``, the stereo half ``pipeline.stereo_pass``).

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

import time
from typing import Any, Mapping

import numpy as np

from . import working_scale as scale_mod
from ..left.channel import choose_channel
from ..errors import InputError, NotFoundError
from ..stereo.verify import verify
from .results import DetectionResult, LeftDetection, Outcome, PassResult
from .left_pass import _tick
from .passes import DetectionWalk, Level, walk, walk_left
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


def _with_body_width(params, est):
    """``params`` with ``ccic.body_width_px`` (given, else the working scale's estimate ``est``) in
    the pixels of the images ``detect`` works on (reduced by ``est.factor``)."""
    body = params.ccic.body_width_px or est.body_width_px
    if body <= 0.0 and est.factor == 1:
        return params
    return params.replace(ccic__body_width_px=body / est.factor)


def detect(left, tip_click, grasp_click, params, right=None, calib=None, prior=None) -> DetectionResult:
    """Detect the thread: left half always, stereo stages when ``right`` and ``calib`` are given.

    ``prior`` (a previous ``DetectionResult``/``LeftDetection`` or ``{"tip": ..., "grasp": ...}``)
    replaces missing clicks: the previous tip is used as the tip click (paper Fig. 9) when none is given.
    The detection passes (``passes.PASSES``, level DETECTION): with ``binarize.channel: auto`` a colour
    channel chosen by ``choose_channel`` that finds no thread gives way to another colour channel of about
    the same contrast (whose result must lie where the clicks are), then to max (the channel's statistic
    is taken at the tip click only, and compressed images add chroma artefacts to it).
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
    other_channel, runners_up = False, ()
    if params.binarize.channel == "auto":  # one channel for both images, chosen at the tip click; max next
        ranked = choose_channel(left, tip_click, params.binarize, params.ccic, ranked=True)
        params, other_channel = params.replace(binarize__channel=ranked[0]), ranked[0] != "max"
        runners_up = tuple(c for c in ranked[1:] if c != "max")
    est = scale_mod.scale_estimate(left, tip_click, params.binarize, params.ccic, params.scale)
    factor = est.factor
    params = _with_body_width(params, est)
    if factor > 1:  # a thread too wide for the paper's pixel sizes: run on reduced copies
        full, size = (left.shape[1], left.shape[0]), scale_mod.reduced_size(left.shape, factor)
        s = scale_mod.pixel_factors(full, size)
        left = scale_mod.reduce_image(left, size)
        tip_click, grasp_click = scale_mod.to_scaled(tip_click, s), scale_mod.to_scaled(grasp_click, s)
        if right is not None:
            right, calib = scale_mod.reduce_image(right, size), scale_mod.reduced_calibration(calib, size)
    _tick(timing, "scale_s", t0)

    def attempt(left_image, right_image, p) -> PassResult:
        return _detect_pair(left_image, right_image, calib, tip_click, grasp_click, p, timing, prior is None)

    answer = walk(Level.DETECTION, DetectionWalk(params=params, left=left, right=right, tip_click=tip_click,
                                                 timing=timing, attempt=attempt, other_channel=other_channel,
                                                 runners_up=runners_up))
    if answer.found is None:
        raise answer.error
    result = answer.found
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


def _scaled_back(result, full, size, factor: int, s, timing: dict) -> None:
    """Move a result found on the reduced copies back to the original pixels."""
    t = time.perf_counter()
    scale_mod.result_to_original(result, full, size, factor)
    if result.verdict is not None:  # the verdict's right projection, for the overlay
        result.verdict.uv_right = scale_mod.to_original(result.verdict.uv_right, s)
    _tick(timing, "scale_s", t)


def _detect_pair(left, right, calib, tip_click, grasp_click, params, timing: dict,
                 clicked: bool = True) -> PassResult:
    """Left half, then the stereo half when ``right`` is given, on validated inputs; ``clicked``: the
    clicks are the operator's (no tracking prior), which ``verify`` holds the result to. A detection
    pass: FOUND with the ``DetectionResult``, else the left half's failure or ``left/``'s and
    ``stereo/``'s ``NotFoundError`` (NOT_FOUND)."""
    try:
        found = walk_left(left, tip_click, grasp_click, params, timing)
        if found.found is None:
            return found
        result = DetectionResult(left=found.found, timing=timing)
        if right is not None:
            detect_stereo(result, right, calib, params, timing, left.shape, left)
            t = time.perf_counter()
            result.verdict = verify(result, left, right, calib, params, grasp_click, tip_click if clicked else None)
            _tick(timing, "verify_s", t)
    except NotFoundError as exc:  # no thread in this pass (its right match, its reconstruction, ...)
        return PassResult(Outcome.NOT_FOUND, error=exc)
    return PassResult(Outcome.FOUND, found=result)
