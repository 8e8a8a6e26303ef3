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

"""The single entry point of the pure core: ``detect(...)`` and its result dataclass.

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
from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from . import baseline, ipdic
from . import working_scale as scale_mod
from . import ccic as ccic_mod
from .binarize import Band, TextureError, binarize, choose_channel, darkness_image, noise_contrast, remove_black_level
from .calibration import StereoCalibration
from .contour import three_layer_contour, trace_contours
from .errors import InputError, NotFoundError
from .ccic import arc_length, closed_length
from .keypoints import Rings, bridge_gaps, plan_keypoints, refine_grasp
from .reconstruction import Pose, reconstruct
from .verify import verify

_MAX_HYPOTHESES = 4  # CCIC candidates closed and given a grasp per RoI (least Eq. 6 penalty first)


@dataclass
class LeftDetection:
    """Result of the left-image half (CCIC + key points), original left pixels."""

    tip: np.ndarray                 # (2,) centreline end point (not the contour's sharpest pixel)
    grasp: np.ndarray               # (2,) refined grasp point on the centreline (Alg. 3)
    keypoints: np.ndarray           # (G, 2) W_1..W_G, tip first, grasp last
    keypoints_extra: np.ndarray     # (M, 2) second set for a self-intersecting thread (Fig. 14), may be empty
    contour: np.ndarray             # (E, 2) closed contour P^S_{1,E}, ordered, starting at the contour tip
    tip_index: int                  # index of the contour tip in ``contour``
    roi: tuple[int, int, int, int]  # (x0, y0, x1, y1) of the CCIC RoI
    thread_width: float             # estimated thread width (px)
    tip_contour: np.ndarray | None = None  # (2,) the contour's sharpest point (Eq. 5), before the centreline offset
    holes: list = field(default_factory=list)  # closed outlines inside the thread's outline (loops)
    band: Band | None = None        # the binarised band the contour was found in
    self_crossing: bool = False     # the thread outline encloses a loop (Fig. 14)
    grasp_edges: tuple | None = None  # outline indices of the grasp's Alg. 3 edge points (P_j, P_k or None)


@dataclass
class DetectionResult:
    """Everything ``detect`` computes. 2D in original pixels, 3D in metres, left optical frame."""

    left: LeftDetection
    tip_right: np.ndarray | None = None        # (2,)
    grasp_right: np.ndarray | None = None      # (2,)
    keypoints_right: np.ndarray | None = None  # (G, 2), pairs with left.keypoints
    points: np.ndarray | None = None           # (N, 3) smoothed 3D curve, tip to grasp
    length: float | None = None                # metres along the curve, tip to grasp
    tip_pose: Pose | None = None
    grasp_pose: Pose | None = None
    reprojection_error: float | None = None    # px, mean over key point pairs
    keypoints_extra_right: np.ndarray | None = None  # (M, 2) pairs with left.keypoints_extra (self-crossing)
    points_extra: np.ndarray | None = None     # (K, 3) triangulated matched pairs of the second set, in order
    right_thread: Any = None                   # ipdic.RightThread: right contour, epipolar curve, Eq. 9 score
    reconstruction: Any = None                 # reconstruction.Reconstruction (raw points, path orientations)
    timing: dict[str, float] = field(default_factory=dict)  # "<stage>_s" -> seconds, plus "total_s"
    working_scale: int = 1                     # the images were reduced by this factor (``working_scale``)
    # share of the key points whose right point (hence depth) IPdIC interpolated along the thread, where
    # it runs along the epipolar lines: no stereo measurement there, the length tends to come out short
    depth_interpolated: float | None = None
    depth_filled: np.ndarray | None = None     # (G,) bool: that key point's depth was interpolated
    verdict: Any = None  # verify.Verdict: the self-check of a stereo result (confidence, checks), else None

    def to_json(self) -> dict:
        """The CLI's JSON shape (stable across issues): see README, "Offline CLI"."""
        out: dict = {
            "ok": True,
            "tip_left": self.left.tip.tolist(),
            "grasp_left": self.left.grasp.tolist(),
            "keypoints_left": np.asarray(self.left.keypoints).tolist(),
            "keypoints_extra_left": np.asarray(self.left.keypoints_extra).reshape(-1, 2).tolist(),
        }
        if self.tip_right is not None:
            out.update(
                tip_right=self.tip_right.tolist(),
                grasp_right=self.grasp_right.tolist(),
                keypoints_right=[p.tolist() if np.all(np.isfinite(p)) else None  # unmatched -> null
                                 for p in np.asarray(self.keypoints_right, dtype=float)],
                points=np.asarray(self.points).tolist(),
                length=float(self.length),
                grasp_pose=self.grasp_pose.to_json(),
                tip_pose=self.tip_pose.to_json(),
                reprojection_error=float(self.reprojection_error),
                keypoints_extra_right=[p.tolist() if np.all(np.isfinite(p)) else None
                                       for p in np.asarray(self.keypoints_extra_right, dtype=float).reshape(-1, 2)],
                points_extra=np.asarray(self.points_extra, dtype=float).reshape(-1, 3).tolist(),
                depth_interpolated=None if self.depth_interpolated is None else float(self.depth_interpolated),
            )
        if self.verdict is not None:
            out.update(confidence=round(float(self.verdict.confidence), 4), checks=self.verdict.to_json())
            if self.verdict.failed:
                out.update(ok=False, error=self.verdict.reason())
        out["working_scale"] = int(self.working_scale)
        out["timing"] = dict(self.timing)
        return out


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


def _roi_box(click: np.ndarray, size: float) -> tuple[float, float, float, float]:
    h = size / 2.0
    return click[0] - h, click[1] - h, click[0] + h, click[1] + h


def _tick(timing: dict, key: str, t0: float) -> float:
    now = time.perf_counter()
    timing[key] = timing.get(key, 0.0) + now - t0
    return now


@dataclass
class _Hypothesis:
    """One tip candidate closed into its outline, with the grasp found on that outline."""

    cand: ccic_mod.Candidate
    closed: np.ndarray
    tip: np.ndarray
    width: float
    holes: list
    grasp: Any  # keypoints.GraspRefinement
    axis: np.ndarray  # thread axis at the tip, pointing out of it
    rings: Rings  # ``closed`` and ``holes``, with the arc length of ``closed``


def _hypothesis(contours, cand, grasp_click, params, scale) -> _Hypothesis:
    """Close the candidate's outline from its tip and refine the grasp on it (``NotFoundError``
    when the outline does not pass the grasp click's RoI)."""
    closed = ccic_mod.close_from_tip(contours[cand.contour], cand.tip_index)
    holes = ccic_mod.holes_of(contours, cand.contour, closed)
    rings = Rings([closed] + holes)
    tip, width, axis = ccic_mod.centreline_tip(closed, scale, params.ccic.tip_offset, params.ccic.fibre_ratio,
                                               rings.arc)
    try:
        grasp = refine_grasp(rings, grasp_click, width, params)
    except NotFoundError as exc:
        raise _MissedGrasp(str(exc), [(tip, width)]) from None
    return _Hypothesis(cand, closed, tip, width, holes, grasp, axis, rings)


class _MissedGrasp(NotFoundError):
    """No grasp for the grasp click on the outlines of the tip candidates (the outline misses the
    click's RoI or has no opposite edge there): ``pieces`` holds the (centreline tip, width) of
    each outline (``_rescue`` bridges from one of them)."""

    def __init__(self, message: str, pieces: list):
        super().__init__(message)
        self.pieces = pieces


def _far_apart(contour: np.ndarray, i: int, j: int, sep: float) -> bool:
    """Outline elements ``i`` and ``j`` of a closed contour are more than ``sep`` px of arc apart both ways."""
    s = arc_length(contour)
    total = closed_length(contour, s)
    a = abs(s[i] - s[j])
    return min(a, total - a) > sep


def _choose_hypothesis(hyps: list[_Hypothesis], tip_click, grasp_click, params) -> _Hypothesis:
    """Both clicks decide jointly which candidate is the tip (extends Eq. 7).

    0. A candidate whose grasp is no foot of the grasp click (``GraspRefinement.foot``: the
       click's only feet on that outline lie within the tip zone, i.e. the grasp click points at
       that very end) is dropped while others remain.
    1. The thread: the candidate of least Eq. 6 penalty plus ``p_2`` times the distance from the
       grasp click to the grasp found on that candidate's outline (a candidate whose outline
       misses the grasp click's RoI has no hypothesis at all).
    2. Its ends: when the same outline holds another candidate more than ``4 eta_2`` of outline
       away on both sides and as narrow as a thread end (``d_1`` at most two widths), the two
       are the thread's two ends (a long thread laid in a closed shape, with the grasp at its exit
       point near the cut tip, paper Sec. IV-D).
    3. Exit point (addition to the paper, from that protocol: the grasp is set at the exit point,
       where the thread leaves the tissue, and no grasp is planned within a cut tip's zone of
       ``2 eta_2`` of arc): an assignment whose grasp lies in that zone of the thread's other end
       but more than ``ccic.exit_widths`` of its widths short of it is dropped while another
       assignment has its grasp at its other end (within ``exit_widths``) - that end is the exit
       point, and the end the grasp falls just short of is the cut tip.
    4. Each click is 20-70 px off, so the tip click alone can be nearer the wrong end; of the
       remaining assignments the one with the smaller sum of click distances, |tip click - tip| +
       |grasp click - grasp|, wins. Eq. 6's ``n`` and ``d_1`` terms are left out here: for two
       ends of one thread they measure where the RoI cuts the outline, not which end was clicked.
    """
    cp = params.ccic
    if any(h.grasp.foot for h in hyps):  # a grasp click aimed at a candidate's own tip rules it out
        hyps = [h for h in hyps if h.grasp.foot]
    score = [h.cand.penalty + cp.p_2 * float(np.linalg.norm(grasp_click - h.grasp.point)) for h in hyps]
    best = hyps[int(np.argmin(score))]
    ring = best.closed
    s, total = best.rings.arc, best.rings.closed_length  # ``arc_length`` and ``closed_length`` of ``ring``
    sep = 4.0 * params.keypoints.eta_2
    n = len(ring)
    ends = [best]
    for h in hyps:
        if h is best or h.cand.contour != best.cand.contour:
            continue
        a = s[(h.cand.tip_index - best.cand.tip_index) % n]  # arc from best's tip to h's tip
        if min(a, total - a) > sep and h.cand.d1 <= 2.0 * best.width:  # a thread end: d_1 ~ one width
            ends.append(h)
    if len(ends) > 1:
        zone = 2.0 * params.keypoints.eta_2
        # distance from each assignment's grasp to the thread's other end, px and in that end's widths
        far = [min((float(np.linalg.norm(h.grasp.point - e.tip)), e.width) for e in ends if e is not h)
               for h in ends]
        at_exit = [d <= cp.exit_widths * w for d, w in far]
        short = [not a and d < zone for a, (d, _) in zip(at_exit, far)]
        if any(at_exit) and any(short):
            ends = [h for h, sh in zip(ends, short) if not sh]
    cost = [float(np.linalg.norm(tip_click - h.tip) + np.linalg.norm(grasp_click - h.grasp.point)) for h in ends]
    return ends[int(np.argmin(cost))]


def _left_pass(left, r, tip_click, grasp_click, params, timing: dict) -> LeftDetection:
    """One attempt of the left half with the given parameters (see ``detect_left``).

    Every valid CCIC candidate (at most ``_MAX_HYPOTHESES``, least penalty - Eq. 6 plus the
    contrast term ``ccic.with_contrast`` - first) is closed and gets its grasp;
    ``_choose_hypothesis`` picks one. Only a RoI without any valid candidate gives way to the
    larger retry RoI (texture at the clicks does not); candidates none of which reaches the grasp
    click's RoI raise ``NotFoundError``.
    """
    hyps, failure, band, roi, missed = [], None, None, None, []
    for roi_size in dict.fromkeys((params.ccic.roi_size, params.ccic.retry_roi_size)):
        t = time.perf_counter()
        try:
            band = binarize(left, params, tip_click, grasp_click, roi_size=roi_size, r=r)
        except TextureError:  # a larger RoI holds the same texture at the clicks (and dilutes its share)
            _tick(timing, "binarize_s", t)
            raise
        except NotFoundError as exc:  # nothing dark in this RoI: try the larger one
            failure = exc
            _tick(timing, "binarize_s", t)
            continue
        t = _tick(timing, "binarize_s", t)
        thin = three_layer_contour(band.mask, params.contour.max_iterations)
        contours = [band.to_original(c) for c in trace_contours(thin)]
        band, contours = bridge_gaps(band, contours, params)  # a glint or lint across the thread
        t = _tick(timing, "contour_s", t)
        roi = _roi_box(tip_click, roi_size)
        cands = [c for c in ccic_mod.roi_candidates(contours, roi, tip_click, params, band.scale) if c.valid]
        if params.ccic.p_4 > 0:  # the thread contrast near the tip click, as binarize measured it
            cands = ccic_mod.with_contrast(cands, contours, band.darkness, (band.x0, band.y0),
                                           band.threshold / params.binarize.threshold_frac, params)
        cands = sorted(cands, key=lambda c: c.penalty)[:_MAX_HYPOTHESES]
        failure = None if cands else NotFoundError("no thread tip in the RoI of the tip click")
        bound = np.inf  # best stage-1 score among hypotheses with a foot
        for cand in cands:
            # a candidate of penalty >= bound cannot win stage 1 of _choose_hypothesis; it is
            # needed only as the possible other end of an outline already holding a hypothesis
            if cand.penalty >= bound and not any(
                    h.cand.contour == cand.contour and _far_apart(contours[cand.contour], h.cand.tip_index,
                                                                  cand.tip_index, 4.0 * params.keypoints.eta_2)
                    for h in hyps):
                continue
            try:
                h = _hypothesis(contours, cand, grasp_click, params, band.scale)
            except NotFoundError as exc:
                failure = exc
                missed += exc.pieces if isinstance(exc, _MissedGrasp) else []
                continue
            hyps.append(h)
            if h.grasp.foot:
                bound = min(bound, cand.penalty + params.ccic.p_2 * float(np.linalg.norm(grasp_click - h.grasp.point)))
        t = _tick(timing, "ccic_s", t)
        if cands:  # the larger RoI is for a tip that left the first one (Fig. 9), not for a broken thread
            break
    if not hyps:
        if missed and failure is not None:
            raise _MissedGrasp(str(failure), missed)
        raise failure if failure is not None else NotFoundError("no thread tip in the RoI of the tip click")
    h = _choose_hypothesis(hyps, tip_click, grasp_click, params)
    no_foot = not h.grasp.foot
    try:
        kps = plan_keypoints(h.closed, h.holes, h.tip, grasp_click, h.width, params, darkness=band.darkness,
                             origin=(band.x0, band.y0), threshold=band.threshold, grasp=h.grasp, tip_axis=h.axis)
    finally:
        _tick(timing, "keypoints_s", t)
    x0, y0, x1, y1 = roi
    hh, w = left.shape[:2]
    roi_int = (max(int(round(x0)), 0), max(int(round(y0)), 0), min(int(round(x1)), w), min(int(round(y1)), hh))
    result = LeftDetection(tip=h.tip, grasp=kps.grasp, keypoints=kps.keypoints, keypoints_extra=kps.extra,
                           contour=h.closed, tip_index=0, roi=roi_int, thread_width=h.width,
                           tip_contour=h.closed[0].copy(), holes=h.holes, band=band,
                           self_crossing=len(kps.extra) > 0, grasp_edges=(h.grasp.i1, h.grasp.i2))
    if no_foot:
        raise _NoFootGrasp(result)
    return result


class _NoFootGrasp(NotFoundError):
    """A pass whose best hypothesis has no foot of the grasp click; ``result`` is kept as fallback."""

    def __init__(self, result: LeftDetection):
        super().__init__("the grasp click points at the end found as the tip")
        self.result = result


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
    centre = kp[i] + (at - s[i])[:, None] * tan - np.asarray(origin, float)
    xy = centre[:, None, :] + taus[None, :, None] * normal[:, None, :]
    prof = cv2.remap(darkness, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    centred = np.abs(taus[np.argmax(prof, axis=1)]) <= width
    sides = np.maximum(prof[:, taus <= -width].min(axis=1), prof[:, taus >= width].min(axis=1))
    return float(np.mean(centred & (prof.max(axis=1) - sides >= level)))


def _rescue(left, r, tip_click, grasp_click, params, timing: dict, missed: _MissedGrasp) -> LeftDetection:
    """Third pass, for a thread whose contrast faded over a long stretch (strong light): neither
    pass reached the grasp click from the tip, so the retry pass is repeated with the lower
    hysteresis ``binarize.rescue_hysteresis``, which can bridge the stretch - or join the thread to
    shadows and texture. Its result stands only when it is the thread the retry pass found,
    bridged along the thread:

    * its grasp is a foot of the grasp click and its outline does not end there short of the
      click (``_broken_at_grasp``);
    * its tip lies within one width of the tip of an outline of the retry pass that missed the
      grasp click (the same thread end, extended - not another piece that the lower threshold
      made the better candidate);
    * its key points follow each other without a jump: at most ``3 eta_2`` apart (Alg. 4 places
      them ``eta_2`` of outline apart, the stop criteria leave under ``2 eta_2`` to the grasp; a
      longer step skips where the outline was too wide for a thread);
    * at least ``binarize.rescue_min_ridge`` of its key point chain runs on a darkness ridge of
      that outline's width (``_ridge_share``), the ridge rising by the lowest contrast the
      rescue mask admits (``rescue_hysteresis`` times the retry floor) above both sides.

    Otherwise ``missed`` (the retry pass's failure) is raised: a failure is safer for the robot
    than a wrong grasp.
    """
    b = params.binarize
    retry = _retry_params(params)
    if b.rescue_hysteresis >= retry.binarize.hysteresis:
        raise missed
    rescue = retry.replace(binarize__hysteresis=b.rescue_hysteresis)
    try:
        res = _left_pass(left, r, tip_click, grasp_click, rescue, timing)
    except NotFoundError:  # also a grasp that is no foot of the click (_NoFootGrasp)
        raise missed from None
    if _broken_at_grasp(res, grasp_click):
        raise missed
    tip, width = min(missed.pieces, key=lambda pw: float(np.linalg.norm(res.tip - pw[0])))
    if float(np.linalg.norm(res.tip - tip)) > width:
        raise missed
    if np.linalg.norm(np.diff(res.keypoints, axis=0), axis=1).max() > 3.0 * params.keypoints.eta_2:
        raise missed
    band = res.band
    peak = band.threshold / b.threshold_frac
    level = b.rescue_hysteresis * max(b.min_contrast, retry.binarize.floor_frac * peak)
    if _ridge_share(res.keypoints, band.darkness, (band.x0, band.y0), width, level) < b.rescue_min_ridge:
        raise missed
    return res


def _can_retry(params) -> bool:
    """Whether a second binarisation pass (``binarize.retry_floor_frac``, ``retry_hysteresis``) is
    any lower than the first."""
    b = params.binarize
    return b.retry_floor_frac < b.floor_frac or b.retry_hysteresis < b.hysteresis


def _retry_params(params):
    """Parameters of the second binarisation pass."""
    b = params.binarize
    return params.replace(binarize__floor_frac=min(b.retry_floor_frac, b.floor_frac),
                          binarize__hysteresis=min(b.retry_hysteresis, b.hysteresis))


def detect_left(left: np.ndarray, tip_click, grasp_click, params, timing: dict | None = None) -> LeftDetection:
    """Left-image half: binarise -> three-layer contour -> CCIC -> centreline tip -> key points.

    ``tip_click``/``grasp_click`` must already be validated (u, v) arrays. Within a pass, a second
    RoI of side ``ccic.retry_roi_size`` is tried when the first holds no tip (sudden drop, Fig. 9).
    The whole pass is repeated once with the lower threshold floor ``binarize.retry_floor_frac``
    and the hysteresis ``binarize.retry_hysteresis`` when the thread's contrast may have faded
    (e.g. in over-exposed light) so that its mask broke: the thread found does not reach the grasp
    click, or its only grasp is no foot of the grasp click (the click points at the end found as
    the tip), or its outline ends at the grasp short of the grasp click (``_broken_at_grasp``).
    The first pass's result stands when the second finds nothing better (no result, no foot, or
    again an outline broken there). When neither pass has any result and the second's outlines
    miss the grasp click, a third pass with a lower hysteresis may bridge a long faded stretch
    (``_rescue``; it stands only when it verifiably follows the thread). Stage times are added
    to ``timing`` (``binarize_s``, ``contour_s``, ``ccic_s``, ``keypoints_s``).
    """
    timing = {} if timing is None else timing
    t = time.perf_counter()
    r = darkness_image(left, params)
    _tick(timing, "binarize_s", t)
    can_retry = _can_retry(params)
    fallback = None
    try:
        first = _left_pass(left, r, tip_click, grasp_click, params, timing)
        if not can_retry or not _broken_at_grasp(first, grasp_click):
            return first
        fallback = first
    except _NoFootGrasp as exc:
        fallback = exc.result
        if not can_retry:
            return fallback
    except NotFoundError:
        if not can_retry:
            raise
    try:
        second = _left_pass(left, r, tip_click, grasp_click, _retry_params(params), timing)
    except _NoFootGrasp as exc:
        return fallback if fallback is not None else exc.result
    except _MissedGrasp as exc:
        return fallback if fallback is not None else _rescue(left, r, tip_click, grasp_click, params, timing, exc)
    except NotFoundError:
        if fallback is None:
            raise
        return fallback
    return fallback if fallback is not None and _broken_at_grasp(second, grasp_click) else second


@functools.lru_cache(maxsize=16)
def _with_channel(params, channel: str):
    """``params`` with ``binarize.channel`` = ``channel`` (kept: a replace validates every parameter)."""
    return params.replace(binarize__channel=channel)


def detect(left, tip_click, grasp_click, params, right=None, calib=None, prior=None) -> DetectionResult:
    """Detect the thread: left half always, stereo stages when ``right`` and ``calib`` are given.

    ``prior`` (a previous ``DetectionResult``/``LeftDetection`` or ``{"tip": ..., "grasp": ...}``)
    replaces missing clicks: the previous tip is used as the tip click (paper Fig. 9) when none is given.
    With ``binarize.channel: auto`` a colour channel chosen by ``choose_channel`` that finds no
    thread gives way to max (the channel's statistic is taken at the tip click only, and compressed
    images add chroma artefacts to it).
    A detection that finds no thread is repeated once with the black level removed from each
    image whose grey range is compressed (``binarize.remove_black_level``: haze), when
    ``binarize.haze_percentile`` > 0 and one of them is, and when the thread's contrast at the tip
    click in grey levels is ``binarize.haze_min_snr`` times the noise there (``noise_contrast``);
    that repeat needs the thread's contrast near the tip click to reach ``binarize.haze_min_peak``
    instead of ``min_peak``.
    Raises ``InputError`` for bad input and ``NotFoundError`` when no thread is found.
    ``timing`` holds computation time per stage and ``total_s``.
    """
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
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    options = [params]
    if params.binarize.channel == "auto":  # one channel for both images, chosen at the tip click; max next
        options = [_with_channel(params, c) for c in dict.fromkeys((choose_channel(left, tip_click, params), "max"))]
    params = options[0]
    factor = scale_mod.working_scale(left, tip_click, params)
    if factor > 1:  # a thread too wide for the paper's pixel sizes: run on reduced copies
        full, size = (left.shape[1], left.shape[0]), scale_mod.reduced_size(left.shape, factor)
        s = scale_mod.pixel_factors(full, size)
        left = scale_mod.reduce_image(left, size)
        tip_click, grasp_click = scale_mod.to_scaled(tip_click, s), scale_mod.to_scaled(grasp_click, s)
        if right is not None:
            right, calib = scale_mod.reduce_image(right, size), scale_mod.reduced_calibration(calib, size)
    _tick(timing, "scale_s", t0)
    try:
        result = _detect_channels(left, right, calib, tip_click, grasp_click, options, timing)
    except NotFoundError:
        # haze lifts the grey levels and the thread's relative darkness drops under the thresholds:
        # once more on the hazy images with their black level removed (module binarize, "Threshold")
        t = time.perf_counter()
        clear = [None if im is None else remove_black_level(im, params) for im in (left, right)]
        if all(im is None for im in clear):
            raise
        left, right = (im if c is None else c for im, c in zip((left, right), clear))
        if noise_contrast(left, tip_click, params) < params.binarize.haze_min_snr:  # sensor noise, no thread
            raise
        _tick(timing, "binarize_s", t)
        # the removal lifts the contrast of textures too (stray clicks): a thread must stand out more
        strict = [o.replace(binarize__min_peak=o.binarize.haze_min_peak) for o in options]
        result = _detect_channels(left, right, calib, tip_click, grasp_click, strict, timing)
    if factor > 1:
        t = time.perf_counter()
        scale_mod.result_to_original(result, full, size, factor)
        if result.verdict is not None:  # the verdict's right projection, for the overlay
            result.verdict.uv_right = scale_mod.to_original(result.verdict.uv_right, s)
        _tick(timing, "scale_s", t)
    timing["total_s"] = time.perf_counter() - t0
    return result


def _detect_channels(left, right, calib, tip_click, grasp_click, options: list, timing: dict) -> DetectionResult:
    """``_detect_pair`` with the first parameter set of ``options`` (they differ in ``binarize.channel``)
    that finds the thread; the first one's ``NotFoundError`` when none does."""
    first = None
    for params in options:
        try:
            return _detect_pair(left, right, calib, tip_click, grasp_click, params, timing)
        except NotFoundError as exc:
            first = exc if first is None else first
    raise first


def _detect_pair(left, right, calib, tip_click, grasp_click, params, timing: dict) -> DetectionResult:
    """Left half, then the stereo half when ``right`` is given, on validated inputs."""
    result = DetectionResult(left=detect_left(left, tip_click, grasp_click, params, timing), timing=timing)
    if right is not None:
        detect_stereo(result, right, calib, params, timing, left.shape)
        t = time.perf_counter()
        result.verdict = verify(result, left, right, calib, params, grasp_click)
        _tick(timing, "verify_s", t)
    return result


def _geometry_at_tip(calib, params, geometry, left: LeftDetection, thread):
    """The virtual points V^C for matching: ``geometry`` when the right tip's depth lies within its
    working volume (``ipdic.vp_depth_min..max``), else a V^C around that depth (a rig of another
    size, or a thread beyond the volume: V^C's affine predictions extrapolated from other depths
    miss the thread). Its bounds are powers of ``ipdic.vp_refit_factor`` with the tip's depth
    at least a factor inside, so nearby depths share one cached V^C."""
    lo, hi = geometry.depth_range
    z = float(calib.triangulate(left.tip[None], np.asarray(thread.tip, float)[None])[0][0, 2])
    if not np.isfinite(z) or z <= 0.0 or lo <= z <= hi:
        return geometry
    f = params.ipdic.vp_refit_factor
    k = np.floor(np.log(z) / np.log(f))
    try:
        near = params.replace(ipdic__vp_depth_min=float(f ** (k - 1)), ipdic__vp_depth_max=float(f ** (k + 2)))
    except InputError:  # beyond the depths a working volume may have (T in the wrong unit)
        return geometry
    return ipdic.stereo_geometry(calib, near.ipdic, np.vstack([left.keypoints, left.keypoints_extra]))


def check_stereo_inputs(left_shape: tuple[int, ...] | None, right: np.ndarray, calib) -> None:
    """``InputError`` unless ``calib`` is a ``StereoCalibration`` for images of these sizes."""
    if not isinstance(calib, StereoCalibration):
        raise InputError(f"calib must be a StereoCalibration, got {type(calib).__name__}")
    for name, shape in (("left", left_shape), ("right", right.shape)):
        if shape is not None and (shape[1], shape[0]) != tuple(calib.right.size):
            w, h = calib.right.size
            raise InputError(f"{name} image is {shape[1]}x{shape[0]} but the calibration is for {w}x{h}")


def detect_stereo(result: DetectionResult, right: np.ndarray, calib, params, timing: dict,
                  left_shape: tuple[int, ...] | None = None) -> None:
    """Stereo half, filling ``result`` in place: right tip (III-B), key point matching (III-C,
    ``ipdic.matcher``), reconstruction. Stage times ``right_tip_s``, ``ipdic_s``, ``reconstruction_s``;
    ``setup_s`` is the one-off build of the virtual points for a new calibration, only around the key
    points if that gives the same match (``ipdic.stereo_geometry``; ~0 once the full set exists).

    Unmatched inner key points are left out of the reconstruction (NaN in ``keypoints_right``);
    an unmatched grasp raises ``NotFoundError``.
    """
    check_stereo_inputs(left_shape, right, calib)
    left = result.left
    t = time.perf_counter()
    # virtual points: built once per calibration (a new one: only around the key points)
    geometry = ipdic.stereo_geometry(calib, params.ipdic, np.vstack([left.keypoints, left.keypoints_extra]))
    t = _tick(timing, "setup_s", t)
    thread = ipdic.find_right_tip(right, left, calib, params, geometry)
    right_length = closed_length(thread.contour)
    if _can_retry(params) and right_length < params.ipdic.retry_outline_ratio * closed_length(left.contour):
        # the right mask broke (a highlight, a fade): search again with the left retry pass's threshold
        try:
            second = ipdic.find_right_tip(right, left, calib, _retry_params(params), geometry)
            if closed_length(second.contour) > right_length:
                thread, right_length = second, closed_length(second.contour)
        except NotFoundError:
            pass
    if right_length < params.ipdic.retry_outline_ratio * closed_length(left.contour):
        # still short: a gap (a glint) the windows' bands cut off; bands reaching the grasp's side
        try:
            third = ipdic.find_right_tip(right, left, calib, params, geometry, reach=True)
            if closed_length(third.contour) > right_length:
                thread = third
        except NotFoundError:
            pass
    geometry = _geometry_at_tip(calib, params, geometry, left, thread)
    t = _tick(timing, "right_tip_s", t)
    if params.ipdic.matcher == "baseline":
        rings = [thread.contour] + list(thread.holes)
        kr = baseline.match_baseline(calib, left.keypoints, rings, thread.tip, thread.width,
                                     params.ipdic.max_chord_widths)
        extra_r = np.full((len(left.keypoints_extra), 2), np.nan)
        if len(extra_r) and np.all(np.isfinite(kr[-1])):
            try:  # the second set continues from the grasp; its own end may stay unmatched
                extra_r = baseline.match_baseline(calib, np.vstack([left.grasp, left.keypoints_extra]), rings,
                                                  kr[-1], thread.width, params.ipdic.max_chord_widths)[1:]
            except NotFoundError:
                pass
    else:
        match = ipdic.match_ipdic(calib, left.keypoints, thread, params, geometry, left=left)
        kr = match.keypoints
        result.depth_filled = np.array(["+depth" in step for step in match.steps], bool)
        result.depth_interpolated = float(np.mean(result.depth_filled))
        extra_r = (ipdic.match_ipdic(calib, np.vstack([left.grasp, left.keypoints_extra]), thread, params,
                                     geometry, start_right=kr[-1]).keypoints[1:]
                   if len(left.keypoints_extra) and np.all(np.isfinite(kr[-1])) else np.zeros((0, 2)))
    t = _tick(timing, "ipdic_s", t)
    if not np.all(np.isfinite(kr[-1])):
        raise NotFoundError("the grasp point has no match in the right image")
    ok = np.all(np.isfinite(kr), axis=1)
    rec = reconstruct(calib, left.keypoints[ok], kr[ok], params.reconstruction)
    _tick(timing, "reconstruction_s", t)
    result.tip_right, result.grasp_right = kr[0].copy(), kr[-1].copy()
    result.keypoints_right, result.keypoints_extra_right = kr, extra_r
    ok_extra = np.all(np.isfinite(extra_r), axis=1)
    result.points_extra = calib.triangulate(left.keypoints_extra[ok_extra], extra_r[ok_extra])[0] \
        if ok_extra.any() else np.zeros((0, 3))
    result.points, result.length = rec.points, rec.length
    result.tip_pose, result.grasp_pose = rec.tip_pose, rec.grasp_pose
    result.reprojection_error = rec.reprojection_error
    result.right_thread, result.reconstruction = thread, rec
