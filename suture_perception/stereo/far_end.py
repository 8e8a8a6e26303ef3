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

"""The far end of the matched thread: the last key point's partner near the grasp."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..left import ccic as ccic_mod
from ..left.ccic_tip import centreline_tip
from ..geometry import polyline
from ..geometry.calibration import StereoCalibration
from ..params import CcicConfig, IpdicConfig
from .right_tip import RightThread


# ``far_end``: outline arc (px) kept on either side of the far end for ``ccic_tip.centreline_tip``, whose
# width and axis windows reach at most 40 px or 6 widths from the end (a wider thread: whole outline). No
# tuning choice: a bound of centreline_tip's own windows that only saves time (the same end either way)
_END_WINDOW_PX = 64.0


def far_end(closed: np.ndarray, scale: int, ccic: CcicConfig, ipdic: IpdicConfig) -> np.ndarray | None:
    """Centreline end of the thread's other end (where it enters the tissue), original pixels.

    ``closed`` starts at the tip; the other end is the sharpest convex turn (Eq. 5, signed) of
    the outline between ``ipdic.far_end_share`` and 1 - that share of its arc length (30 % .. 70 %),
    moved onto the centreline like the tip (``ccic_tip.centreline_tip``, given only the outline within
    ``_END_WINDOW_PX`` of arc of the turn: it selects the same outline points as on the whole outline -
    barring an arc length that equals one of its window bounds to the last bit - at a fraction of the
    cost on long threads). None when no turn there reaches ``ccic.min_tip_angle``.
    """
    pts = np.asarray(closed, dtype=float)
    s = polyline.arc_length(pts)
    # Eq. 5 needs eta_1 of arc on both sides: evaluate it on the middle part plus that margin only
    reach = 2.0 * ccic.eta_1 + 2.0
    first, last = float(ipdic.far_end_share), 1.0 - float(ipdic.far_end_share)
    lo = int(np.searchsorted(s, first * s[-1] - reach))
    hi = int(np.searchsorted(s, last * s[-1] + reach, side="right"))
    part, s_part = pts[lo:hi], s[lo:hi]
    if len(part) < 3:
        return None
    ang = ccic_mod.angle_change(part, ccic.eta_1, signed=True)
    mid = (s_part > first * s[-1]) & (s_part < last * s[-1]) & np.isfinite(ang)
    if not mid.any():
        return None
    convex = ang * _convex_sign(pts)  # > 0 at convex turns
    j = int(np.flatnonzero(mid)[np.argmax(convex[mid])])
    if np.degrees(convex[j]) < ccic.min_tip_angle:
        return None
    i = lo + j
    w = _END_WINDOW_PX
    if first * s[-1] > 2.0 * w:  # the window does not wrap round the outline's start
        head = int(np.searchsorted(s, s[i] + w, side="right"))
        tail = int(np.searchsorted(s, s[i] - w, side="left"))
        end, width, _ = centreline_tip(np.vstack([pts[i:head], pts[tail:i]]), scale, ccic.tip_offset)
        if 6.0 * width < w - 2.0:
            return end
    end, _, _ = centreline_tip(np.roll(pts, -int(i), axis=0), scale, ccic.tip_offset)
    return end


def _convex_sign(pts: np.ndarray) -> float:
    """+1 if convex turns of this outline have a positive signed ``angle_change``, else -1."""
    x, y = pts[:, 0], pts[:, 1]
    area = x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]
    return 1.0 if area > 0 else -1.0


def far_end_pair(calib: StereoCalibration, left, thread: "RightThread", ccic: CcicConfig, ipdic: IpdicConfig
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Left/right pixels of the thread's far end, ``(2, 2)`` original and ``(2, 2)`` undistorted, if
    both views show it consistently (within ``ipdic.tip_epipolar_px`` of each other's epipolar line),
    else None."""
    if left.band is None:
        return None
    fl = far_end(left.contour, left.band.scale, ccic, ipdic)
    fr = None if fl is None else far_end(thread.contour, thread.band.scale, ccic, ipdic)
    if fr is None:
        return None
    pair_u = np.vstack([calib.left.undistort(fl.reshape(1, 2)), calib.right.undistort(fr.reshape(1, 2))])
    line = calib.epipolar_lines_undistorted(pair_u[:1])[0]
    if abs(line[:2] @ pair_u[1] + line[2]) > ipdic.tip_epipolar_px:
        return None
    return np.array([fl, fr]), pair_u


def _thread_arc(outline: np.ndarray, far_point: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Arc position along the thread (tip = 0) of points near a closed outline starting at the tip.

    Each point takes the arc length of its nearest outline vertex; vertices past the one nearest
    to ``far_point`` (the other side of the thread, walked back) are mapped onto the first side's
    scale. The last entry is ``far_point``'s own position.
    """
    s = polyline.arc_length(outline)
    total = polyline.closed_length(outline, s)
    _, j = cKDTree(outline).query(np.vstack([points, far_point]))
    far_index = j[-1]
    sf = s[far_index]
    return np.where(j <= far_index, s[j], sf * (total - s[j]) / max(total - sf, 1e-9))
