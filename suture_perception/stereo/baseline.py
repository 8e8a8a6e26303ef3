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

"""Baseline stereo matcher: epipolar line x right-thread centreline (comparison for IPdIC).

The classic approach the paper improves on: every left key point's epipolar line (Eq. 8,
in undistorted right pixels) is intersected with the right thread; where the line crosses
the thread it enters and leaves the thread's closed contour, and the midpoint of that
chord lies on the centreline. When the line crosses the thread several times, the
crossing nearest to the previous key point's disparity wins, if it is within
``max_chord_widths`` thread widths of it (disparity continuity); otherwise the key point
stays unmatched. Starts from the matched tip.

IPdIC reuses ``geometry.outline.ThreadOutline.centre_crossings`` and ``geometry.camera.distort``, so the
two matchers share one implementation of that geometry.
"""
from __future__ import annotations

import numpy as np

from ..geometry.calibration import StereoCalibration
from ..geometry.camera import distort
from ..errors import NotFoundError
from ..geometry.outline import ThreadOutline


def distort_right(calib: StereoCalibration, uv_ideal: np.ndarray) -> np.ndarray:
    """Undistorted right pixels -> original right pixels."""
    return distort(calib.right, uv_ideal)


def match_baseline(
    calib: StereoCalibration,
    keypoints_left: np.ndarray,
    right_rings: list[np.ndarray],
    tip_right: np.ndarray,
    thread_width: float,
    max_chord_widths: float,
) -> np.ndarray:
    """Right key points ``(G, 2)`` (original pixels) for ``keypoints_left`` (tip first).

    ``right_rings`` are the right thread's closed outline and its holes (original pixels),
    ``tip_right`` its matched tip, ``max_chord_widths`` ``ipdic.max_chord_widths``. Key points whose
    epipolar line misses the thread are NaN. Raises ``NotFoundError`` when the last (grasp) key point cannot be matched.
    """
    kl = np.asarray(keypoints_left, dtype=float)
    lines = np.atleast_2d(calib.epipolar_line(kl))
    rings_u = [calib.right.undistort(np.asarray(q, dtype=float)) for q in right_rings]
    kl_u = calib.left.undistort(kl)
    out_u = np.full_like(kl_u, np.nan)
    out_u[0] = calib.right.undistort(np.asarray(tip_right, dtype=float).reshape(1, 2))[0]
    disparity = out_u[0] - kl_u[0]
    max_chord = max_chord_widths * max(float(thread_width), 1.0)
    outline = ThreadOutline(rings_u)
    for k in range(1, len(kl)):
        predicted = kl_u[k] + disparity
        # disparity continuity: only crossings within max_chord of the previous disparity
        crossings = outline.centre_crossings(lines[k], predicted, max_chord, max_chord)
        if not len(crossings):
            continue
        best = crossings[np.argmin(np.linalg.norm(crossings - predicted, axis=1))]
        out_u[k] = best
        disparity = best - kl_u[k]
    if not np.all(np.isfinite(out_u[-1])):
        raise NotFoundError("baseline matcher: the grasp point's epipolar line misses the right thread")
    out = np.full_like(out_u, np.nan)
    ok = np.all(np.isfinite(out_u), axis=1)
    out[ok] = distort_right(calib, out_u[ok])
    out[0] = np.asarray(tip_right, dtype=float)
    return out
