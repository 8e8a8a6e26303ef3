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

"""The depth and grasp checks of ``verify``: gaps bridged across interpolated depth (``gaps_measured``), the
3D curve's bend, the grasp's depth error (``grasp_depth_px``; ``grasp_resolution`` is ``verify_evidence``'s), the
clicks (``click_distance``, ``grasp_click_excess``) and the grasp patch along its epipolar curve
(``grasp_patch_interval``). What each check measures: the ``verify`` module docstring (the "module docstring"
below). Pure core: numpy + OpenCV."""
from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..geometry.polyline import arc_length, end_chord
from .depth_fit import DarknessBox
from .thread_trace import across_offsets, unit_normals
from .verify_image import darkness

if TYPE_CHECKING:  # only named in annotations
    from ..params import BinarizeConfig, ReconstructionConfig, VerifyConfig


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


def thread_diameter(calib, points: np.ndarray, width_px: float) -> float:
    """The thread's diameter in the calibration's unit of length: the left image's ``width_px`` at the
    median depth of the 3D curve ``points`` (left frame)."""
    return float(width_px) * float(np.median(points[:, 2])) / float(calib.left.K[0, 0])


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


def grasp_depth_px(calib, centreline_left: np.ndarray, recon: "ReconstructionConfig", reach: float = 0.0) -> float:
    """Disparity error (px along the epipolar line) at the grasp, the last point of ``centreline_left`` (the left
    thread, tip first), for a right point error of ``reconstruction.disparity_noise_px`` across the thread (module
    docstring). In disparity pixels, so that the check means the same on any rig and in any unit of length. The
    thread's direction at the grasp: the chord over ``reach`` px of arc before it (``end_chord``: the local
    tangent on a dense centreline, not a chord across a bend between key points)."""
    from .depth_fill import crossing_angles

    angle = crossing_angles(calib, calib.left.undistort(end_chord(centreline_left, reach)))[-1]
    return float(recon.disparity_noise_px / max(np.sin(angle), 1e-3))


def posterior_rms(a: float, sd: float, prior_px: float, shallow_px: float = 0.0, bias_sd: float = 0.0) -> float:
    """Root mean square of the grasp's disparity error (px) given the reconstruction's own noise model (an
    error of mean 0 and sigma ``prior_px``, ``reconstruction.disparity_noise_px``) and the images' measurement
    of it (``a`` with standard error ``sd``, ``offset_at_grasp``): sqrt(mean^2 + variance) of their product.
    Without a measurement (``sd`` inf) the prior alone: the rig's resolution. Where the thread meets the grasp's
    epipolar line at a shallow angle, a right point's error across the thread moves the grasp's own match up to
    ``shallow_px`` along it (``grasp_depth_px``): the prior's sigma is the one between ``prior_px`` and
    ``shallow_px`` that makes the measurement most likely (empirical Bayes: ``a^2`` less its noise), so that an
    offset measured beyond the rig's resolution is believed there. Its noise for that choice is at least
    ``bias_sd``: the offset an across-thread bias of the rig's noise on every centre (unseen in their scatter) gives."""
    if not np.isfinite(sd):
        return prior_px
    noise = max(sd, bias_sd)
    var_prior = float(np.clip(a * a - noise * noise, prior_px ** 2, max(shallow_px, prior_px) ** 2))
    gain = var_prior / max(var_prior + sd ** 2, 1e-300)
    return float(np.hypot(gain * a, np.sqrt(gain) * sd))


def grasp_samples(calib, points: np.ndarray, uv: np.ndarray, left, reach: float, spacing: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """3D samples ``spacing`` px of left arc apart around the grasp, the last of ``points`` (the 3D curve; ``uv``
    its left image), out to ``reach`` px on either side, and their signed left arc from it (px, > 0 towards the
    tip): the curve's own towards the tip; past the grasp the left thread found on (``_beyond`` on ``left.band``:
    the grasp is no end of the thread) on the left viewing rays at the curve's depth continued on its slope there
    (3D continuity)."""
    s = arc_length(uv)
    at = np.arange(0.0, min(reach, s[-1]) + 1e-9, spacing)
    back = np.column_stack([np.interp(s[-1] - at, s, points[:, k]) for k in range(3)])
    if len(at) < 2 or left.band is None:
        return back, at
    ends = np.column_stack([np.interp(s[-1] - at[:2], s, uv[:, k]) for k in range(2)])
    past = _beyond(ends[0], ends[0] - ends[1], left.band, float(left.thread_width), spacing, reach)
    if not len(past):
        return back, at
    arc = np.cumsum(np.linalg.norm(np.diff(np.vstack([ends[0], past]), axis=0), axis=1))
    slope = np.polyfit(at, back[:, 2], 1)[0]  # depth per px of arc towards the tip
    rays = np.column_stack([calib.left.undistort_normalized(past), np.ones(len(past))])
    ahead = rays * (back[0, 2] - slope * arc)[:, None]
    return np.vstack([ahead[::-1], back]), np.concatenate([-arc[::-1], at])


def _beyond(end: np.ndarray, heading: np.ndarray, band, width: float, spacing: float, reach: float) -> np.ndarray:
    """The left thread past the grasp ``end``: points ``spacing`` apart on the straight line along ``heading``
    out to ``reach``, each moved across onto the thread's centre (within three widths), up to the first where
    no centre is found (the thread lost or ended)."""
    head = heading / max(float(np.linalg.norm(heading)), 1e-12)
    line = end + np.arange(1, int(reach / spacing) + 1)[:, None] * spacing * head
    normal = np.repeat(unit_normals(head[None]), len(line), axis=0)
    off, ok = across_offsets(line, normal, band, width, max(3.0 * width, 3.0))
    n = int(np.argmin(ok)) if not ok.all() else len(ok)
    return line[:n] + off[:n, None] * normal[:n]


def thread_offsets(image, uv: np.ndarray, normal: np.ndarray, band, width: float, binarize: "BinarizeConfig",
                   pale_core: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The thread's centre across the image points ``uv`` (px along ``normal``; ``across_offsets`` on the
    image's darkness, one dark run only, within two ``width`` s) and whether it was found; none without the
    thread's ``band`` (its darkness threshold)."""
    none = (np.zeros(len(uv)), np.zeros(len(uv), bool))
    reach = max(2.0 * width, 3.0)
    h, w = image.shape[:2]
    x0, y0 = np.maximum(np.floor(uv.min(axis=0) - reach - 2.0).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(uv.max(axis=0) + reach + 3.0).astype(int), (w, h))
    if band is None or x1 <= x0 + 1 or y1 <= y0 + 1:
        return none
    dark = DarknessBox(darkness(image, binarize, (int(x0), int(y0), int(x1), int(y1)), band), int(x0), int(y0),
                       float(band.threshold))
    return across_offsets(uv, normal, dark, width, reach, unique=True, pale_core=pale_core)


def offset_at_grasp(t: np.ndarray, sine: np.ndarray, y: np.ndarray, ok: np.ndarray,
                    prior_px: float) -> tuple[float, float]:
    """The disparity error (px) at the grasp (``t`` = 0) that the offsets ``y`` (px, right less
    left centre across the thread, at signed arcs ``t`` and sines ``sine`` of the angle to the epipolar
    direction; ``ok`` the found ones) leave: a disparity error ``a + b t`` fitted by least squares
    (``y = sine (a + b t)``): (a, its standard error). The offsets' noise is their scatter about the fit, for the few
    degrees of freedom (Student's t) and the neighbours' correlated errors (lag-1 autocorrelation, as an AR(1)
    process) made larger; ``prior_px`` (``reconstruction.disparity_noise_px``) with fewer than 5 offsets; (0, inf)
    with fewer than 2, or when the sines leave ``a`` unfixed."""
    t, s, y = t[ok], sine[ok], y[ok]
    if len(y) < 2:
        return 0.0, float("inf")
    X = np.column_stack([s, s * t])
    A = X.T @ X
    if np.linalg.det(A) <= 1e-12 * max(float(np.trace(A)) ** 2, 1e-300):
        return 0.0, float("inf")
    cov = np.linalg.inv(A)
    beta = cov @ (X.T @ y)
    r = y - X @ beta
    nu = len(y) - 2
    if nu >= 3:
        rho = min(max(float(r[:-1] @ r[1:]) / max(float(r @ r), 1e-300), 0.0), 0.9)
        var = float(r @ r) / (nu - 2) * (1.0 + rho) / (1.0 - rho)
    else:
        var = prior_px ** 2
    return float(beta[0]), float(np.sqrt(max(cov[0, 0], 0.0) * var))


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


def grasp_click_excess(left_image, left, grasp_click, level: float, binarize: "BinarizeConfig") -> float:
    """(|click - grasp| - distance from the click to the left thread - width / 2) / width (module
    docstring); the thread: the left darkness above ``level`` within |click - grasp| of the click,
    without pieces smaller than ``binarize.min_blob_area`` (noise)."""
    click = np.asarray(grasp_click, float)
    reach = float(np.linalg.norm(click - left.grasp))
    w = max(float(left.thread_width), 1e-6)
    h, wd = left_image.shape[:2]
    x0, y0 = int(max(np.floor(click[0] - reach), 0)), int(max(np.floor(click[1] - reach), 0))
    x1, y1 = int(min(np.ceil(click[0] + reach) + 1, wd)), int(min(np.ceil(click[1] + reach) + 1, h))
    mask = (darkness(left_image, binarize, (x0, y0, x1, y1), left.band) > level).view(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < binarize.min_blob_area  # specks of noise, as binarize drops
    small[0] = True
    ys, xs = np.nonzero(~small[labels])
    near = float(np.min(np.hypot(xs + x0 - click[0], ys + y0 - click[1]))) if len(xs) else reach
    return (reach - min(near + 0.5 * w, reach)) / w


def grasp_sine(calib, centreline_left: np.ndarray, recon: "ReconstructionConfig", reach: float = 0.0) -> float:
    """Sine of the angle between the left thread at the grasp and its epipolar line (at least 1e-3; from
    ``grasp_depth_px``): an offset across the thread moves a match along the line 1 / sine as far."""
    return recon.disparity_noise_px / grasp_depth_px(calib, centreline_left, recon, reach)


def grasp_patch_interval(left_image, right_image, calib, grasp_left: np.ndarray, depth: float, width: float,
                         tolerance: float, binarize: "BinarizeConfig", cfg: "VerifyConfig",
                         bands=(None, None), sine: float = 1.0, wide: bool = False) -> tuple[float, float]:
    """The disparities where the left darkness patch around ``grasp_left`` matches the right image along
    its epipolar curve as well as at the best one within ``verify.patch_noise`` (module docstring; ``wide``:
    searched out to the search's cap, ``_patch_matches``):
    (disparity from ``depth``'s to the nearest of them, in ``patch_unit``s, ``sine`` that of the thread's
    angle to the epipolar line at the grasp, ``grasp_sine``; largest depth change from ``depth`` to one of
    them, in grasp ``tolerance``); inf when the patch or the curve leaves an image."""
    found = _patch_matches(left_image, right_image, calib, grasp_left, depth, width, tolerance, binarize, cfg,
                           bands, sine, wide)
    if found is None:
        return float("inf"), float("inf")
    near, unit = found
    fb = calib.focal_baseline
    return (float(np.min(np.abs(near))) / unit,
            float(np.max(np.abs(fb / (fb / depth + near) - depth))) / max(tolerance, 1e-12))


def grasp_patch_depths(left_image, right_image, calib, grasp_left: np.ndarray, depth: float, width: float,
                       tolerance: float, binarize: "BinarizeConfig", cfg: "VerifyConfig",
                       bands=(None, None), sine: float = 1.0) -> np.ndarray:
    """The depths (m, ascending disparity offsets from ``depth``'s) at which the grasp patch matches as well as
    at its best (``grasp_patch_interval``'s set, searched around ``depth``); empty when the patch or the
    curve leaves an image."""
    found = _patch_matches(left_image, right_image, calib, grasp_left, depth, width, tolerance, binarize, cfg,
                           bands, sine)
    if found is None:
        return np.zeros(0)
    fb = calib.focal_baseline
    return fb / (fb / depth + found[0])


def _patch_matches(left_image, right_image, calib, grasp_left: np.ndarray, depth: float, width: float,
                   tolerance: float, binarize: "BinarizeConfig", cfg: "VerifyConfig", bands, sine: float,
                   wide: bool = False):
    """(disparity offsets from ``depth``'s, 0.1 px apart, where the grasp patch scores within
    ``verify.patch_noise`` of its best; ``patch_unit``), or None when the patch or the curve leaves an image.
    ``wide``: also searched on out to the cap (``4 verify.patch_search_px`` and two widths), where a match better
    by ``verify.patch_wide_margin`` than the best within the search around ``depth`` takes its place."""
    fb = calib.focal_baseline
    d0 = fb / depth
    unit = patch_unit(fb, depth, width, tolerance, cfg, sine)
    far = cfg.grasp_patch_span_fail * tolerance  # out to the fail levels' disparity and depth
    reach = max(cfg.patch_search_px, cfg.grasp_patch_fail * unit, d0 - fb / (depth + far),
                fb / max(depth - far, 1e-3 * depth) - d0)
    cap = min(4.0 * cfg.patch_search_px + 2.0 * width, 0.9 * d0)
    reach = min(reach, cap)
    shift = np.linspace(-reach, reach, 2 * int(round(10 * reach)) + 1)  # 0.1 px apart
    score = patch_scores(left_image, right_image, calib, grasp_left, fb / (d0 + shift), width, binarize, cfg, bands)
    if score is None:
        return None
    found = shift[score >= score.max() - cfg.patch_noise]
    if wide and cap > reach + 0.1:
        out = np.arange(reach + 0.1, cap + 1e-9, 0.1)
        out = np.concatenate([-out[::-1], out])
        beyond = patch_scores(left_image, right_image, calib, grasp_left, fb / (d0 + out), width, binarize, cfg,
                              bands)
        if beyond is not None and beyond.max() > score.max() + cfg.patch_wide_margin:
            found = out[beyond >= beyond.max() - cfg.patch_noise]
    return found, unit


def patch_unit(focal_baseline: float, depth: float, width: float, tolerance: float, cfg: "VerifyConfig",
               sine: float = 1.0) -> float:
    """The disparity (px) ``grasp_patch`` counts in, the largest of: a thread ``width`` (the match's peak is as
    broad as the thread is wide); ``verify.patch_across_px`` / ``sine`` (``grasp_sine``: the two views'
    darkness centres differ across the thread by a fraction of a pixel - shading, the thread's width seen
    from two sides - and near the epipolar line that moves the peak along it by pixels, at the true grasp
    too); the disparity of ``verify.patch_depth_tolerances`` grasp ``tolerance``s of depth at ``depth``
    (``f B dZ / Z^2``: on a rig whose pixel of disparity is little depth, a peak some pixels off still
    puts the grasp within what a controller tolerates)."""
    return max(width, cfg.patch_across_px / max(sine, 1e-3),
               focal_baseline * cfg.patch_depth_tolerances * tolerance / depth ** 2, 1e-9)


def patch_scores(left_image, right_image, calib, grasp_left: np.ndarray, z: np.ndarray, width: float,
                 binarize: "BinarizeConfig", cfg: "VerifyConfig", bands=(None, None)) -> np.ndarray | None:
    """Normalised cross-correlation of the left darkness patch around ``grasp_left`` with the right
    darkness at the grasp's epipolar curve at depths ``z`` (``verify.patch_widths`` widths each side),
    over the left thread's pixels only (``thread_weights``); None when the patch or the curve leaves an image."""
    half = int(np.ceil(max(cfg.patch_widths * width, 8.0)))
    h, w = left_image.shape[:2]
    gx, gy = int(round(grasp_left[0])), int(round(grasp_left[1]))
    if not (half <= gx < w - half and half <= gy < h - half):
        return None
    tpl = darkness(left_image, binarize, (gx - half, gy - half, gx + half + 1, gy + half + 1), bands[0])
    path = calib.epipolar_curve(np.array([gx, gy], float), z)  # the patch centre's curve
    if not np.all(np.isfinite(path)):
        return None
    lo = np.floor(path.min(axis=0)).astype(int) - half
    hi = np.ceil(path.max(axis=0)).astype(int) + half + 2
    if lo.min() < 0 or hi[0] > right_image.shape[1] or hi[1] > right_image.shape[0]:
        return None
    r = darkness(right_image, binarize, (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])), bands[1])
    # normalised cross-correlation at the pixels next to the curve only, bilinear in between
    at = path - lo - half  # top-left corner of each patch in ``r`` (subpixel)
    base = np.floor(at).astype(int)
    cols = r.shape[1] - tpl.shape[1] + 1  # window corners per row: a corner is one integer key
    keys = np.unique(np.concatenate([(base[:, 1] + dy) * cols + base[:, 0] + dx for dx, dy in
                                     ((0, 0), (1, 0), (0, 1), (1, 1))]))
    corners = np.column_stack([keys % cols, keys // cols])
    windows = np.lib.stride_tricks.sliding_window_view(r, tpl.shape)[corners[:, 1], corners[:, 0]]
    ncc = np.full((corners[:, 1].max() + 1, corners[:, 0].max() + 1), -1.0, np.float32)
    ncc[corners[:, 1], corners[:, 0]] = _weighted_ncc(windows.reshape(len(corners), -1), tpl,
                                                      thread_weights(tpl, width, binarize, cfg))
    f = at - base
    x, y = base[:, 0], base[:, 1]
    return ((1 - f[:, 0]) * (1 - f[:, 1]) * ncc[y, x] + f[:, 0] * (1 - f[:, 1]) * ncc[y, x + 1]
            + (1 - f[:, 0]) * f[:, 1] * ncc[y + 1, x] + f[:, 0] * f[:, 1] * ncc[y + 1, x + 1])


def thread_weights(tpl: np.ndarray, width: float, binarize: "BinarizeConfig", cfg: "VerifyConfig") -> np.ndarray:
    """The pixels of the left darkness patch ``tpl`` the grasp patch check correlates: the thread's piece at
    the patch centre (darkness above ``verify.mask_level`` of its peak within half a ``width`` of the centre,
    at least ``binarize.min_contrast``) and ``verify.patch_margin_widths`` widths around it, so that the
    match follows the thread's disparity, not that of the tissue or a shadow around it (another depth
    under a lifted thread). The whole patch when no thread is at its centre."""
    c, r0 = tpl.shape[0] // 2, max(int(round(0.5 * width)), 1)
    centre = tpl[c - r0:c + r0 + 1, c - r0:c + r0 + 1]
    peak = float(centre.max())
    if peak <= binarize.min_contrast:
        return np.ones(tpl.shape, np.float32)
    mask = (tpl > max(binarize.min_contrast, cfg.mask_level * peak)).view(np.uint8)
    _, labels = cv2.connectedComponents(mask, connectivity=8)
    iy, ix = np.unravel_index(int(np.argmax(centre)), centre.shape)
    piece = (labels == labels[c - r0 + iy, c - r0 + ix]).view(np.uint8)
    m = int(round(cfg.patch_margin_widths * width))
    if m > 0:
        piece = cv2.dilate(piece, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * m + 1, 2 * m + 1)))
    return piece.astype(np.float32)


def _weighted_ncc(a: np.ndarray, tpl: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Zero-mean normalised cross-correlation of each row of ``a`` (windows, flattened) with the patch
    ``tpl``, means and norms over the pixels ``weight`` holds (weighted); with equal weights the plain one."""
    w = (weight / max(float(weight.sum()), 1e-12)).ravel().astype(np.float64)
    t = tpl.ravel().astype(np.float64)
    t = t - t @ w
    a = a.astype(np.float64)
    mean = a @ w
    var_a = np.maximum((a * a) @ w - mean * mean, 0.0)
    var_t = float((t * t) @ w)
    return (a @ (w * t) / np.maximum(np.sqrt(var_a * var_t), 1e-12)).astype(np.float32)
