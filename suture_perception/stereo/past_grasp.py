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

"""Depths measured past the grasp, for a grasp whose own depth is interpolated.

Where the thread runs along the epipolar lines up to the grasp, IPdIC has no crossing for the
last key points and their depth is interpolated: held from the last measured key point, or
ramped towards the thread's far end, which may lie far beyond. The grasp is no end of the
thread: the thread goes on past it (``thread_trace.trace_beyond`` follows it on the left darkness)
and where it bends across the epipolar lines, the right thread's crossings measure its depth
again, close to the grasp. Those measured points join the interpolation as anchors, so the grasp's
depth comes from the thread on both sides of it (3D continuity) instead of from one side only.
"""
from __future__ import annotations

import numpy as np

from ..params import IpdicConfig, ReconstructionConfig
from .depth_fill import _depths_of_pairs, crossing_angles
from .thread_trace import trace_beyond


def past_grasp_pairs(calib, left, outline, right_width: float, predict_right, ipdic: IpdicConfig,
                     rec: ReconstructionConfig, snap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs past the grasp of ``left`` (a ``LeftDetection``): (arc past the grasp (M,), left (M, 2),
    right (M, 2)), undistorted pixels. ``outline`` the right thread's ``ThreadOutline``
    (undistorted) and ``right_width`` its width, ``predict_right(xl_u)`` the right points (M, 2)
    the grasp's current depth gives the left points, ``snap`` the radius around them a crossing
    must lie within (px). Samples meeting their epipolar line at an angle whose sine is below
    ``reconstruction.depth_fit_min_sine`` give none."""
    kl = np.asarray(left.keypoints, float)
    empty = (np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
    width = float(left.thread_width)
    if len(kl) < 2 or left.band is None:
        return empty
    spacing = max(float(rec.depth_fit_spacing_widths) * width, 2.0)
    # the profile reaches two widths across: a run at half the darkness threshold is wider than the thread
    past = trace_beyond(kl[-1], kl[-1] - kl[-2], left.band, width, spacing, float(ipdic.past_grasp_widths) * width,
                        reach=max(2.0 * width, 3.0))
    if len(past) == 0:
        return empty
    chain_u = calib.left.undistort(np.vstack([kl[-2:], past]))
    # a measurement only where the thread crosses the lines well (as the depth fit's, ``depth_fit_min_sine``):
    # next to the stretch along the lines the crossings slide along them (1 / sine times an error across)
    crossing = np.sin(crossing_angles(calib, chain_u)[2:]) >= float(rec.depth_fit_min_sine)
    xl = chain_u[2:]
    arc = np.cumsum(np.linalg.norm(np.diff(chain_u[1:], axis=0), axis=1))
    lines = calib.epipolar_lines_undistorted(xl)
    pred = predict_right(xl)
    chords = outline.chords_of_lines(lines, ipdic.max_chord_widths * right_width, calib.epipole_right)
    out = ([], [], [])
    for k, c in enumerate(chords):
        if not crossing[k] or len(c) == 0:
            continue
        d = np.linalg.norm(c - pred[k], axis=1)
        j = int(np.argmin(d))
        if d[j] <= snap:
            out[0].append(arc[k])
            out[1].append(xl[k])
            out[2].append(c[j])
    return np.asarray(out[0], float), np.asarray(out[1], float).reshape(-1, 2), \
        np.asarray(out[2], float).reshape(-1, 2)


def consistent_pairs(calib, past: tuple, rec: ReconstructionConfig) -> tuple:
    """The longest run of consecutive pairs ``past`` (arcs, left, right) whose depths follow each other
    smoothly, if it holds at least three: a step between neighbours may change the depth by
    ``reconstruction.outlier_sigma`` sigmas of the disparity noise plus the arc between them (the
    thread rising at up to 45 deg). A crossing caught by texture or a neighbouring strand past the
    grasp breaks the run; two points alone do not tell which of them is wrong."""
    arcs, xl, xr = past
    empty = (arcs[:0], xl[:0], xr[:0])
    if len(arcs) < 3:
        return empty
    z = _depths_of_pairs(calib, xl, xr)[:, 2]
    sigma = calib.depth_error(z, float(rec.disparity_noise_px))
    step = np.abs(np.diff(z))
    allowed = float(rec.outlier_sigma) * np.hypot(sigma[1:], sigma[:-1]) + np.diff(arcs) * z[1:] / calib.left.K[0, 0]
    breaks = np.flatnonzero(step > allowed) + 1
    runs = np.split(np.arange(len(arcs)), breaks)
    best = max(runs, key=len)
    return (arcs[best], xl[best], xr[best]) if len(best) >= 3 else empty
