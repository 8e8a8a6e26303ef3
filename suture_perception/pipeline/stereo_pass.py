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

"""The stereo pass of ``detect``: right tip, IPdIC or baseline matching, reconstruction, checks."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..stereo import baseline, depth_fit, interval_depth, ipdic, rig_geometry, right_tip, tip_views
from ..stereo.thread_hue import hued_thread, recentred_grasp, right_darkness, thread_hue
from ..stereo.length_range import length_range
from ..geometry.calibration import StereoCalibration
from ..errors import InputError, NotFoundError
from ..geometry.polyline import closed_length
from ..left.darkness import ImageDarkness
from ..params import BinarizeConfig, IpdicConfig, ReconstructionConfig, ThreadConfigs, coerce
from ..stereo.bend_match import match_with_optional
from ..stereo.reconstruction import key_sines, reconstruct
from .results import DetectionResult, LeftDetection
from .left_pass import _can_retry, _retry_params, _tick


def _geometry_at_tip(calib, ipdic: IpdicConfig, geometry, left: LeftDetection, thread):
    """The virtual points V^C for matching: ``geometry`` when the right tip's depth lies within its
    working volume (``ipdic.vp_depth_min..max``), else a V^C around that depth (a rig of another
    size, or a thread beyond the volume: V^C's affine predictions extrapolated from other depths
    miss the thread). Its bounds are powers of ``ipdic.vp_refit_factor`` with the tip's depth
    at least a factor inside, so nearby depths share one cached V^C."""
    lo, hi = geometry.depth_range
    z = float(calib.triangulate(left.tip[None], np.asarray(thread.tip, float)[None])[0][0, 2])
    if not np.isfinite(z) or z <= 0.0 or lo <= z <= hi:
        return geometry
    f = ipdic.vp_refit_factor
    k = np.floor(np.log(z) / np.log(f))
    try:
        near = replace(ipdic, vp_depth_min=coerce("ipdic.vp_depth_min", float(f ** (k - 1))),
                       vp_depth_max=coerce("ipdic.vp_depth_max", float(f ** (k + 2))))
    except InputError:  # beyond the depths a working volume may have (T in the wrong unit)
        return geometry
    return rig_geometry.stereo_geometry(calib, near, np.vstack([left.keypoints, left.keypoints_extra]))


def check_stereo_inputs(left_shape: tuple[int, ...] | None, right: np.ndarray, calib) -> None:
    """``InputError`` unless ``calib`` is a ``StereoCalibration`` for images of these sizes."""
    if not isinstance(calib, StereoCalibration):
        raise InputError(f"calib must be a StereoCalibration, got {type(calib).__name__}")
    for name, shape in (("left", left_shape), ("right", right.shape)):
        if shape is not None and (shape[1], shape[0]) != tuple(calib.right.size):
            w, h = calib.right.size
            raise InputError(f"{name} image is {shape[1]}x{shape[0]} but the calibration is for {w}x{h}")


def detect_stereo(result: DetectionResult, right: np.ndarray, calib, params, timing: dict,
                  left_shape: tuple[int, ...] | None = None, left_image: np.ndarray | None = None) -> None:
    """Stereo half, filling ``result`` in place: right tip (III-B), key point matching (III-C,
    ``ipdic.matcher``), reconstruction. Stage times ``right_tip_s``, ``ipdic_s``, ``reconstruction_s``;
    ``setup_s`` is the one-off build of the virtual points for a new calibration, only around the key
    points if that gives the same match (``rig_geometry.stereo_geometry``; ~0 once the full set exists).

    Unmatched inner key points are left out of the reconstruction (NaN in ``keypoints_right``);
    an unmatched grasp raises ``NotFoundError``. With ``left_image``, a thread whose colour differs from the
    surface's has the right darkness of the matching and the depth fit gated by it (``_colour_evidence``).
    """
    check_stereo_inputs(left_shape, right, calib)
    left = result.left
    t = time.perf_counter()
    # virtual points: built once per calibration (a new one: only around the key points)
    geometry = rig_geometry.stereo_geometry(calib, params.ipdic, np.vstack([left.keypoints, left.keypoints_extra]))
    t = _tick(timing, "setup_s", t)
    retry = _retry_params(params).binarize if _can_retry(params.binarize) else None
    thread = _right_thread(right, left, calib, ThreadConfigs.of(params), retry, geometry)
    geometry = _geometry_at_tip(calib, params.ipdic, geometry, left, thread)
    t = _tick(timing, "right_tip_s", t)
    hue, hued = _colour_evidence(left, thread, left_image, right, params)
    if params.ipdic.matcher == "baseline":
        kr, extra_r = _match_baseline(calib, left, thread, params.ipdic)
    else:
        kr, extra_r = _match_ipdic(result, calib, left, hued, ipdic.MatchConfigs.of(params), geometry)
    t = _tick(timing, "ipdic_s", t)
    if not np.all(np.isfinite(kr[-1])):
        raise NotFoundError("the grasp point has no match in the right image")
    dark_right = right_darkness(right, params.binarize, hue)
    _tip_in_both_views(calib, left, kr, hued, dark_right, params.ipdic)
    fit = None
    if params.reconstruction.depth_fit:
        fit = depth_fit.fit_depths(calib, left.keypoints, kr, left, hued, dark_right,
                                   params.reconstruction, params.ipdic, result.depth_filled)
        if fit is not None:
            kr, result.depth_filled = fit.keypoints_right, fit.depth_filled
            result.depth_interpolated = float(np.mean(fit.depth_filled))
        else:  # many pixels of disparity: the depth fit only for a grasp IPdIC could not measure
            grasp = _fit_grasp(calib, left, kr, hued, dark_right, params, result.depth_filled)
            if grasp is not None:
                kr, result.depth_filled = grasp
                result.depth_interpolated = float(np.mean(result.depth_filled))
        t = _tick(timing, "depth_fit_s", t)
    ok = np.all(np.isfinite(kr), axis=1)
    filled = None if result.depth_filled is None else np.asarray(result.depth_filled, bool)[ok]
    if fit is not None:  # the curve through the dense samples: the bends between key points too
        rec = reconstruct(calib, fit.samples_left, fit.samples_right, params.reconstruction, thread.band.may_hold)
    else:  # many pixels of disparity: the key points, measured samples between them where they disagree
        rec = reconstruct(calib, left.keypoints[ok], kr[ok], params.reconstruction, thread.band.may_hold, filled)
        rec = interval_depth.refine_between(calib, rec, left.keypoints[ok], kr[ok], left, hued,
                                            params.reconstruction, params.ipdic)
    result.length_range = length_range(calib, rec.points, left.keypoints[ok], filled, params.reconstruction,
                                       (rec.raw_points, rec.keypoints_3d))
    _tick(timing, "reconstruction_s", t)
    _fill(result, calib, left, kr, extra_r, thread, rec)


def _colour_evidence(left: LeftDetection, thread, left_image: np.ndarray | None, right: np.ndarray, params):
    """The thread's colour against the surface's at the left key points (``thread_hue.thread_hue``, None: not
    distinct, or a bright thread, ``binarize.polarity``, whose surface no shadow darkens into it) and the right
    thread with its band's darkness gated by it (the same thread when None); the left grasp (``left``, in place)
    moved across by what the gate changes in its profile (``thread_hue.recentred_grasp``)."""
    dark = params.binarize.polarity == "dark"
    hue = thread_hue(left_image, left.keypoints, left.thread_width, params.ipdic) if dark else None
    if hue is not None and left.band is not None:  # the left grasp centred on the same evidence as the right one
        left.keypoints[-1] = recentred_grasp(left.keypoints, left.band, left_image, hue, left.thread_width)
        left.grasp = left.keypoints[-1].copy()
    return hue, hued_thread(thread, right, hue)


def _shallow_grasp(calib, keypoints_left: np.ndarray, filled: np.ndarray | None, rec: ReconstructionConfig
                   ) -> tuple[np.ndarray, float] | None:
    """The key points at the grasp end measured on an epipolar crossing shallower than
    ``reconstruction.depth_fit_grasp_shallow_sine`` counted as unmeasured: (``filled`` with them set, the
    grasp's crossing sine), or None when the grasp's crossing is steeper (or the rule is off). There an
    across error ``e`` of a centre in either image moves the crossing ``e / sine`` along the line (a vessel
    or a shadow beside a dark thread, a glint), and the grasp's depth is better told by the whole thread."""
    lim = float(rec.depth_fit_grasp_shallow_sine)
    if lim <= 0.0 or filled is None or len(keypoints_left) < 3:
        return None
    sine = key_sines(calib, np.asarray(keypoints_left, float))
    if not sine[-1] < lim:
        return None
    start = len(sine) - 1
    while start > 1 and sine[start - 1] < lim:
        start -= 1
    out = np.array(filled, bool)
    out[start:] = True
    return out, float(sine[-1])


def _fit_grasp(calib, left: LeftDetection, kr: np.ndarray, thread, dark: ImageDarkness, params,
               filled: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """``depth_fit.fit_unmeasured_grasp`` (many pixels of disparity) for a grasp IPdIC left unmeasured, or
    measured on a shallow crossing (``_shallow_grasp``): there the fit stands only when no single one of its
    measurements moves the grasp by more than that crossing's own uncertainty, ``across_noise_px / sine``
    of disparity (else the measured crossing is as good as the fit, which one profile decides), with at most
    ``reconstruction.depth_fit_shallow_samples`` dense samples (a grasp already unmeasured: as before)."""
    rec = params.reconstruction
    shallow = _shallow_grasp(calib, left.keypoints, filled, rec)
    if shallow is not None and not np.any(np.asarray(filled, bool)[-2:]):
        filled, sine = shallow
        noise = float(rec.across_noise_px) or float(rec.disparity_noise_px)
        # its jackknife refits once per sample, a long thread's fit with fewer of them
        bar = min(float(rec.depth_fit_grasp_max_influence_px), noise / max(sine, 1e-6))
        rec = replace(rec, depth_fit_grasp_max_influence_px=bar,
                      depth_fit_max_samples=min(int(rec.depth_fit_max_samples), int(rec.depth_fit_shallow_samples)))
    elif shallow is not None:
        filled = shallow[0]
    return depth_fit.fit_unmeasured_grasp(calib, left.keypoints, kr, left, thread, dark, rec, params.ipdic, filled)


def _tip_in_both_views(calib, left: LeftDetection, kr: np.ndarray, thread, dark: ImageDarkness,
                       ipdic: IpdicConfig) -> None:
    """The left tip (``left.tip``, ``keypoints[0]``) and its match ``kr[0]`` moved back, in place, to the
    end of the stretch both views show (``tip_views.tip_seen_in_both``)."""
    if ipdic.tip_views_widths <= 0.0 or thread.band is None:
        return
    w = float(thread.width)
    band = depth_fit._right_darkness(dark, kr[:2], 3.0 * w + 2.0 * float(np.linalg.norm(left.keypoints[1] - left.tip)),
                                     float(thread.band.threshold))
    moved = tip_views.tip_seen_in_both(calib, left.keypoints, kr, band, w, ipdic)
    if moved is not None:
        left.tip = moved[0].copy()
        left.keypoints[0], kr[0] = moved


def _right_thread(right, left, calib, cfg: ThreadConfigs, retry: BinarizeConfig | None, geometry):
    """The right thread (``right_tip.find_right_tip``), searched again when its outline is much shorter
    than the left one: with the left retry pass's threshold (``retry``, the retry pass's binarisation; None:
    it is no lower), then with bands reaching the grasp's side."""
    thread = right_tip.find_right_tip(right, left, calib, cfg, geometry)
    right_length = closed_length(thread.contour)
    if retry is not None and right_length < cfg.ipdic.retry_outline_ratio * closed_length(left.contour):
        # the right mask broke (a highlight, a fade): search again with the left retry pass's threshold
        try:
            second = right_tip.find_right_tip(right, left, calib, replace(cfg, binarize=retry), geometry)
            if closed_length(second.contour) > right_length:
                thread, right_length = second, closed_length(second.contour)
        except NotFoundError:
            pass
    if right_length < cfg.ipdic.retry_outline_ratio * closed_length(left.contour):
        # still short: a gap (a glint) the windows' bands cut off; bands reaching the grasp's side
        try:
            third = right_tip.find_right_tip(right, left, calib, cfg, geometry, reach=True)
            if closed_length(third.contour) > right_length:
                thread = third
        except NotFoundError:
            pass
    return thread


def _match_baseline(calib, left, thread, ipdic: IpdicConfig):
    """Right key points and second set by the baseline matcher (``ipdic.matcher`` baseline)."""
    rings = [thread.contour] + list(thread.holes)
    kr = baseline.match_baseline(calib, left.keypoints, rings, thread.tip, thread.width, ipdic.max_chord_widths)
    extra_r = np.full((len(left.keypoints_extra), 2), np.nan)
    if len(extra_r) and np.all(np.isfinite(kr[-1])):
        try:  # the second set continues from the grasp; its own end may stay unmatched
            extra_r = baseline.match_baseline(calib, np.vstack([left.grasp, left.keypoints_extra]), rings,
                                              kr[-1], thread.width, ipdic.max_chord_widths)[1:]
        except NotFoundError:
            pass
    return kr, extra_r


def _match_ipdic(result, calib, left, thread, cfg: ipdic.MatchConfigs, geometry):
    """Right key points and second set by IPdIC; fills ``result``'s depth_filled and depth_interpolated."""
    match = match_with_optional(calib, left.keypoints, left.keypoints_inserted, thread, cfg, geometry, left=left)
    kr = match.keypoints
    result.depth_filled = np.array([step.depth for step in match.steps], bool)
    result.depth_interpolated = float(np.mean(result.depth_filled))
    extra_r = (ipdic.match_ipdic(calib, np.vstack([left.grasp, left.keypoints_extra]), thread, cfg,
                                 geometry, start_right=kr[-1]).keypoints[1:]
               if len(left.keypoints_extra) and np.all(np.isfinite(kr[-1])) else np.zeros((0, 2)))
    return kr, extra_r


def _fill(result, calib, left, kr, extra_r, thread, rec) -> None:
    """Copy the right key points, the second set's points and the reconstruction into ``result``."""
    result.tip_right, result.grasp_right = kr[0].copy(), kr[-1].copy()
    result.keypoints_right, result.keypoints_extra_right = kr, extra_r
    ok_extra = np.all(np.isfinite(extra_r), axis=1)
    result.points_extra = calib.triangulate(left.keypoints_extra[ok_extra], extra_r[ok_extra])[0] \
        if ok_extra.any() else np.zeros((0, 3))
    result.points, result.length = rec.points, rec.length
    result.tip_pose, result.grasp_pose = rec.tip_pose, rec.grasp_pose
    result.reprojection_error = rec.reprojection_error
    result.right_thread, result.reconstruction = thread, rec
