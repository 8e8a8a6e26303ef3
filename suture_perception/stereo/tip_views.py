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

"""The tip as the end of the thread stretch both views show.

A point of the thread is triangulated from a left pixel and a right pixel on its epipolar line. Near
the tip, the left view may show the thread farther out than the right one (the end turned towards
one camera, a cut end seen from one side, rows of a rectified pair a pixel or two apart): the left
tip's epipolar line then meets the right thread beside its centre, or only its edge, and no right
point is both on the line and on the thread. That part of the tip has no match; the tip is moved
back along the left centreline (from the tip towards the first key point) to the first point whose
epipolar line, at the depth of the first key point's match (3D continuity: the stretch between two
key points is short), meets the right thread within ``ipdic.tip_views_widths`` right thread widths of
its centre (measured across the chord of the first two right key points, up to the thread's end). The
right tip is that point's right pixel. Nothing changes when the right tip lies within that and a pixel
(the quantisation of the masks) of the centre, when no centre is measured there, or when no point up
to the first key point meets the thread.
"""
from __future__ import annotations

import numpy as np

from ..geometry.calibration import StereoCalibration
from ..params import IpdicConfig
from .depth_fit import right_pixels
from .thread_trace import across_offsets


def _right_at_depth(calib: StereoCalibration, q: np.ndarray, depth: float) -> np.ndarray:
    """Right pixels of the left pixels ``q`` (N, 2) placed at ``depth`` (left frame z)."""
    x = calib.left.undistort_normalized(q)
    return right_pixels(calib, np.column_stack([x, np.ones(len(x))]), np.full(len(x), depth))


def _right_centre(kr: np.ndarray, dark, width: float) -> np.ndarray:
    """The right thread's centre between the first two right key points: points about a pixel apart on
    their chord, each moved across it onto the centre of the darkness profile (``across_offsets``); only
    those measured."""
    chord = kr[1] - kr[0]
    length = float(np.linalg.norm(chord))
    along = chord / max(length, 1e-12)
    p = kr[0] + np.linspace(0.0, 1.0, max(int(np.ceil(length)), 2) + 1)[:, None] * chord
    normals = np.tile([-along[1], along[0]], (len(p), 1))
    off, ok = across_offsets(p, normals, dark, width, max(2.5 * width, 5.0))
    return (p + off[:, None] * normals)[ok]


def _distance(q: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of the points ``q`` (N, 2) to the polyline ``line`` (M >= 2, 2)."""
    a, d = line[:-1], np.diff(line, axis=0)
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("kij,ij->ki", q[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    return np.linalg.norm(q[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


def tip_seen_in_both(calib: StereoCalibration, kl: np.ndarray, kr: np.ndarray, dark, width: float,
                     cfg: IpdicConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """The tip pair (left, right pixel) moved back to the stretch both views show (module docstring),
    or None when the tip ``kl[0]``, ``kr[0]`` stands. ``dark``: the right image's darkness as a
    ``binarize.Band`` (``across_offsets``), ``width`` the right thread's."""
    tol = float(cfg.tip_views_widths) * width
    if tol <= 0.0 or len(kl) < 3 or not np.all(np.isfinite(kr[:2])):
        return None
    centre = _right_centre(kr, dark, width)
    # beside the thread: more than the tolerance and a pixel (quantisation) off its centre; not measured: stands
    if len(centre) < 2 or _distance(kr[:1], centre)[0] <= tol + 1.0:
        return None
    depth = float(calib.triangulate(kl[1:2], kr[1:2])[0][0, 2])
    if not np.isfinite(depth) or depth <= 0.0:
        return None
    n = max(int(np.ceil(np.linalg.norm(kl[1] - kl[0]))), 2)
    q = kl[0] + np.linspace(0.0, 1.0, n + 1)[1:-1, None] * (kl[1] - kl[0])
    qr = _right_at_depth(calib, q, depth)
    inside = (qr - centre[0]) @ (kr[1] - kr[0]) >= 0.0  # not beyond the right thread's end
    good = np.flatnonzero((_distance(qr, centre) <= tol) & inside)
    if not len(good):
        return None
    return q[good[0]], qr[good[0]]
