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

"""Self-check of a stereo result with evidence that does not reuse the match.

The reprojection error of the triangulated key point pairs is ~0 by construction, so it cannot tell a
right match from a wrong one. ``verify`` measures instead (``Verdict.checks``, name -> ``Check``):

* ``right_on_thread``: the share of the 3D curve, projected into the right image, that lies on the
  right thread, short runs where the thread is unseen left out (no thread within reach, or a glint:
  lighter than the tissue on both sides; ``bridged``). The thread there is an independent mask: the
  right image's relative darkness ``r`` (the ``binarize`` stage's black-hat ratio, same channel) over
  the curve's box, above
  ``verify.mask_level`` times the left thread's contrast - not the matched right outline. A curve
  sample is on it when the mask is within half a width plus ``verify.tolerance_px``.
* ``right_distance``: the curve's mean distance to that mask, in right thread widths.
* ``left_on_thread``: the same share in the left image (the curve after smoothing).
* ``grasp_end``: 1 unless the right grasp sits at an end of the right mask (nothing on the thread
  within ``verify.end_widths`` widths beyond it) while the left thread goes on beyond the left grasp:
  a match that stopped where a glint or a cut breaks the right thread.
* ``depth_interpolated``: the share of key points whose depth IPdIC interpolated (no stereo measurement).
* ``tip_correlation``: Eq. 9's correlation of the right tip.
* ``grasp_depth``: how well the grasp's depth is measured: a right point's error across the thread
  (``reconstruction.disparity_noise_px``) moves it ``1 / sin(angle)`` times as far along the epipolar
  line, ``angle`` between the left thread at the grasp and its epipolar line: that disparity error (px).
  The worse of two directions of the thread at the grasp (``grasp_depth_value``): the local tangent of the 3D
  curve's left image (its chord over ``verify.grasp_tangent_widths`` widths, ``polyline.end_chord``; the chord
  from the last key point alone reaches back across a bend) and the chord from the last key point (the grasp's
  depth is smoothed with that key point's, so a stretch along the lines before a steep grasp carries its depth).
  A thread running along the epipolar lines at the grasp leaves its depth to the interpolation, which a lifted
  stretch defeats. Unless the thread's centres on either side of the grasp (``grasp_resolution``'s) fix its depth
  within the grasp tolerance: then it is their disparity uncertainty at the grasp (``fixed_uncertainty``: the
  rig's noise over their RMS crossing sine, at least their standard error and their fit's lever to the grasp),
  where the grasp's own crossing is worse.
* ``grasp_patch``: a patch of the left darkness ``r`` around the grasp (``verify.patch_widths``
  widths each side; ``r`` is the thread, not the tissue under it at another depth) is correlated with
  the right ``r`` along the grasp's epipolar curve, over the left thread's piece at the grasp and
  ``verify.patch_margin_widths`` widths around it only (zero-mean and normalised over those pixels:
  the tissue's texture or the thread's shadow under a lifted thread lies at another disparity), at
  least ``verify.patch_search_px`` of disparity either side of its depth and out to both fail levels.
  Every disparity scoring within ``verify.patch_noise`` of the best matches as well within the image
  noise: the value is the disparity change from the grasp's to the nearest of them (0 inside that set),
  in the largest of a thread width (the peak is as broad as the thread is wide), the slide along the
  epipolar line that ``verify.patch_across_px`` across the thread makes (1 / sine of the thread's angle to
  the line: the views' darkness centres differ across the thread by a fraction of a pixel, and near the
  line that moves the peak by pixels at the true grasp too) and the disparity of
  ``verify.patch_depth_tolerances`` grasp tolerances of depth (``patch_unit``: where a pixel of disparity
  is little depth, a peak some pixels off still keeps the grasp within the tolerance). A match elsewhere
  on the thread moves it away. Where the thread's centres leave the grasp unmeasured (``grasp_resolution``
  found no offsets: glints, haze) the patch is the images' only measurement of the grasp's depth and a
  local peak is none: it is searched on to the search's cap (``4 verify.patch_search_px`` and two widths),
  and a match there better by ``verify.patch_wide_margin`` than the best near the grasp's depth counts instead
  (a grasp 5.4 mm off on a lone fitted sample, 10 px of disparity from the thread's clearly better match).
  The patch stands on its own even where the thread's centres fix the grasp's depth: a curve matched to the
  wrong place along the right thread all the way (dark 8 after haze 0.4, 5.6 mm off) has centres that agree
  with it, and only the patch refuses it.
* ``grasp_patch_span``: how well that set fixes the depth: the largest depth change from the grasp
  to one of its disparities, in grasp tolerances (as ``grasp_resolution``; a lower bound where the
  set reaches the end of the search). A thread running along the epipolar line at the grasp matches
  about equally far along it: an honest "the images cannot fix this grasp's depth".
* ``grasp_resolution``: the grasp's depth error from the images' evidence around it, in grasp tolerances
  (the larger of ``verify.grasp_tolerance_m`` and ``verify.grasp_tolerance_share`` of the tip-to-grasp
  length). Samples a width apart over ``verify.grasp_evidence_widths`` widths on either side of the grasp
  (the 3D curve towards the tip; past the grasp the left thread's centre across the curve's straight
  continuation, at the curve's depth continued on its slope) project into both images, where the thread's
  centre across the projected curve is measured (one dark run only). The right offset less the left one,
  where the thread crosses the epipolar direction at sine ``s``, is that over ``s`` px of disparity; a
  disparity error ``a + b t`` along the arc ``t`` is fitted to them (without an offset the others contradict
  alone, its neighbours on the fit: a glint on one centre, ``verify.grasp_outlier_sigmas`` robust standard
  deviations off, at most ``verify.grasp_outlier_share`` of them; ``consistent_offsets``), ``a`` and its
  standard error (the noise from the offsets' own scatter, more for few of them and for neighbours' correlated
  errors) at the grasp,
  combined with the reconstruction's own noise model (0 +- ``reconstruction.disparity_noise_px``): the root
  mean square of that error times ``Z^2 / (f B)``. Where a pixel of disparity spans more depth than the
  grasp may miss by, only a precise measurement at the grasp stands behind it; a thread along the epipolar
  lines there (small sines) leaves ``a`` unfixed and the rig's resolution alone counts. There, though, the
  grasp's own match may be off by up to ``grasp_depth`` px: the noise model's sigma is the one between the
  rig's and ``grasp_depth`` that makes the measured ``a`` most likely (empirical Bayes, ``posterior_rms``;
  ``a`` less its noise, at least the offset that an across-thread bias of the rig's noise on every centre
  would give), so a depth error the images do measure beyond the rig's resolution is not shrunk away by
  it. In grasp tolerances and disparity pixels, the check means the same on any rig and in any unit.
* ``grasp_click``: the left grasp should be the click's foot on the thread: its distance from the grasp
  click less the distance from the click to the left outline and half a width, in widths (a grasp
  that went on along the thread, or to another piece, is farther from the click than the thread is).
* ``click_distance``: the operator's clicks designate the thread: the tip click's distance from the left
  tip and the grasp click's from the left grasp (pixels of the image the detection ran on), the larger,
  in ``verify.click_error_px`` (the largest error of a manual click). CCIC takes the best candidate in a
  RoI wider than that, so a click on no thread finds the nearest dark curve (a vessel, a piece of the
  thread far off); a found point farther from its click than any click error is not what was clicked.
  Without the operator's tip click (tracking: the clicks are predictions) it passes.
* ``tip_free``: 0 when the left tip is no free end but the edge of something hiding the thread (an instrument
  across it) while the tip click points past it: the left thread is found again along the tip's direction
  within ``verify.tip_gap_widths`` widths (and no farther than the click along it), on another piece of the
  independent mask as thick as the thread (within ``keypoints.bridge_width_ratio``), two widths long and
  ``verify.tip_gap_contrast`` times as dark as the thread at the tip, and the click is nearer that piece
  than the tip (``verify_image.tip_hidden``); else 1.
  Without the operator's tip click it passes.
* ``tip_run`` and ``tissue_hue`` (``verify_look``): what the operator's clicks found looks like a suture: its dark
  ridge stops at the left tip (a vessel found part-way goes on; widths it goes on at ``verify.tip_run_share`` of
  its darkness), and it does not darken the tissue as more of the tissue's own pigment (a vessel darkens the
  tissue's brightest channel least: that channel's share of the colour deficit summed across a band around the
  thread over the largest other's; 1, no evidence, on a grey image or a white or grey ground). Without the
  operator's tip click they pass.
* ``bend``: the sharpest turn of the 3D curve (degrees over ``verify.bend_arc_widths`` thread
  diameters of arc, ``verify_grasp.thread_diameter``), a wrong
  depth between well-matched neighbours makes a kink no thread makes.

Each value maps to a score in [0, 1], linear between its ``*_fail`` level (0) and its ``*_pass`` level
(1; both equal: the check is off); ``confidence`` is the product of the scores (weak evidence from
several checks compounds: two checks at 0.8 stand behind less than one), a result passes when it is at
least ``verify.min_confidence``, and the failed checks are those scoring below it or, when none does but
the product is, those scoring below 1. The default levels come from ``benchmarks/bench_verify.py``
(docs/verification.md). Pure core: numpy + OpenCV.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..errors import NotFoundError
from ..params import BinarizeConfig, VerifyConfig
from .verify_grasp import (click_distance, gaps_measured, grasp_click_excess, grasp_patch_interval,
                           grasp_depth_px, grasp_sine, grasp_tolerance, max_bend_deg, thread_diameter)
from .verify_evidence import grasp_evidence
from .verify_image import ThreadMask, bridged, densify, goes_on, normals, tip_hidden
from .verify_look import tip_run_widths, tissue_hue

# check name -> (value key of the verify section's pass/fail levels, one-line meaning)
CHECKS = {
    "right_on_thread": "share of the 3D curve projected into the right image that lies on the right thread",
    "right_distance": "mean distance of that projection to the right thread (widths)",
    "left_on_thread": "share of the 3D curve projected into the left image that lies on the left thread",
    "grasp_end": "the right grasp is not at a broken end of the right thread (1) or is (0)",
    "depth_interpolated": "share of the key points whose depth was interpolated",
    "tip_correlation": "Eq. 9 correlation of the right tip",
    "bend": "sharpest turn of the 3D curve (deg over verify.bend_arc_widths diameters)",
    "grasp_depth": "disparity uncertainty of the grasp from the angle between thread and epipolar line, or from the "
                   "thread's centres around it where they fix its depth within the grasp tolerance (px)",
    "grasp_patch": "disparity change to the nearest disparity where the left grasp's darkness patch matches the "
                   "right image as well as the best within verify.patch_noise (patch_unit: widths or more)",
    "grasp_patch_span": "largest depth change to such a disparity, in grasp tolerances",
    "grasp_click": "how much farther the grasp is from the grasp click than the left thread's outline (widths)",
    "gap_measured": "every gap bridged in the right thread lies between key points of measured depth (1) or not (0)",
    "grasp_resolution": "depth error of the grasp measured in the right image on either side of it (RMS of the "
                        "disparity offset fitted at the grasp and its standard error), in grasp tolerances",
    "click_distance": "larger distance of the tip click from the left tip and of the grasp click from the left grasp, "
                      "in verify.click_error_px",
    "tip_free": "the left tip is the thread's free end (1), or the thread goes on past it across a gap towards the "
                "tip click (0)",
    "tip_run": "how far the clicked structure's dark ridge goes on past the left tip (widths)",
    "tissue_hue": "the structure's darkening of the tissue's brightest channel over its largest in another "
                  "(below 1: more of the tissue's own pigment, a vessel)",
}


@functools.lru_cache(maxsize=16)
def check_levels(cfg: VerifyConfig) -> dict:
    """check -> (fail level, pass level): ``cfg``'s ``<check>_fail`` and ``<check>_pass``, for every check."""
    return {name: (float(cfg[f"{name}_fail"]), float(cfg[f"{name}_pass"])) for name in CHECKS}


@dataclass
class Check:
    value: float
    score: float
    passed: bool


@dataclass
class Verdict:
    """``confidence`` in [0, 1]; ``checks``: name -> ``Check``; ``failed``: the names of the failed checks.
    ``uv_right`` (M, 2) is the 3D curve projected into the right image (2 px apart at most) and
    ``on_thread`` (M,) says which of its samples lie on the right thread (for the overlay)."""

    confidence: float
    checks: dict
    failed: list
    min_confidence: float
    uv_right: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    on_thread: np.ndarray = field(default_factory=lambda: np.zeros(0, bool), repr=False)

    @property
    def ok(self) -> bool:
        return not self.failed

    def to_json(self) -> dict:
        return {name: {"value": round(float(c.value), 4), "score": round(float(c.score), 3), "passed": c.passed}
                for name, c in self.checks.items()}

    def reason(self) -> str:
        """``"low confidence: right_on_thread 0.41, grasp_end 0"``: the failed checks with their values."""
        parts = ", ".join(f"{n} {self.checks[n].value:.3g}" for n in self.failed)
        return f"low confidence {self.confidence:.2f}: {parts}"


def _score(value: float, fail: float, sure: float) -> float:
    """0 at ``fail``, 1 at ``sure``, linear between (either order); equal levels: the check is off (1)."""
    if sure == fail:
        return 1.0
    if not np.isfinite(value):
        return 0.0
    return min(max((float(value) - fail) / (sure - fail), 0.0), 1.0)


def _image_evidence(image, binarize: BinarizeConfig, cfg: VerifyConfig, uv: np.ndarray, width: float, level: float,
                    band, bridge_widths: float | None = None):
    """(share on the thread, on-thread flags, distances in widths, mask, tolerance) of the image points
    ``uv`` against an independent thread mask of ``image``; the share leaves out short runs where the
    thread is unseen (``bridged``: up to ``bridge_widths`` widths, default ``verify.end_widths``)."""
    tol = 0.5 * width + cfg.tolerance_px
    margin = (cfg.end_widths + 2.0) * width + tol + 2.0
    mask = ThreadMask(image, binarize, uv, level, margin, band)
    reach = 2.0 * width + tol
    normal = normals(uv)
    dist = mask.distance(uv, normal, reach)
    on = dist <= tol
    unseen = ~np.isfinite(dist)
    beside = np.flatnonzero(~on & ~unseen)  # the thread found, but off the curve: unless a glint is there
    if len(beside):
        unseen[beside] = mask.highlight(uv[beside], normal[beside], width + tol)
    gap = bridged(unseen, uv, (cfg.end_widths if bridge_widths is None else bridge_widths) * width)
    return float(on.sum() / max(int((~gap).sum()), 1)), on, np.minimum(dist, reach) / width, mask, tol


def grasp_depth_value(local_px: float, calib, keypoints_left: np.ndarray, recon, fixed_px: float = np.inf) -> float:
    """The ``grasp_depth`` check's value (px of disparity): the worse of ``local_px``, ``grasp_depth_px`` from the
    thread's local direction at the grasp (as ``verify`` has it), and ``grasp_depth_px`` from the chord from the
    last key point. The reconstruction smooths the grasp's depth with that key point's, so where the stretch
    between them runs along the epipolar lines the grasp's depth is carried from it even if the thread crosses
    its own epipolar line steeply at the grasp (a grasp 2.4 mm off passed on the local direction alone). At most
    ``fixed_px`` (``fixed_uncertainty``): where the thread's centres on either side of the grasp fix its depth,
    the crossing there does not decide how well it is measured."""
    return min(max(float(local_px), grasp_depth_px(calib, keypoints_left, recon)), float(fixed_px))


def fixed_uncertainty(measured_px: float, calib, depth: float, tolerance: float) -> float:
    """``measured_px`` (``verify_evidence.measured_uncertainty``: the grasp's disparity uncertainty that the
    thread's centres around it leave) where it fixes the grasp's ``depth`` within the grasp ``tolerance``, else
    inf: the images leave the grasp's depth unfixed, and its own crossing with the epipolar line says how far."""
    return float(measured_px) if calib.depth_error(float(depth), float(measured_px)) <= tolerance else float("inf")


def verify(result, left_image: np.ndarray, right_image: np.ndarray, calib, params,
           grasp_click=None, tip_click=None, bridge_widths: float | None = None) -> Verdict | None:
    """The ``Verdict`` of a stereo ``DetectionResult`` (module docstring), ``None`` without a 3D curve.
    Images, calibration and the clicks are those the result was found with (pixels of ``result``);
    without the grasp click ``grasp_click`` passes, without the operator's tip click ``click_distance``.
    ``bridge_widths``: unseen runs the on-thread shares leave out, in widths (default ``verify.end_widths``;
    tracking passes more where the previous frame's curve vouches for a stretch an instrument hides,
    ``ros.operator_job.detect_job``)."""
    if result.points is None or result.right_thread is None or len(result.points) < 2:
        return None
    cfg, b = params.verify, params.binarize
    left, thread = result.left, result.right_thread
    peak = float(left.band.threshold) / b.threshold_frac if left.band is not None else 1.0
    level = max(b.min_contrast, cfg.mask_level * peak)
    points = np.asarray(result.points, float)
    uv_curve, uv_r = calib.project(points)
    reach = cfg.grasp_tangent_widths * left.thread_width  # the thread's local direction at the grasp
    sine = grasp_sine(calib, uv_curve, params.reconstruction, reach)
    depth_px = params.reconstruction.disparity_noise_px / sine  # ``grasp_depth_px``
    evidence = grasp_evidence(calib, result, (left_image, right_image), uv_curve, b, params.reconstruction, cfg,
                              params.ipdic.pale_core_widths, depth_px)
    tolerance = grasp_tolerance(float(result.length), cfg)
    # the thread's centres leave the grasp unmeasured: the patch alone measures it, over the whole search
    patch = grasp_patch_interval(left_image, right_image, calib, left.grasp, float(points[-1, 2]), left.thread_width,
                                 tolerance, b, cfg, (left.band, thread.band), sine, wide=not evidence.centred)
    fixed_px = fixed_uncertainty(evidence.uncertainty_px, calib, float(points[-1, 2]), tolerance)
    _, uv_r = densify(points, uv_r)
    share_r, on_r, dist_r, mask_r, tol_r = _image_evidence(right_image, b, cfg, uv_r, thread.width, level,
                                                           thread.band, bridge_widths)
    _, uv_l = densify(points, uv_curve)
    share_l, _, _, mask_l, tol_l = _image_evidence(left_image, b, cfg, uv_l, left.thread_width, level,
                                                   left.band, bridge_widths)
    broken = (goes_on(mask_l, uv_l, left.thread_width, tol_l, cfg.end_widths)
              and not goes_on(mask_r, uv_r, thread.width, tol_r, cfg.end_widths))
    values = {
        "right_on_thread": share_r,
        "right_distance": float(dist_r.mean()),
        "left_on_thread": share_l,
        "grasp_end": 0.0 if broken else 1.0,
        "depth_interpolated": 0.0 if result.depth_interpolated is None else float(result.depth_interpolated),
        "tip_correlation": float(thread.correlation),
        "bend": max_bend_deg(points, cfg.bend_arc_widths * thread_diameter(calib, points, left.thread_width)),
        "grasp_depth": grasp_depth_value(depth_px, calib, left.keypoints, params.reconstruction, fixed_px),
        "grasp_patch": patch[0],
        "grasp_patch_span": patch[1],
        "grasp_click": 0.0 if grasp_click is None else grasp_click_excess(left_image, left, grasp_click,
                                                                          float(left.band.threshold), b),
        "grasp_resolution": evidence.resolution,
        "click_distance": click_distance(left, tip_click, grasp_click, cfg.click_error_px),
        "gap_measured": 1.0 if gaps_measured(thread.gaps, left.keypoints, result.keypoints_right,
                                             result.depth_filled, calib, cfg.gap_epipolar_deg,
                                             cfg.gap_max_slope) else 0.0,
        "tip_free": 0.0 if tip_hidden(left_image, b, uv_l, left.thread_width, tol_l, level, left.band, tip_click,
                                      cfg.tip_gap_widths, params.keypoints.bridge_width_ratio,
                                      cfg.tip_gap_contrast) else 1.0,
        **_look(left_image, b, cfg, uv_l, left, level, tip_click),
    }
    return judge(values, cfg, uv_r, on_r)


def _look(image, binarize: BinarizeConfig, cfg: VerifyConfig, uv: np.ndarray, left, level: float, tip_click) -> dict:
    """``tip_run`` and ``tissue_hue`` of the left structure ``uv`` (tip first) that the operator's clicks found;
    a sure pass without the operator's tip click (tracking: the previous frame's result vouches for it)."""
    if tip_click is None:
        return {"tip_run": min(cfg.tip_run_fail, cfg.tip_run_pass), "tissue_hue": 1.0}
    return {"tip_run": tip_run_widths(image, binarize, uv, left.thread_width, level, left.band, cfg),
            "tissue_hue": tissue_hue(image, uv, left.thread_width, cfg, binarize.polarity)}


def judge(values: dict, cfg: VerifyConfig, uv_right=None, on_thread=None) -> Verdict:
    """Scores, confidence and failed checks of the check ``values`` under ``cfg``."""
    scores = {name: _score(value, *check_levels(cfg)[name]) for name, value in values.items()}
    confidence = float(np.prod(list(scores.values())))
    # below the threshold alone, or (the product below it) below a sure pass
    bar = cfg.min_confidence if min(scores.values()) < cfg.min_confidence or confidence >= cfg.min_confidence else 1.0
    checks = {name: Check(values[name], score, score >= bar) for name, score in scores.items()}
    failed = [n for n, c in checks.items() if not c.passed]
    v = Verdict(confidence, checks, failed, cfg.min_confidence)
    if uv_right is not None:
        v.uv_right, v.on_thread = np.asarray(uv_right, float), np.asarray(on_thread, bool)
    return v


class LowConfidenceError(NotFoundError):
    """A stereo result that failed its self-check; ``result`` keeps it for inspection (overlay, status)."""

    def __init__(self, result):
        super().__init__(result.verdict.reason())
        self.result = result


def status_document(stamp_ns: int, frame_id: str, result=None, error: str | None = None) -> dict:
    """The node's ``~/result`` status: the image stamp, whether a grasp was published (``ok``), the
    confidence and failed checks, the length (m), how much longer it may be where the depth is unmeasured
    (``length_uncertainty``, m: ``length_range.py``) and the grasp pose, or the error."""
    verdict = getattr(result, "verdict", None)
    has_3d = result is not None and result.grasp_pose is not None
    spread = getattr(result, "length_range", None) if has_3d else None
    return {
        "stamp": {"sec": int(stamp_ns // 1_000_000_000), "nanosec": int(stamp_ns % 1_000_000_000)},
        "frame_id": frame_id,
        "ok": error is None and has_3d,
        "confidence": None if verdict is None else round(float(verdict.confidence), 4),
        "failed_checks": [] if verdict is None else list(verdict.failed),
        "length": float(result.length) if has_3d else None,
        "length_uncertainty": None if spread is None else round(float(spread.uncertainty_m), 6),
        "grasp": result.grasp_pose.to_json() if has_3d else None,
        "error": error,
    }
