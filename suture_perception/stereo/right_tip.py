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

"""The tip in the right image: search along the tip's epipolar line by contour correlation."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from ..left import ccic as ccic_mod
from ..left.ccic_tip import body_of, centreline_tip, fade_of
from ..geometry import polyline
from ..left.binarize import Band
from ..left.darkness import ImageDarkness
from ..geometry.camera import distort
from ..geometry.calibration import StereoCalibration
from ..left.contour import three_layer_contour, trace_contours
from ..errors import NotFoundError
from ..params import ThreadConfigs
from ..left.gaps import bridge_gaps, tip_across_gaps
from ..left.grasp import profile_centres
from .rig_geometry import StereoGeometry, stereo_geometry
from .affine import _foot_on_line
from .tip_windows import _inside, _search_crop, _window_band, _window_centres, epipolar_path


# ---------------------------------------------------------------------------------------
# III-B: the right-image tip


def contour_signature(closed: np.ndarray, arc: float, samples: int) -> np.ndarray:
    """Tip-anchored signature of a closed contour for Eq. 9: ``(2 * samples + 1, 2)``.

    ``closed`` starts at the tip. The contour is oriented counter-clockwise in image
    coordinates (positive shoelace area), then ``arc`` px (at most 45 % of its length) on each
    side of the tip are resampled at equal arc-length steps, from the backward side through the
    tip to the forward side.
    """
    pts = np.asarray(closed, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
        pts = np.roll(pts[::-1], 1, axis=0)  # reverse, keep the tip first
    ring = np.vstack([pts, pts[:1]])
    s = polyline.arc_length(ring)
    total = s[-1]
    a = min(float(arc), 0.45 * total)
    fwd = np.linspace(0.0, a, samples + 1)
    bwd = total - np.linspace(a, 0.0, samples + 1)[:-1]
    q = np.concatenate([bwd, fwd]) % total
    return np.column_stack([np.interp(q, s, ring[:, 0]), np.interp(q, s, ring[:, 1])])


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Eq. 9 for two equally long point sequences ``(E, 2)`` (vector-valued Pearson correlation)."""
    da = a - a.mean(axis=0)
    db = b - b.mean(axis=0)
    den = np.sqrt(np.sum(da * da) * np.sum(db * db))
    return float(np.sum(da * db) / den) if den > 0 else 0.0


@dataclass
class RightThread:
    """The matched right thread (original right pixels)."""

    tip: np.ndarray                 # (2,) centreline tip (on the epipolar curve with ``snap_tip``)
    tip_contour: np.ndarray         # (2,) the contour's sharpest point (Eq. 5)
    contour: np.ndarray             # (E, 2) closed outline from the tip
    holes: list                     # outlines inside it (loops)
    width: float                    # thread width (px)
    band: Band
    correlation: float              # Eq. 9 with the left contour
    epipolar: np.ndarray            # (M, 2) the tip's epipolar curve over the working depths
    windows: list = field(default_factory=list)   # centres of the evaluated sliding windows
    candidates: int = 0             # candidates compared by Eq. 9
    scores: list = field(default_factory=list)    # (centreline tip (2,), Eq. 9 correlation) of each candidate
    cache: dict = field(default_factory=dict, repr=False)  # match_ipdic's per-calibration outline data
    gaps: list = field(default_factory=list)      # (2, 2) apexes of the mask gaps bridged in its band


#: an outline whose bounding box comes this near a band's first or last pixel (px) reaches the band's edge: a
#: mask piece the band edge cuts has its outline on or next to the band's outermost pixels (a geometric
#: tolerance of pixel quantisation, a pixel and a half, not a property of the scene)
_BAND_EDGE_PX = 1.5


def _touches_border(extent: np.ndarray, box: tuple[int, int, int, int], shape: tuple[int, int],
                    image_edge: float) -> bool:
    """An outline whose bounding box ``extent`` (u_min, v_min, u_max, v_max: ``ccic.contour_boxes``) comes
    within ``_BAND_EDGE_PX`` of the first or last pixel of a band edge that is not an image edge (so it was cut
    off there). A band edge within ``image_edge`` (``ipdic.image_edge_px``) of the image's is the image's: a
    thread leaving the image is not cut off. ``box`` (x0, y0, x1, y1) has its last pixel at x1 - 1, y1 - 1."""
    x0, y0, x1, y1 = box
    h, w = shape
    u0, v0, u1, v1 = extent
    return bool((x0 > image_edge and u0 < x0 + _BAND_EDGE_PX) or (y0 > image_edge and v0 < y0 + _BAND_EDGE_PX)
                or (x1 < w - image_edge and u1 > x1 - 1 - _BAND_EDGE_PX)
                or (y1 < h - image_edge and v1 > y1 - 1 - _BAND_EDGE_PX))


def tip_on_line(calib: StereoCalibration, tip: np.ndarray, axis: np.ndarray, line: np.ndarray, band: Band,
                width: float, min_angle: float) -> np.ndarray:
    """``snap_tip``: the right tip moved onto the left tip's epipolar ``line`` (undistorted right pixels).

    The foot of the centreline end ``tip`` (axis ``axis`` out of it) on the line, unless that end lies
    more than half a width and a pixel off the line (the foot beside the thread) and the line crosses
    the right thread's centreline within three widths in from the end, at least ``min_angle`` (deg)
    from it: the right view shows the thread's end farther out than the left one (a cut end, a fibre,
    the segmentation), and the crossing is the match of the left tip. The centreline there: four
    points a width apart, each centred across the thread on the darkness profile (``profile_centres``)."""
    w = max(float(width), 1.0)
    tip_u = calib.right.undistort(tip[None])
    foot = _foot_on_line(tip_u, line[None])
    if abs(tip_u[0] @ line[:2] + line[2]) <= 0.5 * w + 1.0:
        return distort(calib.right, foot)[0]
    pts = tip - np.arange(4.0)[:, None] * w * axis
    normal = np.tile([-axis[1], axis[0]], (4, 1))
    pts = calib.right.undistort(profile_centres(pts, normal, band.darkness, np.array([band.x0, band.y0], float), w,
                                                band.threshold))
    side = pts @ line[:2] + line[2]
    change = np.flatnonzero(side[:-1] * side[1:] <= 0)
    if len(change) and side[change[0]] != side[change[0] + 1]:
        k = int(change[0])
        seg = pts[k + 1] - pts[k]
        if abs(seg @ line[:2]) >= np.sin(np.radians(min_angle)) * max(float(np.hypot(seg[0], seg[1])), 1e-9):
            foot = (pts[k] + side[k] / (side[k] - side[k + 1]) * seg)[None]
    return distort(calib.right, foot)[0]


class _PointSet:
    """Points seen so far, with a vectorised nearness test (texture: thousands of tip candidates)."""

    def __init__(self) -> None:
        self._pts = np.empty((64, 2))
        self._n = 0

    def near(self, p: np.ndarray, radius: float) -> bool:
        d = self._pts[:self._n] - p
        return bool(np.any(np.einsum("ij,ij->i", d, d) < radius * radius))

    def add(self, p: np.ndarray) -> None:
        if self._n == len(self._pts):
            self._pts = np.vstack([self._pts, np.empty_like(self._pts)])
        self._pts[self._n] = p
        self._n += 1


def find_right_tip(right: np.ndarray, left, calib: StereoCalibration, cfg: ThreadConfigs,
                   geometry: StereoGeometry | None = None, reach: bool = False) -> RightThread:
    """III-B: the right thread and its tip for a ``LeftDetection`` ``left`` (Eq. 8-9), with the sections
    ``cfg`` (``ThreadConfigs.of(params)``).

    ``reach``: every window's band also holds the pieces near the left grasp shifted by the window's
    disparity (a right thread broken by a gap, whose pieces beyond it the window's band cut off).

    The epipolar curve is walked over the depths of ``geometry.search_stages``, stage by stage:
    the next stage only when nothing in the last one matches (``_right_tip_along``).

    Raises ``NotFoundError`` (of the first search of the right image; that the curve misses the
    image only when no stage reaches it) when no candidate along the epipolar curve
    correlates with the left thread by at least ``ipdic.min_correlation`` in the working volume,
    ``ipdic.min_correlation_beyond`` in the later stages.
    """
    geometry = geometry or stereo_geometry(calib, cfg.ipdic)
    cfg = _fibres_as_left(left, cfg)
    source = ImageDarkness(right, cfg.binarize)
    outside, failure = None, None  # the curve outside the right image; the first search that failed
    # windows where the curve passes the left threshold's darkness first; a fainter crossing
    # (``ipdic.window_level_frac``) only when none of those matches (texture would take the windows)
    for frac in dict.fromkeys((1.0, min(1.0, cfg.ipdic.window_level_frac))):
        for stage, ranges in enumerate(geometry.search_stages()):
            paths = []
            for depths in ranges:
                try:
                    paths.append(epipolar_path(calib, left.tip, depths))
                except NotFoundError as exc:  # this stretch of the curve lies outside the right image
                    outside = outside or exc
            # beyond the working volume a match must be surer: it is where a thread is not expected
            least = cfg.ipdic.min_correlation if stage == 0 else cfg.ipdic.min_correlation_beyond
            try:
                if paths:
                    return _right_tip_along(paths, source, left, calib, cfg, least, frac, reach)
            except NotFoundError as exc:
                failure = failure or exc
    raise failure or outside


def _fibres_as_left(left, cfg: ThreadConfigs) -> ThreadConfigs:
    """``cfg`` for the right tip's outline: a fibre turning off the thread (``ccic.fibre_turn_deg``), or faint
    fibres running on from it (``ccic.fibre_fade_share``), are the same fibres in both views, so the right tip
    is taken off a turned fibre only when the left tip was taken off a fibre (its outline's apex more than 1.5
    widths from it, as ``keypoints._off_fibre``), and off faint fibres only when the left tip was taken off
    faint fibres (``LeftDetection.tip_faint``) - then whatever the faint protrusion's median darkness and once
    it sticks out a width (``ccic.fibre_fade_peak`` and ``fibre_fade_widths`` 1: the fibres' darkness relative
    to the thread's, and how far they stick out, differ between the views). Otherwise the tests are off there
    (a fibre seen in one view only, or a test firing on one view's noise, would put the two tips on different
    points of the thread)."""
    cc = cfg.ccic
    if cc.fibre_fade_share > 0.0:
        cc = replace(cc, fibre_fade_peak=1.0, fibre_fade_widths=1.0) if getattr(left, "tip_faint", False) \
            else replace(cc, fibre_fade_share=0.0)
    if cc.fibre_turn_deg > 0.0 and left.tip_contour is not None and \
            float(np.linalg.norm(np.asarray(left.tip_contour, float) - left.tip)) <= 1.5 * left.thread_width:
        cc = replace(cc, fibre_turn_deg=0.0)
    return replace(cfg, ccic=cc)


def _band_for(band_contours, source, crop, cfg: ThreadConfigs, c, bands_done):
    """One attempt's band for the window at ``c``: a band already traced (a tuple), else the window's
    own band grown from ``c`` (None: within ``crop``) or towards a point, traced, its gaps bridged and
    added to ``bands_done``; None where no band grows."""
    ip = cfg.ipdic
    if band_contours is None or isinstance(band_contours, np.ndarray):
        towards = band_contours
        band = _window_band(source, crop if towards is None else source, cfg, c,
                            int(ip.search_window_px), towards)
        if band is None:
            return None
        thin = three_layer_contour(band.mask, cfg.contour.max_iterations)
        gaps: list = []
        band, traced = bridge_gaps(
            band, [band.to_original(q) for q in trace_contours(thin, cfg.contour.min_outline)], cfg.keypoints,
            cfg.ccic, cfg.contour, gaps)
        band_contours = (band, traced, ccic_mod.contour_boxes(traced), gaps)
        bands_done.append(band_contours)
    return band_contours


@dataclass
class _Scorer:
    """The running search of ``_right_tip_along``: the best match of Eq. 9 so far, every score, tips seen."""

    cfg: ThreadConfigs
    calib: StereoCalibration
    line: np.ndarray
    left_arc: float
    sig_left: object
    path: np.ndarray
    shape: tuple
    best: tuple | None = None
    seen_tips: _PointSet = field(default_factory=_PointSet)
    scores: list = field(default_factory=list)

    def window(self, band_contours, roi, c) -> bool:
        """Score the valid candidates of one band in the window ``roi`` around ``c``; whether one was cut
        off by the band's border."""
        cfg, calib, line = self.cfg, self.calib, self.line
        ip = cfg.ipdic
        band, contours, boxes, gaps = band_contours
        cut_off = False
        for cand in ccic_mod.roi_candidates(contours, roi, c, cfg.ccic, band.scale, boxes):
            if not cand.valid:
                continue
            if _touches_border(boxes[cand.contour], band.box, self.shape, ip.image_edge_px):
                cut_off = True
                continue
            tip_c = contours[cand.contour][cand.tip_index]
            if self.seen_tips.near(tip_c, 2.0):
                continue
            self.seen_tips.add(tip_c)
            closed = ccic_mod.close_from_tip(contours[cand.contour], cand.tip_index)
            tip, width, axis = centreline_tip(closed, band.scale, cfg.ccic.tip_offset, cfg.ccic.fibre_ratio,
                                              body=body_of(cfg.ccic), fade=fade_of(cfg.ccic, band))
            tip = tip_across_gaps(tip, closed, width, contours, boxes, cand.contour, band.scale, cfg.keypoints,
                                  cfg.ccic)
            tip_u = calib.right.undistort(tip.reshape(1, 2))[0]
            if abs(tip_u @ line[:2] + line[2]) > ip.tip_epipolar_px:
                continue
            # Eq. 9 over the same arc on both sides: a right outline shorter than the left one
            # (its mask broke further along) is compared over the arc it has, down to
            # corr_min_arc_share of the left's (a short blob does not match over a few px)
            arc = max(min(self.left_arc, 0.45 * polyline.closed_length(closed)),
                      ip.corr_min_arc_share * self.left_arc)
            cor = pearson(contour_signature(closed, arc, ip.corr_samples), self.sig_left(arc))
            self.scores.append((tip.copy(), cor))
            if self.best is None or cor > self.best[0]:
                holes = ccic_mod.holes_of(contours, cand.contour, closed)
                if ip.snap_tip:
                    tip = tip_on_line(calib, tip, axis, line, band, width, ip.tip_crossing_angle)
                self.best = (cor, RightThread(tip, closed[0].copy(), closed, holes, width, band, cor, self.path,
                                              gaps=gaps))
        return cut_off


def _right_tip_along(paths: list[np.ndarray], source: ImageDarkness, left, calib: StereoCalibration, cfg: ThreadConfigs,
                     min_correlation: float, level_frac: float = 1.0, reach: bool = False) -> RightThread:
    """``find_right_tip`` along the stretches ``paths`` of the epipolar curve (original right pixels),
    the best candidate of Eq. 9 at least ``min_correlation``; windows where the curve passes
    ``level_frac`` times the left threshold's darkness.

    The sliding windows are taken in order along the curve, at most ``ipdic.max_windows`` of them
    (a thread gives one to six; texture crossing the curve gives dozens, each costing a pass over
    the image); a window inside a band already traced reuses it.
    """
    ip = cfg.ipdic
    level = (level_frac * float(left.band.threshold) if left.band is not None
             else float(cfg.binarize.min_contrast))
    # at most max_windows: more means texture along the curve, and each window costs a pass
    centres = np.vstack([_window_centres(p, source, level, ip.tip_epipolar_px, ip.search_step_px)
                         for p in paths])[:ip.max_windows]
    if not len(centres):
        raise NotFoundError("nothing dark crosses the tip's epipolar line in the right image")
    path = np.vstack(paths)
    left_arc = min(float(ip.corr_arc_px), 0.45 * polyline.closed_length(left.contour))
    sig_left = lru_cache(maxsize=None)(lambda a: contour_signature(left.contour, a, ip.corr_samples))
    half = ip.search_window_px / 2.0
    bands_done: list[tuple[Band, list[np.ndarray], np.ndarray, list]] = []
    shape = source.shape
    scorer = _Scorer(cfg, calib, calib.epipolar_line(left.tip), left_arc, sig_left, path, shape)
    box = _search_crop(centres, left, int(ip.search_window_px), shape)
    crop = source if box == (0, 0, shape[1], shape[0]) else source.view(box)
    for c in centres:
        roi = (c[0] - half, c[1] - half, c[0] + half, c[1] + half)
        # a window inside an already traced band reuses it, unless a candidate there is cut off
        # by that band's border (dark structure not connected to the band's seed)
        # (a last attempt: the band reaching the left grasp shifted by this window's disparity, for a
        # candidate bridged across a gap to a piece the window's band cut off)
        reuse = [bc for bc in bands_done if _inside(bc[0].box, roi)]
        shifted = left.grasp + (c - left.tip)
        for attempt in ((reuse[:1], [shifted]) if reach else (reuse[:1], [None], [shifted])):
            if not attempt:
                continue
            band_contours = _band_for(attempt[0], source, crop, cfg, c, bands_done)
            if band_contours is None:
                break
            if not scorer.window(band_contours, roi, c):
                break
    best, scores = scorer.best, scorer.scores
    if best is None or best[0] < min_correlation:
        got = "no candidate" if best is None else f"best correlation {best[0]:.2f}"
        raise NotFoundError(f"no right-image thread matches the left one along the epipolar line ({got})")
    thread = best[1]
    thread.windows = [tuple(c) for c in centres]
    thread.candidates = len(scores)
    thread.scores = scores
    return thread
