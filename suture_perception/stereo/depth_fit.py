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

"""Depth along the thread fitted so the 3D curve reprojects onto the thread in both images.

IPdIC matches the right key points one by one; a key point where the thread runs near the
epipolar lines, or where the right outline ends (a thread leaving the band, the grasp), gets a
depth that is interpolated or pinned to an outline end. Here the depth is a smooth function of
the left arc length instead, fitted to what the right image shows along the whole thread. It
runs where the thread has few pixels of disparity (``depth_fit_max_disparity_px``; a rig 20-100
baselines away, a 640x480 camera): there one pixel of disparity is ``1/d`` of the depth (over
1.7 % below 60 px), a subpixel error is a large share of it, and a sample every two widths
measures far more than a key point every 20 px. With hundreds of pixels of disparity IPdIC's
key points are already precise and the result is left as it is (the dense profiles there cost
about twice the detection's time and add the texture's noise: bench_stereo with the limit off).

- the left thread is traced densely from key point to key point (each step along the thread's
  own direction, centred across the thread on the left darkness; a segment the trace loses
  follows the darkest path over the left darkness between its key points, a bend sharper than
  their spacing included), and on past the grasp (``depth_fit_beyond_widths``): the grasp is no
  end of the thread, a bend just past it tells the grasp's depth;
- each sample, at its current depth, projects into the right image; the right darkness profile
  across the projected curve there gives the offset of the right thread's centre. Moving the
  depth moves the projection along the epipolar direction ``J`` (px per depth unit), so an
  across offset ``d`` along the curve's normal ``n`` asks for a depth change ``d / (n . J)``
  with the sigma ``disparity_noise_px / |n . J|``: well conditioned where the thread crosses
  the epipolar lines, no measurement where it runs within ``depth_fit_min_sine`` of them, at a
  kink (``depth_fit_max_turn_deg``) or where the profile holds a second dark run (a shadow, a
  vessel, another strand);
- the right tip (an end, found along the tip's epipolar curve) measures the tip's depth along
  ``J`` itself, so a thread that starts along the epipolar lines still has its first depth;
  IPdIC's measured key points count as measurements too;
- one penalised smoothing spline over all the samples fits the measurements
  (``reconstruction._smooth_depths`` with the measured ones marked: weights, modified GCV
  ``depth_fit_gcv_gamma`` for the neighbouring samples' correlated errors) and is refitted
  without outliers; an unmeasured stretch takes the least bent curve through the fit, a cubic
  matching the depth and its slope on both sides of a gap and a straight continuation past the
  last measurement, so an ambiguous stretch follows 3D continuity from the well-conditioned
  parts (the tip, the bends, past the grasp) and no key point is pinned to where the right
  outline ends or held at IPdIC's interpolated depth.

The fit is iterated (each pass re-projects with the new depths), no sample moving farther than
two widths from IPdIC's start in the right image (a continuous clamp of the depth change).
Output: right key points at the fitted depths, the dense samples at the fitted depths (the
reconstruction's curve follows the left thread's bends between key points), and which key
points had no right-image measurement nearby.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..geometry.calibration import StereoCalibration
from ..left.darkness import ImageDarkness
from ..params import IpdicConfig, ReconstructionConfig
from .depth_weights import _SOFT_BAND, _taper
from .reconstruction import _smooth_depths
from .thread_trace import across_offsets, curve_tangents, dense_samples, trace_beyond, unit_normals


@dataclass
class DepthFit:
    """Right key points (original pixels) at the fitted depths and the share that was measured."""

    keypoints_right: np.ndarray   # (G, 2)
    samples_left: np.ndarray      # (S, 2) the dense left samples (the key points among them)
    samples_right: np.ndarray     # (S, 2) their right pixels at the fitted depths
    depth_filled: np.ndarray      # (G,) bool: no right-image measurement within a key point spacing
    measured: float               # share of the dense samples with a right-image measurement
    past_measured: bool = False   # a sample past the grasp was measured (the grasp's depth between measurements)
    grasp_influence: float = 0.0  # largest change of the grasp's depth (m) when one measurement is left out


def _turn_deg(p: np.ndarray) -> np.ndarray:
    """Turn of the polyline ``p`` at each vertex (deg; 0 at the ends)."""
    d = np.diff(p, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    cos = np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)
    return np.concatenate([[0.0], np.degrees(np.arccos(cos)), [0.0]]) if len(p) > 2 else np.zeros(len(p))


def right_pixels(calib: StereoCalibration, rays: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Right pixels of the points at depth ``z`` (N, left frame) on the left ``rays`` (N, 3: x, y, 1)."""
    return calib.right.project(calib.to_right(rays * z[:, None]))


def project_right(calib: StereoCalibration, rays: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right pixels of the points at depth ``z`` on the left ``rays`` and ``J``, their px per depth unit."""
    q = right_pixels(calib, rays, z)
    dz = 1e-4 * z
    q2 = right_pixels(calib, rays, z + dz)
    return q, (q2 - q) / dz[:, None]


def across_thread(q: np.ndarray, J: np.ndarray, tangents: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At right pixels ``q`` with depth derivatives ``J`` (``project_right``): the thread's unit normals,
    the component of ``J`` across the thread and the sine of the angle between the thread and ``J``
    (its epipolar direction). ``tangents``: the thread's directions there (default: those of ``q`` as a curve)."""
    n = unit_normals(curve_tangents(q) if tangents is None else tangents)
    g = np.einsum("ij,ij->i", n, J)
    return n, g, np.abs(g) / np.maximum(np.linalg.norm(J, axis=1), 1e-12)


def _measure(calib, rays, z, thread, dark, rec: ReconstructionConfig, reach: float, anchors: tuple,
             pale_core: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Measured depths (NaN: none) and their sigmas at the samples (module docstring); ``anchors``
    (sample indices, depths): IPdIC's matched key points, merged in where the thread crosses the
    epipolar direction well enough."""
    q, J = project_right(calib, rays, z)
    n, g, sine = across_thread(q, J)
    off, ok = across_offsets(q, n, dark, float(thread.width), reach, unique=True, pale_core=pale_core)
    well = sine >= float(rec.depth_fit_min_sine)
    ok &= well
    noise = np.sqrt(2.0) * float(rec.disparity_noise_px)  # the left sample's own error too
    zm = np.where(ok, z + off / np.where(ok, g, 1.0), np.nan)
    sig = noise / np.maximum(np.abs(g), 1e-12)
    idx, za = anchors
    use = well[idx]
    _merge(zm, sig, idx[use], za[use], sig[idx[use]])
    jj = float(J[0] @ J[0])
    if jj > 0:  # the right tip: an end, along J itself
        _merge(zm, sig, np.array([0]), np.array([z[0] + float((thread.tip - q[0]) @ J[0]) / jj]),
               np.array([noise / np.sqrt(jj)]))
    return zm, sig


def _across_epipolar(projected: tuple[np.ndarray, np.ndarray], thread, dark, rec: ReconstructionConfig,
                     max_px: float, pale_core: float) -> np.ndarray:
    """Right pixels ``projected`` (the fitted points and their ``J``) where the thread runs along the epipolar
    lines (``depth_fit_min_sine``) moved across onto the right thread's centre. There the depth comes from
    3D continuity and any row on the thread's stretch fits it; a calibration a pixel or two off (rectified
    pairs whose rows disagree, a loop's top) leaves such a point beside the right thread, while the thread's
    centre lies across the rows. Moved to within ``disparity_noise_px`` (the centre's noise) of the centre,
    for a centre at most ``max_px`` (``ipdic.max_epipolar_px``, the matcher's own tolerance off the epipolar
    line) away; pale cores bridged (``pale_core``: ``ipdic.pale_core_widths``)."""
    q, J = projected
    q = q.copy()
    n, _, sine = across_thread(q, J)
    along = np.flatnonzero(sine < float(rec.depth_fit_min_sine))
    if len(along) == 0:
        return q
    width = float(thread.width)
    off, ok = across_offsets(q[along], n[along], dark, width, max(1.25 * width, 2.5), unique=True,
                             pale_core=float(pale_core))
    take = ok & (np.abs(off) <= float(max_px))
    # the point of the centre's measurement (within its noise) nearest the epipolar line: both constraints
    move = np.sign(off) * np.maximum(np.abs(off) - float(rec.disparity_noise_px), 0.0)
    q[along[take]] += move[take, None] * n[along[take]]
    return q


def _merge(zm: np.ndarray, sig: np.ndarray, idx: np.ndarray, za: np.ndarray, sa: np.ndarray) -> None:
    """Inverse-variance merge of the measurements ``za`` (sigmas ``sa``) at ``idx`` into ``zm``, ``sig``."""
    have = np.isfinite(zm[idx])
    wa, wm = 1.0 / sa**2, np.where(have, 1.0 / sig[idx] ** 2, 0.0)
    zm[idx] = (za * wa + np.where(have, zm[idx], 0.0) * wm) / (wa + wm)
    sig[idx] = 1.0 / np.sqrt(wa + wm)


@dataclass
class DarknessBox:
    """The right image's darkness over a box, shaped like a ``binarize.Band`` for ``across_offsets``."""

    darkness: np.ndarray
    x0: int
    y0: int
    threshold: float


def _right_darkness(right: ImageDarkness, q: np.ndarray, margin: float, threshold: float) -> DarknessBox:
    """Darkness of the right image (``right``) around the points ``q``: the match's band may end before
    the thread does (the grasp side of a thread leaving the band)."""
    h, w = right.shape
    lo = np.floor(np.nanmin(q, axis=0) - margin).astype(int)
    hi = np.ceil(np.nanmax(q, axis=0) + margin).astype(int) + 1
    x0, y0 = int(np.clip(lo[0], 0, w - 1)), int(np.clip(lo[1], 0, h - 1))
    x1, y1 = int(np.clip(hi[0], x0 + 1, w)), int(np.clip(hi[1], y0 + 1, h))
    return DarknessBox(right.ratio((x0, y0, x1, y1)), x0, y0, threshold)


def fits(calib: StereoCalibration, depth: float, rec: ReconstructionConfig) -> bool:
    """Whether the fit runs for a thread at ``depth``: enabled (``reconstruction.depth_fit``) and at most
    ``depth_fit_max_disparity_px`` of disparity there."""
    return bool(rec.depth_fit) and calib.focal_baseline / depth <= float(rec.depth_fit_max_disparity_px)


def fit_depths(calib: StereoCalibration, keypoints_left: np.ndarray, keypoints_right: np.ndarray, left, thread,
               right: ImageDarkness, rec: ReconstructionConfig, ipdic: IpdicConfig,
               filled: np.ndarray | None = None, any_disparity: bool = False, influence: bool = False
               ) -> DepthFit | None:
    """Refit the right key points (module docstring). ``left`` a ``detect.LeftDetection``, ``thread`` an
    ``ipdic.RightThread``, ``right`` the right image's darkness (``darkness.ImageDarkness`` of the whole image);
    ``filled`` IPdIC's key points without a measured depth (the others are measurements too). None when fewer
    than three matched key points give a start, their disparity exceeds ``depth_fit_max_disparity_px`` (unless
    ``any_disparity``) or too few samples are measured. ``influence``: also the grasp's ``_grasp_influence``."""
    kl = np.asarray(keypoints_left, float)
    kr = np.asarray(keypoints_right, float)
    good = np.all(np.isfinite(kr), axis=1)
    if good.sum() < 3 or thread.band is None:
        return None
    z0 = calib.triangulate(kl[good], kr[good])[0][:, 2]
    if not any_disparity and not fits(calib, float(np.median(z0)), rec):
        return None  # many pixels of disparity: IPdIC's key points are precise, dense profiles add texture noise
    samples, kidx, on = _left_samples(kl, left, rec)
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    xl = calib.left.undistort_normalized(samples)
    rays = np.column_stack([xl, np.ones(len(xl))])
    z = np.interp(t, t[kidx[good]], z0)
    measured_kp = good if filled is None else good & ~np.asarray(filled, bool)
    anchors = (kidx[measured_kp], np.interp(t[kidx[measured_kp]], t[kidx[good]], z0))
    z_prior = z.copy()
    reach = trust = max(2.0 * float(thread.width), 3.0)
    q0 = project_right(calib, rays, z)[0]
    if not np.all(np.isfinite(q0)):
        return None
    dark = _right_darkness(right, q0, 4.0 * reach, float(thread.band.threshold))
    measured = np.zeros(len(t), bool)
    zm = sig = None
    for _ in range(int(rec.depth_fit_iterations)):
        zm, sig = _measure(calib, rays, z, thread, dark, rec, reach, anchors, ipdic.pale_core_widths)
        zm[~on] = np.nan
        fit = _robust_fit(t, zm, sig, float(rec.outlier_sigma), float(rec.depth_fit_gcv_gamma))
        if fit is None:
            return None
        z_new, measured = fit
        # trust region: no sample moves farther than ``trust`` from the IPdIC start in the right image (a
        # continuous clamp of the depth change: an extrapolated stretch bends no kink into the curve)
        q_new, J = project_right(calib, rays, z_new)
        if not np.all(np.isfinite(q_new)):
            return None
        step = trust / np.maximum(np.linalg.norm(J, axis=1), 1e-12)
        z = z_prior + np.clip(z_new - z_prior, -step, step)
        reach = max(1.25 * float(thread.width), 2.5)
    g = int(kidx[-1]) + 1  # the samples past the grasp only measured
    q = _across_epipolar(project_right(calib, rays[:g], z[:g]), thread, dark, rec, ipdic.max_epipolar_px,
                         ipdic.pale_core_widths)
    near = np.interp(t[kidx], t, measured.astype(float))
    spread = _grasp_influence(t, np.where(measured, zm, np.nan), sig, rec, int(kidx[-1])) if influence else 0.0
    # every sample, on the thread or on a chord: an uneven spacing would make the interpolating curve overshoot
    return DepthFit(keypoints_right=q[kidx], samples_left=samples[:g], samples_right=q,
                    depth_filled=near < 0.5, measured=float(measured[:g].mean()),
                    past_measured=bool(measured[g:].any()), grasp_influence=spread)


def _grasp_influence(t: np.ndarray, zm: np.ndarray, sig: np.ndarray, rec: ReconstructionConfig, grasp: int) -> float:
    """The largest change of the fitted depth at sample ``grasp`` when one of the measurements ``zm`` (NaN: none;
    sigmas ``sig``) is left out (a jackknife of ``_robust_fit``): large where a single measurement decides the
    grasp's depth (a lone sample at a bend, nothing past the grasp to confirm it), so that one wrong profile
    there puts the grasp where no other measurement does; inf when fewer than three are measured."""
    have = np.flatnonzero(np.isfinite(zm))
    if len(have) < 3:
        return float("inf")
    args = (float(rec.outlier_sigma), float(rec.depth_fit_gcv_gamma))
    full = _robust_fit(t, zm, sig, *args)
    out = 0.0
    for i in have:
        one = zm.copy()
        one[i] = np.nan
        fit = _robust_fit(t, one, sig, *args)
        out = max(out, float("inf") if fit is None or full is None else abs(fit[0][grasp] - full[0][grasp]))
    return out


def fit_unmeasured_grasp(calib: StereoCalibration, keypoints_left: np.ndarray, keypoints_right: np.ndarray, left,
                         thread, right: ImageDarkness, rec: ReconstructionConfig, ipdic: IpdicConfig,
                         filled: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """Where the depth fit does not run (many pixels of disparity), for a grasp IPdIC left unmeasured (``filled``
    at the grasp or the key point before it, a tracked grasp's stretch: the thread runs along the epipolar lines
    there, its depth interpolated between the last measured key point and the thread past the grasp or its far
    end, which cuts across a lifted stretch's top): the depth fit over the whole thread, every dense sample
    measuring where the right thread crosses the epipolar direction at a sine above ``depth_fit_grasp_min_sine``,
    weighted by its square (``_measure``'s sigma), the thread past the grasp included. Only the key points from
    the last measured one on take its depths; the others keep IPdIC's (and the curve through the key points, so
    the dense samples' texture noise does not reach the rest of the curve). Returns (right key points, filled) or
    None when off, the grasp was measured, there is no fit, the fit measured nothing near the grasp and nothing
    past it (a straight extrapolation from before the grasp is no better than IPdIC's interpolation), or leaving
    out one of its measurements moves the grasp by more than ``depth_fit_grasp_max_influence_px`` of disparity
    (``_grasp_influence``: a lone sample at a bend by the grasp, matched on the stretch along the epipolar lines
    beside it, put the grasp 5 mm off with nothing to confirm it)."""
    lo = float(rec.depth_fit_grasp_min_sine)
    if lo <= 0.0 or filled is None or not np.any(np.asarray(filled, bool)[-2:]):
        return None
    fit = fit_depths(calib, keypoints_left, keypoints_right, left, thread, right,
                     replace(rec, depth_fit_min_sine=lo), ipdic, filled, any_disparity=True, influence=True)
    if fit is None or (fit.depth_filled[-1] and not fit.past_measured):
        return None
    z = float(calib.triangulate(np.asarray(keypoints_left, float)[-1:], fit.keypoints_right[-1:])[0][0, 2])
    if calib.focal_baseline * fit.grasp_influence / z ** 2 > float(rec.depth_fit_grasp_max_influence_px):
        return None  # one measurement decides the grasp: nothing confirms it
    measured = np.flatnonzero(~np.asarray(filled, bool))
    run = int(measured[-1]) + 1 if len(measured) else 1  # the tip (an end) is kept
    kr, out = np.array(keypoints_right, float), np.array(filled, bool)
    kr[run:], out[run:] = fit.keypoints_right[run:], fit.depth_filled[run:]
    return kr, out


def _left_samples(kl: np.ndarray, left, rec: ReconstructionConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``dense_samples`` from tip to grasp, then ``trace_beyond`` the grasp; kinks (``_turn_deg``) are
    not measured. Returns (samples, key point indices, measured there)."""
    width = float(left.thread_width)
    chain = float(np.linalg.norm(np.diff(kl, axis=0), axis=1).sum())
    spacing = max(float(rec.depth_fit_spacing_widths) * width, 2.0,
                  chain / float(rec.depth_fit_max_samples))  # a long thread: fewer, wider-spaced samples
    samples, kidx, on = dense_samples(kl, left.band, width, spacing)
    past = trace_beyond(samples[-1], samples[-1] - samples[-2], left.band, width, spacing,
                        float(rec.depth_fit_beyond_widths) * width)
    samples, on = np.vstack([samples, past]), np.concatenate([on, np.ones(len(past), bool)])
    on &= _turn_deg(samples) <= float(rec.depth_fit_max_turn_deg)  # a kink has no across direction
    return samples, kidx, on


def _robust_fit(t: np.ndarray, zm: np.ndarray, sig: np.ndarray, outlier_sigma: float, gamma: float
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """``_smooth_depths`` (modified GCV ``gamma``) of the measured samples over every ``t``, refitted once with
    those (the ends too) off the fit by more than ``0.75 outlier_sigma`` weighed softly (``depth_weights._taper``
    from 3/4 to 5/4 of it: each measurement moved towards the fit by 1 - weight, left out at 0); an unmeasured
    stretch takes the least bent curve through the fit (3D continuity from its measured neighbours, on past the
    last ones). Returns (depths at every ``t``, measured mask) or None (fewer than 2 measured)."""
    keep = np.isfinite(zm)
    data = zm
    z = zm
    lo, hi = (b * outlier_sigma for b in _SOFT_BAND)
    for _ in range(2):
        if keep.sum() < 2:
            return None
        z = _smooth_depths(t, np.where(keep, data, 0.0), sig, outlier_sigma, measured=keep, gamma=gamma)
        w = np.where(keep, _taper(np.abs(np.nan_to_num(zm) - z) / sig, lo, hi), 0.0)
        if np.all(w[keep] >= 1.0):
            break
        keep &= w > 0.0
        data = np.where(keep, w * np.nan_to_num(zm) + (1.0 - w) * z, np.nan)
    return z, keep
