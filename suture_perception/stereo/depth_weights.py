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

"""Weights of the key points' depths for ``reconstruction._smooth_depths``: the soft outlier test along the left
arc (``_depth_weights``) and, with IPdIC's interpolated depths told apart, the test on the measured ones alone
(``_refill``)."""
from __future__ import annotations

import numpy as np


#: ``_depth_weights``: a depth's weight falls from 1 to 0 between these shares of ``outlier_sigma``
_SOFT_BAND = (0.75, 1.25)


def _taper(score: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """A weight from an error ``score`` (sigmas): 1 up to ``lo``, 0 from ``hi`` on, a smooth step between."""
    x = np.clip((np.asarray(score, float) - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def _depth_weights(t: np.ndarray, depth: np.ndarray, sigma: np.ndarray, outlier_sigma: float,
                   refuted=None) -> np.ndarray:
    """Soft weights of the depths (1: a measurement, 0: an outlier, a mismatched right key point).

    Each kept inner point is predicted from its two nearest kept neighbours (linear
    interpolation, or extrapolation next to the ends); the worst prediction error, in units of
    its propagated sigma, is set aside while it exceeds ``0.75 outlier_sigma``, at most a quarter of the
    points, and weighed by ``_taper`` of that error from 3/4 to 5/4 of ``outlier_sigma``: a point's
    influence fades continuously (a hard threshold let a key point moved 0.02 px change a length by 3 %).
    A point set aside predicts none of the others. The two end points (the tip and the grasp, matched where
    the thread ends or was clicked) are never set aside: a linear extrapolation to them from two neighbours
    is no test of a bend in depth there (it dropped well-matched grasps 2-3 mm off).
    ``refuted(i, z)`` (optional) tells whether the right image rules out depth ``z`` for point
    ``i``; a point whose predicted depth it rules out is kept (a lifted stretch sampled once at
    its top looks like a mismatch to its neighbours, but the depth they give it puts its right
    image off the thread) and the next worst is tried.
    """
    n = len(t)
    out = np.zeros(n, dtype=bool)
    weight = np.ones(n)
    kept = np.zeros(n, dtype=bool)  # confirmed by the right image
    for _ in range(n):
        idx = np.flatnonzero(~out)
        if len(idx) < 5:
            break
        i = np.arange(len(idx))
        a = np.clip(i - 1, 0, len(idx) - 3)       # neighbours: (i-1, i+1) inside, (i+1, i+2) / (i-2, i-1) at the ends
        a[0], a[-1] = 1, len(idx) - 3
        b = a + 1
        b[1:-1] = i[1:-1] + 1
        b[-1] = len(idx) - 2
        ta, tb, tt = t[idx[a]], t[idx[b]], t[idx]
        wb = (tt - ta) / (tb - ta)
        wa = 1.0 - wb
        pred = wa * depth[idx[a]] + wb * depth[idx[b]]
        s = np.sqrt(sigma[idx] ** 2 + (wa * sigma[idx[a]]) ** 2 + (wb * sigma[idx[b]]) ** 2)
        score = np.abs(depth[idx] - pred) / s
        score[[0, -1]] = 0.0  # the tip and the grasp: the ends' matches, their neighbours only extrapolate to them
        score[kept[idx]] = 0.0
        worst = int(np.argmax(score))
        if score[worst] <= _SOFT_BAND[0] * outlier_sigma or out.sum() >= n // 4:
            break
        if refuted is not None and refuted(int(idx[worst]), float(pred[worst])):
            kept[idx[worst]] = True
            continue
        out[idx[worst]] = True
        weight[idx[worst]] = _taper(score[worst], *(np.asarray(_SOFT_BAND) * outlier_sigma))
    return weight


def _agree(r: np.ndarray, s: np.ndarray, outlier_sigma: float) -> bool:
    """Whether departures ``r`` (sigmas ``s``) of neighbouring key points from a curve say the same: one
    direction, and each next one within ``outlier_sigma`` of its combined sigma of the one before."""
    same = bool(np.all(r > 0.0) or np.all(r < 0.0))
    return same and bool(np.all(np.abs(np.diff(r)) <= outlier_sigma * np.hypot(s[1:], s[:-1])))


def _refill(t: np.ndarray, depth: np.ndarray, sigma: np.ndarray, outlier_sigma: float, refuted,
            filled: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """IPdIC's interpolated depths (``filled``: ``depth_filled``) following the measured depths' outliers, and the
    weights of all the depths (None: too few measured ones, ``_smooth_depths`` tests them all as before).

    An inner filled depth is IPdIC's interpolation between its measured neighbours, no measurement: next to a
    mismatched key point it follows the mismatch, which then looks confirmed by its neighbours (a stretch along
    the epipolar lines and one wrong crossing after it: a detour in depth, the length 7-9 % too long). So the
    outlier test (``_depth_weights``) runs on the measured depths alone (the tip and the grasp among them), and
    each filled depth moves by the change the test makes to the measured ones around it (``1 - w`` of the way
    from a set-aside depth to its kept neighbours' interpolation), interpolated along the left arc and held
    beyond the outermost: IPdIC's interpolation from the corrected depths. The filled depths weigh 1."""
    measured = ~np.asarray(filled, bool)
    measured[[0, -1]] = True
    idx = np.flatnonzero(measured)
    if measured.all() or len(idx) < 5:
        return depth, None
    tm = t[idx]
    w = np.ones(len(t))
    w[idx] = _depth_weights(tm, depth[idx], sigma[idx], outlier_sigma,
                            None if refuted is None else lambda i, z: refuted(int(idx[i]), z))
    out = w[idx] < 1.0
    if not out.any():
        return depth, w
    delta = np.zeros(len(idx))
    delta[out] = (1.0 - w[idx][out]) * (np.interp(tm[out], tm[~out], depth[idx][~out]) - depth[idx][out])
    return np.where(measured, depth, depth + np.interp(t, tm, delta)), w
