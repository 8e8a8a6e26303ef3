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

"""One left pass of ``detect`` (``_left_pass``), the parameters of the retry pass and the checks the
passes' results are held to (``pipeline.passes`` declares the passes)."""
from __future__ import annotations

import time

import numpy as np

from ..left import ccic as ccic_mod
from ..left.binarize import TextureError, binarize
from ..left.contour import three_layer_contour, trace_contours
from ..left.darkness import sample_across
from ..errors import NotFoundError
from ..geometry.polyline import arc_length
from ..left.gaps import bridge_gaps, tip_across_gaps
from ..left.keypoints import plan_keypoints
from ..params import BinarizeConfig, KeypointsConfig, ThreadConfigs
from .hypotheses import _add_hypotheses, _candidates, _choose_hypothesis
from .nearest_thread import _check_nearest_thread
from .results import LeftDetection, Outcome, PassResult


def _roi_box(click: np.ndarray, size: float) -> tuple[float, float, float, float]:
    h = size / 2.0
    return click[0] - h, click[1] - h, click[0] + h, click[1] + h


def _tick(timing: dict, key: str, t0: float) -> float:
    now = time.perf_counter()
    timing[key] = timing.get(key, 0.0) + now - t0
    return now


def _left_pass(left, r, tip_click, grasp_click, cfg: ThreadConfigs, timing: dict) -> PassResult:
    """One attempt of the left half with the sections ``cfg`` of its parameters (see ``passes.detect_left``).

    Every valid CCIC candidate (at most ``ccic.max_hypotheses``, least penalty - Eq. 6 plus the
    contrast term ``ccic.with_contrast`` - first) is closed and gets its grasp;
    ``_choose_hypothesis`` picks one. Only a RoI without any valid candidate gives way to the
    larger retry RoI (texture at the clicks does not); candidates none of which reaches the grasp
    click's RoI end in MISSED_GRASP. The chosen tip is followed across glints that cut the last
    pixels off the thread (``gaps.tip_across_gaps``, not farther from the tip click). A result whose
    grasp is no foot of the grasp click is NO_FOOT. ``NotFoundError`` of ``left/`` (nothing dark,
    texture, no key points) is not caught.
    """
    hyps, failure, band, roi, missed = [], None, None, None, []
    for roi_size in dict.fromkeys((cfg.ccic.roi_size, cfg.ccic.retry_roi_size)):
        try:
            band, contours, t = _traced_band(left, r, tip_click, grasp_click, cfg, roi_size, timing)
        except TextureError:  # a larger RoI holds the same texture at the clicks (and dilutes its share)
            raise
        except NotFoundError as exc:  # nothing dark in this RoI: try the larger one
            failure = exc
            continue
        roi = _roi_box(tip_click, roi_size)
        cands = _candidates(contours, roi, tip_click, cfg.ccic, cfg.binarize, band)
        failure = (_add_hypotheses(cands, contours, grasp_click, cfg.ccic, cfg.keypoints, cfg.ipdic, band, hyps, missed)
                   if cands
                   else NotFoundError("no thread tip in the RoI of the tip click"))
        t = _tick(timing, "ccic_s", t)
        if cands:  # the larger RoI is for a tip that left the first one (Fig. 9), not for a broken thread
            break
    if not hyps:
        if missed and failure is not None:
            return PassResult(Outcome.MISSED_GRASP, error=failure, pieces=tuple(missed))
        return PassResult(Outcome.NOT_FOUND, error=failure if failure is not None
                          else NotFoundError("no thread tip in the RoI of the tip click"))
    h = _choose_hypothesis(hyps, tip_click, grasp_click, cfg.ccic, cfg.keypoints)
    if cfg.keypoints.nearer_ratio > 0.0:
        nearer = _check_nearest_thread(h, contours, grasp_click, cfg.binarize, cfg.keypoints, cfg.ipdic, band)
        if nearer is not None:
            return nearer
    # glints that cut the last pixels off the thread leave pieces too short to bridge beyond its end
    h.tip = tip_across_gaps(h.tip, h.closed, h.width, contours, ccic_mod.contour_boxes(contours), h.cand.contour,
                            band.scale, cfg.keypoints, cfg.ccic, tip_click)
    outcome = Outcome.FOUND if h.grasp.foot else Outcome.NO_FOOT
    try:
        kps = plan_keypoints(h.closed, h.holes, h.tip, grasp_click, h.width, cfg.keypoints, cfg.ipdic,
                             darkness=band.darkness, origin=(band.x0, band.y0), threshold=band.threshold, grasp=h.grasp,
                             tip_axis=h.axis)
    finally:
        _tick(timing, "keypoints_s", t)
    return PassResult(outcome, found=_detection(left, roi, h, kps, band))


def _traced_band(left, r, tip_click, grasp_click, cfg: ThreadConfigs, roi_size: float, timing: dict):
    """The band binarized in the RoI of ``roi_size`` (``NotFoundError`` when nothing dark), its outlines
    traced and bridged across gaps: (band, outlines, time after the contour step)."""
    t = time.perf_counter()
    try:
        band = binarize(left, cfg.binarize, cfg.contour, cfg.ccic, cfg.keypoints, tip_click, grasp_click,
                        roi_size=roi_size, r=r)
    finally:
        t = _tick(timing, "binarize_s", t)
    thin = three_layer_contour(band.mask, cfg.contour.max_iterations)
    contours = [band.to_original(c) for c in trace_contours(thin, cfg.contour.min_outline)]
    # a glint or lint across the thread; one that tapers both sides near the tip click too
    band, contours = bridge_gaps(band, contours, cfg.keypoints, cfg.ccic, cfg.contour,
                                 short=(tip_click, roi_size / 2.0), ragged=True)
    t = _tick(timing, "contour_s", t)
    return band, contours, t


def _detection(left, roi, h, kps, band) -> LeftDetection:
    """The ``LeftDetection`` of hypothesis ``h`` with its key points ``kps`` (the RoI clipped to the image)."""
    x0, y0, x1, y1 = roi
    hh, w = left.shape[:2]
    roi_int = (max(int(round(x0)), 0), max(int(round(y0)), 0), min(int(round(x1)), w), min(int(round(y1)), hh))
    return LeftDetection(tip=h.tip, grasp=kps.grasp, keypoints=kps.keypoints, keypoints_extra=kps.extra,
                         keypoints_inserted=kps.inserted,
                         contour=h.closed, tip_index=0, roi=roi_int, thread_width=h.width,
                         tip_contour=h.closed[0].copy(), holes=h.holes, band=band,
                         self_crossing=len(kps.extra) > 0, grasp_edges=(h.grasp.i1, h.grasp.i2), tip_faint=h.faint)


def _broken_at_grasp(res: LeftDetection, grasp_click: np.ndarray) -> bool:
    """The thread's outline ends at the grasp while the grasp click lies beyond that end: the
    mask is likely broken there, the thread going on with less contrast. The outline ends at the
    grasp when its arc from the grasp's edge point P_j round the far side to P_k (Algorithm 3)
    is under four widths and turns convexly, its two sides a width of arc from the apex at least
    0.6 widths apart (a thread's end cap, not a notch or a thin sliver where the thread meets its
    shadow), and the grasp lies within two widths of its apex (so does the midpoint of P_j and P_k,
    under four widths of arc apart; a centreline foot farther off is on the thread beside a bump
    of the outline, not at its end). The click lies beyond it when it is more than a width past
    the apex along the thread's axis there, which points from the midpoint of those two sides to
    the apex (the grasp, that near the apex, gives no reliable direction; on a defocused thread
    it sent the axis across the thread). (At a real end, e.g. the exit point of a closed shape,
    the grasp click is beside the thread: at most about half a width past the apex on 39 of the
    40 heart and circle benchmark scenes.)"""
    i1, i2 = res.grasp_edges if res.grasp_edges is not None else (None, None)
    if i2 is None:
        return False
    c, w = res.contour, res.thread_width
    s = arc_length(c)
    a1, a2 = np.interp([i1, i2], np.arange(len(s)), s)
    if abs(a1 - a2) >= 4.0 * w:
        return False
    mid = 0.5 * (a1 + a2)
    at = np.array([mid - w, mid, mid + w])
    a, m, b = np.stack([np.interp(at, s, c[:, 0]), np.interp(at, s, c[:, 1])], axis=1)
    turn = (m[0] - a[0]) * (b[1] - m[1]) - (m[1] - a[1]) * (b[0] - m[0])
    if turn * ccic_mod.orientation(c) <= 0.0 or float(np.linalg.norm(a - b)) < 0.6 * w:
        return False
    if float(np.linalg.norm(m - res.grasp)) > 2.0 * w:  # the centreline foot left the cap: not its end
        return False
    axis = m - 0.5 * (a + b)  # out of the end cap, from the midpoint of its two sides
    norm = float(np.linalg.norm(axis))
    return norm > 1e-9 and float((np.asarray(grasp_click, float) - m) @ axis) / norm > w


def _ridge_share(keypoints: np.ndarray, darkness: np.ndarray, origin, width: float, level: float) -> float:
    """Share of the key point chain that runs on a darkness ridge of about the thread's width.

    The polyline W_1..W_G is sampled every pixel, a ``width`` clear of its ends; at each sample
    the darkness ``r`` (``darkness``, whose pixel (0, 0) is ``origin`` in the image) is read across
    the chain out to two widths. A sample is on the ridge when that profile peaks within one
    ``width`` of the chain and is lower by at least ``level`` somewhere between one and two widths
    out on both sides (a thin line, not an edge, a wide smear or a gap in the thread).
    """
    kp = np.asarray(keypoints, float)
    seg = np.diff(kp, axis=0)
    s = arc_length(kp)
    length = np.diff(s)
    at = np.arange(width, s[-1] - width, 1.0)
    if len(at) == 0:
        return 0.0
    i = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1)
    tan = seg[i] / np.maximum(length[i], 1e-9)[:, None]
    normal = np.stack([-tan[:, 1], tan[:, 0]], axis=1)
    taus = np.linspace(-2.0 * width, 2.0 * width, 17)
    prof = sample_across(darkness, np.asarray(origin, float), kp[i] + (at - s[i])[:, None] * tan, normal, taus)
    centred = np.abs(taus[np.argmax(prof, axis=1)]) <= width
    sides = np.maximum(prof[:, taus <= -width].min(axis=1), prof[:, taus >= width].min(axis=1))
    return float(np.mean(centred & (prof.max(axis=1) - sides >= level)))


def _extended_piece(res: LeftDetection, pieces: list) -> float | None:
    """Width of the retry pass's piece that ``res`` extends, None if it extends none: a piece whose
    tip lies within one of its widths of ``res``'s tip (the same end), or inside ``res``'s outline
    (within a width of it) and no farther from ``res``'s tip along its key point chain than the
    chain's first step (the lower threshold carried the same thread on past where its mask ended:
    a faded or thinner last stretch before the tip)."""
    first = float(np.linalg.norm(res.keypoints[1] - res.keypoints[0])) if len(res.keypoints) > 1 else 0.0
    for tip, width in sorted(pieces, key=lambda pw: float(np.linalg.norm(res.tip - pw[0]))):
        gap = float(np.linalg.norm(res.tip - tip))
        if gap <= width:
            return width
        inside = float(np.min(np.linalg.norm(res.contour - tip, axis=1))) <= width
        if inside and gap <= first:
            return width
    return None


def _rescue_holds(res: LeftDetection, pieces, grasp_click: np.ndarray, b: BinarizeConfig,
                  kp: KeypointsConfig) -> bool:
    """Whether the rescue pass's result ``res`` stands. That pass is for a thread whose contrast faded over
    a long stretch (strong light): neither earlier pass reached the grasp click from the tip, so the retry
    pass is repeated with the lower hysteresis ``binarize.rescue_hysteresis``, which can bridge the
    stretch - or join the thread to shadows and texture. Its result stands only when it is the thread
    the retry pass found, bridged along the thread:

    * its grasp is a foot of the grasp click (FOUND) and its outline does not end there short of the
      click (``_broken_at_grasp``);
    * it extends an outline of the retry pass that missed the grasp click (``_extended_piece`` of the
      retry's ``pieces``: the same thread end, or that end carried on to a tip the retry mask lost - not
      another piece that the lower threshold made the better candidate);
    * its key points follow each other without a jump: at most ``3 eta_2`` apart (Alg. 4 places
      them ``eta_2`` of outline apart, the stop criteria leave under ``2 eta_2`` to the grasp; a
      longer step skips where the outline was too wide for a thread);
    * at least ``binarize.rescue_min_ridge`` of its key point chain runs on a darkness ridge of
      that outline's width (``_ridge_share``), the ridge rising by the lowest contrast the
      rescue mask admits (``rescue_hysteresis`` times the retry floor) above both sides.

    Otherwise the retry pass's failure stands: a failure is safer for the robot than a wrong grasp.
    """
    if _broken_at_grasp(res, grasp_click):
        return False
    width = _extended_piece(res, pieces)
    if width is None:
        return False
    if np.linalg.norm(np.diff(res.keypoints, axis=0), axis=1).max() > 3.0 * kp.eta_2:
        return False
    band = res.band
    peak = band.threshold / b.threshold_frac
    level = b.rescue_hysteresis * max(b.min_contrast, min(b.retry_floor_frac, b.floor_frac) * peak)
    return _ridge_share(res.keypoints, band.darkness, (band.x0, band.y0), width, level) >= b.rescue_min_ridge


def _can_retry(b: BinarizeConfig) -> bool:
    """Whether a second binarisation pass (``binarize.retry_floor_frac``, ``retry_hysteresis``) is
    any lower than the first."""
    return b.retry_floor_frac < b.floor_frac or b.retry_hysteresis < b.hysteresis


# the parameters the retry pass changes ("section.name" -> its value from the first pass's parameters)
RETRY = {"binarize.floor_frac": lambda p: min(p.binarize.retry_floor_frac, p.binarize.floor_frac),
         "binarize.hysteresis": lambda p: min(p.binarize.retry_hysteresis, p.binarize.hysteresis)}


def changed_values(params, changes) -> dict:
    """The ``params.replace`` keywords of ``changes`` ("section.name" -> its value from ``params``)."""
    return {key.replace(".", "__"): value(params) for key, value in changes.items()}


def _retry_params(params):
    """Parameters of the second binarisation pass (``RETRY``)."""
    return params.replace(**changed_values(params, RETRY))
