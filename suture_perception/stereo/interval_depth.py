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

"""Depth between key points where the dense depth fit does not run (many pixels of disparity).

IPdIC matches one right point per key point, a key point spacing apart (the last before the grasp up
to two spacings). A lift or a dip of the thread between two key points is then not sampled: the
interpolating curve takes the chord in depth and the length comes out short (a 5 mm dip over 7 mm of
thread: -16 %), although both images show it. ``depth_fit`` measures the right image densely but only
at small disparities (its dense profiles cost about twice the detection there). Here each key point
interval longer than the median interval gets extra samples instead (at most ``interval_depth_samples``),
splitting it evenly to about the median: the sampling stays as dense as the key points' (a denser one
would add its depth noise to the length as zig-zag), cheap and vectorised:

- on the left, points of the curve through the key points, centred across the thread on the left
  darkness (``thread_trace._centred``; one not found is left out);
- each, at the depth interpolated along the left arc between its key points, projects into the right
  image; the right darkness profile across the right thread there gives the offset of the thread's centre,
  which asks for a depth change ``offset / (n . J)`` (``depth_fit._measure``: ``J`` the projection's px per
  depth unit, ``n`` the thread's normal), twice (the second from the new depth, a shorter profile);
- only where the right thread crosses the epipolar direction at a sine of at least ``depth_fit_min_sine`` and
  ``across_noise_px / disparity_noise_px`` (the across error over the sine no larger along the epipolar line
  than a key point's, ``depth_sigmas``) and the profile holds one dark run (``across_offsets`` unique):
  elsewhere a depth change hardly moves the projection across the thread (a shift along the thread changes
  the depth without leaving it), and the sample is left out (3D continuity from the key points decides).

The key points' reconstruction stays as it is (its depth smoothing, its length where nothing disagrees):
adding the samples to the smoothing as data would sample the key points' depth noise twice as densely, and
zig-zag lengthens the thread. A sample whose measured depth differs from the curve's by more than half of
``outlier_sigma`` of its error (the right centre's and the left sample's, ``sqrt 2 disparity_noise_px``
along the epipolar line over the sine) is inserted as a node, at a depth moving continuously from the
curve's (half ``outlier_sigma``) to the measured one (``outlier_sigma`` and beyond; ``depth_weights._taper``).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.interpolate import make_interp_spline

from ..geometry.calibration import StereoCalibration
from ..params import IpdicConfig, ReconstructionConfig
from .depth_fit import across_thread, fits, project_right
from .depth_weights import _taper
from .reconstruction import Reconstruction, curve_through
from .thread_trace import _centred, across_offsets, curve_tangents


def _left_between(kl: np.ndarray, band, width: float, most: int) -> tuple[np.ndarray, np.ndarray]:
    """Points inside the key point intervals longer than the median interval, evenly splitting each to about
    the median (at most ``most`` per interval), on the curve through ``kl`` (chord parameter) and centred on
    the left thread; returns (points (M, 2), their position in key point intervals (M,): i + fraction)."""
    step = np.linalg.norm(np.diff(kl, axis=0), axis=1)
    if np.any(step <= 0.0):
        return np.zeros((0, 2)), np.zeros(0)
    count = np.clip(np.round(step / np.median(step)).astype(int) - 1, 0, most)  # 1.5 medians and more: split
    if not count.any():
        return np.zeros((0, 2)), np.zeros(0)
    u = np.concatenate([[0.0], np.cumsum(step)])
    curve = make_interp_spline(u, kl, k=min(3, len(u) - 1))
    pos = np.concatenate([i + np.arange(1, c + 1) / (c + 1.0) for i, c in enumerate(count) if c > 0])
    at = np.interp(pos, np.arange(len(kl)), u)
    pts, ok = _centred(curve(at), curve.derivative()(at), band, width)
    return pts[ok], pos[ok]


def refine_between(calib: StereoCalibration, rec0: Reconstruction, kl: np.ndarray, kr: np.ndarray, left, thread,
                   rec: ReconstructionConfig, ipdic: IpdicConfig) -> Reconstruction:
    """``rec0`` (``reconstruct`` of the key point pairs ``kl``, ``kr``, original pixels) with the measured
    samples between its key points inserted as nodes where they disagree with its depth (module docstring).
    ``rec0`` itself when off (``interval_depth_samples`` 0), where ``depth_fit`` runs instead
    (``depth_fit.fits``) or nothing disagrees. ``left`` a ``detect.LeftDetection``, ``thread`` an
    ``ipdic.RightThread`` (its band's darkness is measured: the samples lie between matched key points)."""
    nodes = np.asarray(rec0.keypoints_3d, float)
    if (int(rec.interval_depth_samples) <= 0 or len(nodes) != len(kl) or len(kl) < 2 or thread.band is None
            or left.band is None or fits(calib, float(np.median(nodes[:, 2])), rec)):
        return rec0
    pts, pos = _left_between(kl, left.band, float(left.thread_width), int(rec.interval_depth_samples))
    if len(pts) == 0:
        return rec0
    z0 = np.interp(pos, np.arange(len(kl)), nodes[:, 2])
    zm, sine = _measure_between(calib, kl, kr, pts, pos, z0, thread, rec, ipdic)
    got = np.isfinite(zm)
    # the right centre's error and the left sample's (``depth_fit._measure``), along the line over the sine
    sigma = calib.depth_error(np.where(got, zm, z0), np.sqrt(2.0) * float(rec.disparity_noise_px) / sine)
    half = 0.5 * float(rec.outlier_sigma)
    trust = np.where(got, 1.0 - _taper(np.abs(np.nan_to_num(zm - z0)) / np.maximum(sigma, 1e-12), half,
                                       2.0 * half), 0.0)
    take = trust > 0.0
    if not take.any():
        return rec0
    xl = calib.left.undistort_normalized(pts[take])
    z = z0[take] + trust[take] * (zm[take] - z0[take])  # continuous: on the depth curve at 0, measured at 1
    order = np.argsort(np.concatenate([np.arange(len(kl), dtype=float), pos[take]]), kind="stable")
    inserted = np.vstack([nodes, np.column_stack([xl, np.ones(len(xl))]) * z[:, None]])[order]
    # the curve through all of them; ``keypoints_3d`` stays the key points' (paired with the left key points:
    # ``tracking.keep_arc`` interpolates the 2D grasp along them)
    return replace(curve_through(inserted, rec, rec0.raw_points, rec0.point_errors), keypoints_3d=nodes)


def _measure_between(calib: StereoCalibration, kl: np.ndarray, kr: np.ndarray, pts: np.ndarray, pos: np.ndarray,
                     z: np.ndarray, thread, rec: ReconstructionConfig, ipdic: IpdicConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Depths of the left samples ``pts`` (at ``pos`` between the key points ``kl``, starting at depths ``z``)
    measured on the right thread (module docstring; NaN where not measured) and the sines of the angles
    between the right thread and the epipolar direction there. The right thread's direction at a sample comes
    from its neighbours among the right key points ``kr`` and the samples (in order)."""
    xl = calib.left.undistort_normalized(pts)
    rays = np.column_stack([xl, np.ones(len(xl))])
    order = np.argsort(np.concatenate([np.arange(len(kl), dtype=float), pos]), kind="stable")
    is_sample = order >= len(kl)
    width = float(thread.width)
    dark, valid = thread.band, np.ones(len(pts), bool)  # the samples lie between matched key points: inside
    # at least as precise along the epipolar line as a key point: the across error over the sine within the
    # key points' disparity noise (depth_sigmas); nearer the lines a shift along the thread changes the depth
    # without leaving it, and the sample would add that ambiguity as if measured
    min_sine = max(float(rec.depth_fit_min_sine),
                   float(rec.across_noise_px) / max(float(rec.disparity_noise_px), 1e-9))
    for reach in (max(2.0 * width, 3.0), max(1.25 * width, 2.5)):
        q, J = project_right(calib, rays, z)
        if not np.all(np.isfinite(q)):
            return np.full(len(pts), np.nan), np.ones(len(pts))
        chain = np.vstack([kr, q])[order]
        tangents = curve_tangents(chain)[is_sample][np.argsort(order[is_sample])]
        n, g, sine = across_thread(q, J, tangents)
        off, ok = across_offsets(q, n, dark, width, reach, unique=True, pale_core=float(ipdic.pale_core_widths))
        valid &= ok & (sine >= min_sine)
        z = np.where(valid, z + off / np.where(valid, g, 1.0), z)
    return np.where(valid, z, np.nan), np.maximum(sine, 1e-6)
