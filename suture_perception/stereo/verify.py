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
  A thread running along the epipolar lines at the grasp leaves its depth to the interpolation, which
  a lifted stretch defeats.
* ``grasp_patch``: a patch of the left darkness ``r`` around the grasp (``verify.patch_widths``
  widths each side; ``r`` is the thread, not the tissue under it at another depth) is correlated with
  the right ``r`` along the grasp's epipolar curve, at least ``verify.patch_search_px`` of disparity
  either side of its depth and out to both fail levels. Every disparity scoring within
  ``verify.patch_noise`` of the best matches as well within the image noise: the value is the
  disparity change from the grasp's to the nearest of them, in thread widths (0 inside that set,
  however the discrete peak moved within it; the peak is as broad as the thread is wide). A match
  elsewhere on the thread moves it away.
* ``grasp_patch_span``: how well that set fixes the depth: the largest depth change from the grasp
  to one of its disparities, in grasp tolerances (as ``grasp_resolution``; a lower bound where the
  set reaches the end of the search). A thread running along the epipolar line at the grasp matches
  about equally far along it: an honest "the images cannot fix this grasp's depth".
* ``grasp_resolution``: the grasp's depth error from the rig alone, ``Z^2 / (f B)`` times
  ``reconstruction.disparity_noise_px``, in grasp tolerances (the larger of ``verify.grasp_tolerance_m``
  and ``verify.grasp_tolerance_share`` of the tip-to-grasp length): where a pixel of disparity spans
  more depth than the grasp may miss by, image evidence that agrees to a pixel proves nothing.
* ``grasp_click``: the left grasp should be the click's foot on the thread: its distance from the grasp
  click less the distance from the click to the left outline and half a width, in widths (a grasp
  that went on along the thread, or to another piece, is farther from the click than the thread is).
* ``click_distance``: the operator's clicks designate the thread: the tip click's distance from the left
  tip and the grasp click's from the left grasp (pixels of the image the detection ran on), the larger,
  in ``verify.click_error_px`` (the largest error of a manual click). CCIC takes the best candidate in a
  RoI wider than that, so a click on no thread finds the nearest dark curve (a vessel, a piece of the
  thread far off); a found point farther from its click than any click error is not what was clicked.
  Without the operator's tip click (tracking: the clicks are predictions) it passes.
* ``bend``: the sharpest turn of the 3D curve (degrees over ``verify.bend_arc_mm`` of arc), a wrong
  depth between well-matched neighbours makes a kink no thread makes.

Each value maps to a score in [0, 1], linear between its ``*_fail`` level (0) and its ``*_pass`` level
(1; both equal: the check is off); ``confidence`` is the least score, and a check fails when its score
is below ``verify.min_confidence``. The default levels come from ``benchmarks/bench_verify.py``
(docs/verification.md). Pure core: numpy + OpenCV.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..left.darkness import ImageDarkness, gray_channel
from ..errors import NotFoundError

# check name -> (value key of the verify section's pass/fail levels, one-line meaning)
CHECKS = {
    "right_on_thread": "share of the 3D curve projected into the right image that lies on the right thread",
    "right_distance": "mean distance of that projection to the right thread (widths)",
    "left_on_thread": "share of the 3D curve projected into the left image that lies on the left thread",
    "grasp_end": "the right grasp is not at a broken end of the right thread (1) or is (0)",
    "depth_interpolated": "share of the key points whose depth was interpolated",
    "tip_correlation": "Eq. 9 correlation of the right tip",
    "bend": "sharpest turn of the 3D curve (deg over verify.bend_arc_mm)",
    "grasp_depth": "disparity uncertainty of the grasp from the angle between thread and epipolar line (px)",
    "grasp_patch": "disparity change to the nearest disparity where the left grasp's darkness patch matches the "
                   "right image as well as the best within verify.patch_noise (widths)",
    "grasp_patch_span": "largest depth change to such a disparity, in grasp tolerances",
    "grasp_click": "how much farther the grasp is from the grasp click than the left thread's outline (widths)",
    "gap_measured": "every gap bridged in the right thread lies between key points of measured depth (1) or not (0)",
    "grasp_resolution": "depth error of the grasp from the rig's disparity noise, in grasp tolerances",
    "click_distance": "larger distance of the tip click from the left tip and of the grasp click from the left grasp, "
                      "in verify.click_error_px",
}


@dataclass(frozen=True)
class VerifyConfig:
    """The ``verify`` parameter section, typed. ``levels``: check -> (fail level, pass level)."""

    min_confidence: float
    mask_level: float
    tolerance_px: float
    end_widths: float
    bend_arc_mm: float
    patch_widths: float
    patch_search_px: float
    gap_epipolar_deg: float
    gap_max_slope: float
    grasp_tolerance_m: float
    grasp_tolerance_share: float
    click_error_px: float
    levels: dict
    patch_noise: float = 0.02

    @classmethod
    def from_params(cls, params) -> "VerifyConfig":
        return _config(params)


@functools.lru_cache(maxsize=16)
def _config(params) -> VerifyConfig:
    """``VerifyConfig`` of a (frozen) parameter tree, built once per tree."""
    v = params.verify
    levels = {name: (float(v[f"{name}_fail"]), float(v[f"{name}_pass"])) for name in CHECKS}
    return VerifyConfig(float(v.min_confidence), float(v.mask_level), float(v.tolerance_px), float(v.end_widths),
                        float(v.bend_arc_mm), float(v.patch_widths), float(v.patch_search_px),
                        float(v.gap_epipolar_deg), float(v.gap_max_slope), float(v.grasp_tolerance_m),
                        float(v.grasp_tolerance_share), float(v.click_error_px), levels,
                        float(v.patch_noise))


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


def densify(points: np.ndarray, uv: np.ndarray, step_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The 3D polyline ``points`` and its image ``uv`` resampled so that image steps are <= ``step_px``."""
    seg = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step_px)) + 1, 2)
    at = np.linspace(0.0, s[-1], n)
    i = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1)
    f = ((at - s[i]) / np.maximum(seg[i], 1e-12))[:, None]
    return points[i] + f * (points[i + 1] - points[i]), uv[i] + f * (uv[i + 1] - uv[i])


def darkness(image: np.ndarray, params, box: tuple[int, int, int, int], band=None) -> np.ndarray:
    """The relative darkness ``r`` of ``box`` (x0, y0, x1, y1) of ``image``: sliced from the darkness a
    ``binarize.Band`` already holds when the box lies inside it (the same values), else computed."""
    if band is not None:
        bx0, by0, bx1, by1 = band.box
        x0, y0, x1, y1 = box
        if bx0 <= x0 and by0 <= y0 and x1 <= bx1 and y1 <= by1:
            return band.darkness[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
    return ImageDarkness(image, params).ratio(box)


class ThreadMask:
    """Independent thread mask of one image, ``r > level`` over a box around some image points
    ``uv`` plus ``margin``. When ``band`` (a ``binarize.Band``) holds the points, the box is cut to
    it and its darkness serves (the band holds every dark piece connected to the thread there plus
    a margin: outside it no thread goes on)."""

    def __init__(self, image: np.ndarray, params, uv: np.ndarray, level: float, margin: float, band=None):
        h, w = image.shape[:2]
        lo = np.floor(np.nanmin(uv, axis=0) - margin).astype(int)
        hi = np.ceil(np.nanmax(uv, axis=0) + margin).astype(int) + 1
        if band is not None:
            bx0, by0, bx1, by1 = band.box
            if bx0 <= uv[:, 0].min() - 2 and by0 <= uv[:, 1].min() - 2 and uv[:, 0].max() + 3 <= bx1 \
                    and uv[:, 1].max() + 3 <= by1:
                lo, hi = np.maximum(lo, (bx0, by0)), np.minimum(hi, (bx1, by1))
        self.x0, self.y0 = int(np.clip(lo[0], 0, w - 1)), int(np.clip(lo[1], 0, h - 1))
        x1, y1 = int(np.clip(hi[0], self.x0 + 1, w)), int(np.clip(hi[1], self.y0 + 1, h))
        self.r = darkness(image, params, (self.x0, self.y0, x1, y1), band)  # float32
        self.level = level
        self._image, self._box, self._params = image, (self.x0, self.y0, x1, y1), params

    def highlight(self, uv: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
        """Which points of ``uv`` are lighter, in the channel where the thread is dark, than the image
        ``offset`` px to both sides along their ``normal`` by the mask's level (a share): a glint,
        where the thread cannot be seen, not tissue beside it."""
        x0, y0, x1, y1 = self._box
        b = self._params.binarize
        grey = gray_channel(self._image[y0:y1, x0:x1], b.channel, b.polarity).astype(np.float32)
        at = np.stack([uv, uv + offset * normal, uv - offset * normal]) - (x0, y0)
        v = cv2.remap(grey, at[..., 0].astype(np.float32), at[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)
        return v[0] >= (1.0 + self.level) * np.maximum(v[1], v[2])

    def distance(self, uv: np.ndarray, normal: np.ndarray, reach: float) -> np.ndarray:
        """Distance (px) from each point of ``uv`` along its unit ``normal`` to the mask, searched
        out to ``reach`` px on both sides (pixel steps); inf where none is that near."""
        t = np.arange(-np.ceil(reach), np.ceil(reach) + 1.0)
        xy = uv[:, None, :] + t[None, :, None] * normal[:, None, :] - (self.x0, self.y0)
        vals = cv2.remap(self.r, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return np.where(vals > self.level, np.abs(t)[None, :], np.inf).min(axis=1)


def normals(uv: np.ndarray) -> np.ndarray:
    """Unit normals of a polyline (N, 2), N >= 2."""
    d = np.gradient(uv, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return np.column_stack([-d[:, 1], d[:, 0]])


def _end_direction(uv: np.ndarray, back_px: float) -> np.ndarray:
    """Unit direction of the polyline ``uv`` at its last point, over its last ``back_px`` of arc."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    k = int(np.searchsorted(s, s[-1] - back_px))
    d = uv[-1] - uv[min(k, len(uv) - 2)]
    return d / max(float(np.linalg.norm(d)), 1e-9)


def goes_on(mask: ThreadMask, uv: np.ndarray, width: float, tol: float, end_widths: float) -> bool:
    """The thread of ``mask`` goes on beyond the end of ``uv``: a point on the mask (within ``tol``)
    between one width plus ``tol`` and ``end_widths`` widths past the end, along the end direction."""
    d = _end_direction(uv, 2.0 * width)
    start = width + tol
    t = np.linspace(start, max(end_widths * width, start), 8)
    probe = uv[-1] + t[:, None] * d
    normal = np.tile([-d[1], d[0]], (len(probe), 1))
    return bool(np.any(mask.distance(probe, normal, tol) <= tol))


def _along_epipolar(calib, gap: np.ndarray, max_deg: float) -> bool:
    """The right-image gap ``gap`` ((2, 2) original pixels) runs within ``max_deg`` of the epipolar line
    through it (the line to ``calib.epipole_right``)."""
    ends = calib.right.undistort(np.asarray(gap, float).reshape(2, 2))
    epipole = calib.epipole_right
    mid = ends.mean(axis=0)
    line = epipole[:2] - mid * epipole[2]
    d = ends[1] - ends[0]
    cos = abs(float(d @ line)) / max(float(np.linalg.norm(d) * np.linalg.norm(line)), 1e-12)
    return cos >= np.cos(np.radians(max_deg))


def _run_slope(calib, keypoints_left: np.ndarray, kr: np.ndarray, filled: np.ndarray, i: int) -> float:
    """Depth change per lateral distance between the measured key points that bound the run of
    interpolated key points at or next to index ``i`` (0 when the run reaches an end of the thread)."""
    lo, hi = i, i
    while lo > 0 and filled[lo]:
        lo -= 1
    while hi < len(filled) - 1 and filled[hi]:
        hi += 1
    if filled[lo] or filled[hi] or lo == hi:
        return 0.0
    X = calib.triangulate(np.asarray(keypoints_left, float)[[lo, hi]], kr[[lo, hi]])[0]
    lateral = float(np.linalg.norm(X[1, :2] - X[0, :2]))
    return abs(float(X[1, 2] - X[0, 2])) / max(lateral, 1e-12)


def gaps_measured(gaps: list, keypoints_left: np.ndarray, keypoints_right: np.ndarray,
                  filled: np.ndarray | None, calib, max_deg: float, max_slope: float) -> bool:
    """No gap bridged in the right thread (glint, lint) along the epipolar lines (within ``max_deg``)
    lies in a run of key points with interpolated depth whose measured ends differ in depth by more
    than ``max_slope`` times their lateral distance: across such a gap the right image says nothing
    about the depth, and a steep rise there is more likely pieces of another stretch, shifted along
    the epipolar line, than a thread standing up where no camera sees it."""
    gaps = [g for g in gaps if _along_epipolar(calib, g, max_deg)]
    if not gaps or filled is None or not filled.any():
        return True
    kr = np.asarray(keypoints_right, float)
    good = np.all(np.isfinite(kr), axis=1)
    if good.sum() < 2:
        return True
    idx, pts = np.flatnonzero(good), kr[good]
    a, b = pts[:-1], pts[1:]
    ab = b - a
    for gap in gaps:
        mid = np.asarray(gap, float).reshape(2, 2).mean(axis=0)
        t = np.clip(np.einsum("ij,ij->i", mid - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        seg = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - mid, axis=1)))
        for i in (idx[seg], idx[seg + 1]):
            if filled[i] and _run_slope(calib, keypoints_left, kr, filled & good, i) > max_slope:
                return False
    return True


def max_bend_deg(points: np.ndarray, arc_m: float) -> float:
    """Sharpest turn of a 3D polyline of about equally spaced samples (the published curve): the
    largest angle between the chords over ``arc_m`` of arc before and after a sample (degrees); 0 for
    a curve shorter than two such arcs."""
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    k = max(int(round(arc_m / max(float(step.mean()), 1e-12))), 1)
    if len(points) <= 2 * k:
        return 0.0
    a, b = points[k:-k] - points[:-2 * k], points[2 * k:] - points[k:-k]
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-30)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max())


def grasp_depth_px(calib, keypoints_left: np.ndarray, params) -> float:
    """Disparity error (px along the epipolar line) at the grasp, the last of ``keypoints_left``, for
    a right point error of ``reconstruction.disparity_noise_px`` across the thread (module docstring).
    In disparity pixels, so that the check means the same on any rig and in any unit of length."""
    from .depth_fill import crossing_angles

    angle = crossing_angles(calib, calib.left.undistort(np.asarray(keypoints_left, float)[-2:]))[-1]
    return float(params.reconstruction.disparity_noise_px / max(np.sin(angle), 1e-3))


def grasp_resolution(calib, depth: float, length: float, params, cfg: "VerifyConfig") -> float:
    """The grasp's depth error from the rig alone, ``Z^2 / (f B)`` times ``reconstruction.disparity_noise_px``,
    in grasp tolerances (the larger of ``verify.grasp_tolerance_m`` and ``verify.grasp_tolerance_share``
    of the tip-to-grasp ``length``): a rig whose pixel of disparity spans more depth than the grasp may
    miss by cannot stand behind any grasp, however well the images agree with it."""
    fb = max(float(calib.right.K[0, 0] * calib.baseline), 1e-12)
    sigma = depth ** 2 / fb * params.reconstruction.disparity_noise_px
    return float(sigma / grasp_tolerance(length, cfg))


def grasp_tolerance(length: float, cfg: "VerifyConfig") -> float:
    """The grasp error a controller tolerates: the larger of ``verify.grasp_tolerance_m`` and
    ``verify.grasp_tolerance_share`` of the tip-to-grasp ``length``."""
    return max(cfg.grasp_tolerance_m, cfg.grasp_tolerance_share * length, 1e-12)


def click_distance(left, tip_click, grasp_click, click_error_px: float) -> float:
    """max(|tip click - left tip|, |grasp click - left grasp|) / ``click_error_px`` (module docstring);
    0 without a tip click."""
    if tip_click is None or grasp_click is None:
        return 0.0
    far = max(float(np.linalg.norm(np.subtract(tip_click, left.tip))),
              float(np.linalg.norm(np.subtract(grasp_click, left.grasp))))
    return far / max(click_error_px, 1e-9)


def grasp_click_excess(left_image, left, grasp_click, level: float, params) -> float:
    """(|click - grasp| - distance from the click to the left thread - width / 2) / width (module
    docstring); the thread: the left darkness above ``level`` within |click - grasp| of the click,
    without pieces smaller than ``binarize.min_blob_area`` (noise)."""
    click = np.asarray(grasp_click, float)
    reach = float(np.linalg.norm(click - left.grasp))
    w = max(float(left.thread_width), 1e-6)
    h, wd = left_image.shape[:2]
    x0, y0 = int(max(np.floor(click[0] - reach), 0)), int(max(np.floor(click[1] - reach), 0))
    x1, y1 = int(min(np.ceil(click[0] + reach) + 1, wd)), int(min(np.ceil(click[1] + reach) + 1, h))
    mask = (darkness(left_image, params, (x0, y0, x1, y1), left.band) > level).view(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < params.binarize.min_blob_area  # specks of noise, as binarize drops
    small[0] = True
    ys, xs = np.nonzero(~small[labels])
    near = float(np.min(np.hypot(xs + x0 - click[0], ys + y0 - click[1]))) if len(xs) else reach
    return (reach - min(near + 0.5 * w, reach)) / w


def grasp_patch_interval(left_image, right_image, calib, grasp_left: np.ndarray, depth: float, width: float,
                         tolerance: float, params, cfg: "VerifyConfig", bands=(None, None)) -> tuple[float, float]:
    """The disparities where the left darkness patch around ``grasp_left`` matches the right image along
    its epipolar curve as well as at the best one within ``verify.patch_noise`` (module docstring):
    (disparity from ``depth``'s to the nearest of them, in thread widths ``width``; largest depth change
    from ``depth`` to one of them, in grasp ``tolerance``); inf when the patch or the curve leaves an image."""
    fb = float(calib.right.K[0, 0] * calib.baseline)
    d0 = fb / depth
    far = cfg.levels["grasp_patch_span"][0] * tolerance  # out to the fail levels' disparity and depth
    reach = max(cfg.patch_search_px, cfg.levels["grasp_patch"][0] * width, d0 - fb / (depth + far),
                fb / max(depth - far, 1e-3 * depth) - d0)
    reach = min(reach, 4.0 * cfg.patch_search_px + 2.0 * width, 0.9 * d0)
    shift = np.linspace(-reach, reach, 2 * int(round(10 * reach)) + 1)  # 0.1 px apart
    score = patch_scores(left_image, right_image, calib, grasp_left, fb / (d0 + shift), width, params, cfg, bands)
    if score is None:
        return float("inf"), float("inf")
    near = shift[score >= score.max() - cfg.patch_noise]
    return (float(np.min(np.abs(near))) / width,
            float(np.max(np.abs(fb / (d0 + near) - depth))) / max(tolerance, 1e-12))


def patch_scores(left_image, right_image, calib, grasp_left: np.ndarray, z: np.ndarray, width: float,
                 params, cfg: "VerifyConfig", bands=(None, None)) -> np.ndarray | None:
    """Normalised cross-correlation of the left darkness patch around ``grasp_left`` with the right
    darkness at the grasp's epipolar curve at depths ``z`` (``verify.patch_widths`` widths each side);
    None when the patch or the curve leaves an image."""
    half = int(np.ceil(max(cfg.patch_widths * width, 8.0)))
    h, w = left_image.shape[:2]
    gx, gy = int(round(grasp_left[0])), int(round(grasp_left[1]))
    if not (half <= gx < w - half and half <= gy < h - half):
        return None
    tpl = darkness(left_image, params, (gx - half, gy - half, gx + half + 1, gy + half + 1), bands[0])
    path = calib.epipolar_curve(np.array([gx, gy], float), z)  # the patch centre's curve
    if not np.all(np.isfinite(path)):
        return None
    lo = np.floor(path.min(axis=0)).astype(int) - half
    hi = np.ceil(path.max(axis=0)).astype(int) + half + 2
    if lo.min() < 0 or hi[0] > right_image.shape[1] or hi[1] > right_image.shape[0]:
        return None
    r = darkness(right_image, params, (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])), bands[1])
    # normalised cross-correlation at the pixels next to the curve only, bilinear in between
    at = path - lo - half  # top-left corner of each patch in ``r`` (subpixel)
    base = np.floor(at).astype(int)
    cols = r.shape[1] - tpl.shape[1] + 1  # window corners per row: a corner is one integer key
    keys = np.unique(np.concatenate([(base[:, 1] + dy) * cols + base[:, 0] + dx for dx, dy in
                                     ((0, 0), (1, 0), (0, 1), (1, 1))]))
    corners = np.column_stack([keys % cols, keys // cols])
    windows = np.lib.stride_tricks.sliding_window_view(r, tpl.shape)[corners[:, 1], corners[:, 0]]
    a = windows.reshape(len(corners), -1)
    a = a - a.mean(axis=1, keepdims=True)
    t = (tpl - tpl.mean()).ravel()
    ncc = np.full((corners[:, 1].max() + 1, corners[:, 0].max() + 1), -1.0, np.float32)
    ncc[corners[:, 1], corners[:, 0]] = a @ t / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(t), 1e-12)
    f = at - base
    x, y = base[:, 0], base[:, 1]
    return ((1 - f[:, 0]) * (1 - f[:, 1]) * ncc[y, x] + f[:, 0] * (1 - f[:, 1]) * ncc[y, x + 1]
            + (1 - f[:, 0]) * f[:, 1] * ncc[y + 1, x] + f[:, 0] * f[:, 1] * ncc[y + 1, x + 1])


def bridged(unseen: np.ndarray, uv: np.ndarray, max_px: float) -> np.ndarray:
    """The samples of ``uv`` in runs of ``unseen`` ones (no thread at all within reach, or a glint)
    that span at most ``max_px``: a glint or a cut breaking the thread that the detection bridged,
    not a curve beside the thread (which finds the thread farther off, on tissue)."""
    out = np.zeros(len(unseen), bool)
    none = np.asarray(unseen, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], none.view(np.int8), [0]])))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    for a, b in zip(edges[::2], edges[1::2]):
        if s[b - 1] - s[a] <= max_px:
            out[a:b] = True
    return out


def _image_evidence(image, params, cfg: VerifyConfig, uv: np.ndarray, width: float, level: float, band,
                    bridge_widths: float | None = None):
    """(share on the thread, on-thread flags, distances in widths, mask, tolerance) of the image points
    ``uv`` against an independent thread mask of ``image``; the share leaves out short runs where the
    thread is unseen (``bridged``: up to ``bridge_widths`` widths, default ``verify.end_widths``)."""
    tol = 0.5 * width + cfg.tolerance_px
    margin = (cfg.end_widths + 2.0) * width + tol + 2.0
    mask = ThreadMask(image, params, uv, level, margin, band)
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


def verify(result, left_image: np.ndarray, right_image: np.ndarray, calib, params,
           grasp_click=None, tip_click=None, bridge_widths: float | None = None) -> Verdict | None:
    """The ``Verdict`` of a stereo ``DetectionResult`` (module docstring), ``None`` without a 3D curve.
    Images, calibration and the clicks are those the result was found with (pixels of ``result``);
    without the grasp click ``grasp_click`` passes, without the operator's tip click ``click_distance``.
    ``bridge_widths``: unseen runs the on-thread shares leave out, in widths (default ``verify.end_widths``;
    tracking passes more where the previous frame's curve vouches for a stretch an instrument hides,
    ``ros.operator.detect_job``)."""
    if result.points is None or result.right_thread is None or len(result.points) < 2:
        return None
    cfg = VerifyConfig.from_params(params)
    left, thread = result.left, result.right_thread
    peak = float(left.band.threshold) / params.binarize.threshold_frac if left.band is not None else 1.0
    level = max(params.binarize.min_contrast, cfg.mask_level * peak)
    points = np.asarray(result.points, float)
    patch = grasp_patch_interval(left_image, right_image, calib, left.grasp, float(points[-1, 2]), left.thread_width,
                                 grasp_tolerance(float(result.length), cfg), params, cfg, (left.band, thread.band))
    uv_l, uv_r = calib.project(points)
    _, uv_r = densify(points, uv_r)
    share_r, on_r, dist_r, mask_r, tol_r = _image_evidence(right_image, params, cfg, uv_r, thread.width, level,
                                                           thread.band, bridge_widths)
    _, uv_l = densify(points, uv_l)
    share_l, _, _, mask_l, tol_l = _image_evidence(left_image, params, cfg, uv_l, left.thread_width, level,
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
        "bend": max_bend_deg(points, cfg.bend_arc_mm * 1e-3),
        "grasp_depth": grasp_depth_px(calib, left.keypoints, params),
        "grasp_patch": patch[0],
        "grasp_patch_span": patch[1],
        "grasp_click": 0.0 if grasp_click is None else grasp_click_excess(left_image, left, grasp_click,
                                                                          float(left.band.threshold), params),
        "grasp_resolution": grasp_resolution(calib, float(points[-1, 2]), float(result.length), params, cfg),
        "click_distance": click_distance(left, tip_click, grasp_click, cfg.click_error_px),
        "gap_measured": 1.0 if gaps_measured(thread.gaps, left.keypoints, result.keypoints_right,
                                             result.depth_filled, calib, cfg.gap_epipolar_deg,
                                             cfg.gap_max_slope) else 0.0,
    }
    return judge(values, cfg, uv_r, on_r)


def judge(values: dict, cfg: VerifyConfig, uv_right=None, on_thread=None) -> Verdict:
    """Scores, confidence and failed checks of the check ``values`` under ``cfg``."""
    checks = {}
    for name, value in values.items():
        score = _score(value, *cfg.levels[name])
        checks[name] = Check(value, score, score >= cfg.min_confidence)
    confidence = min(c.score for c in checks.values())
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
    confidence and failed checks, the length (m) and the grasp pose, or the error."""
    verdict = getattr(result, "verdict", None)
    has_3d = result is not None and result.grasp_pose is not None
    return {
        "stamp": {"sec": int(stamp_ns // 1_000_000_000), "nanosec": int(stamp_ns % 1_000_000_000)},
        "frame_id": frame_id,
        "ok": error is None and has_3d,
        "confidence": None if verdict is None else round(float(verdict.confidence), 4),
        "failed_checks": [] if verdict is None else list(verdict.failed),
        "length": float(result.length) if has_3d else None,
        "grasp": result.grasp_pose.to_json() if has_3d else None,
        "error": error,
    }
