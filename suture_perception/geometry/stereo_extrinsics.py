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

"""Stereo extrinsics checks for ``geometry.calibration``: the right-from-left ``R, T`` checked (a
rotation matrix or Rodrigues vector, three finite translation values), file rounding removed from
rotations, the baseline of a rectified right projection matrix checked for axis and sign, and the
plausibility limits (tolerance on rectified projections, largest baseline in metres).
"""
from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..errors import InputError
from .camera import CameraModel, _check_rotation


_RECT_TOL = 1e-6         # relative tolerance on rectified projection matrices


_MAX_BASELINE_M = 10.0   # a larger |T| almost surely means millimetres, not metres


def _extrinsics(R: Any, T: Any) -> tuple[np.ndarray, np.ndarray]:
    """Checked right-from-left rotation (3x3 matrix or Rodrigues vector) and translation (3,)."""
    R = np.asarray(R, dtype=float)
    if R.size == 3:  # Rodrigues vector
        R = cv2.Rodrigues(R.reshape(3, 1))[0]
    R = R.reshape(3, 3) if R.size == 9 else R
    _check_rotation(R, "stereo rotation R")
    T = np.asarray(T, dtype=float).reshape(-1)
    if T.size != 3 or not np.all(np.isfinite(T)):
        raise InputError("stereo translation T must be 3 finite values")
    return R, T


def _nearest_rotation(R: np.ndarray) -> np.ndarray:
    """Closest proper rotation to ``R`` (Frobenius norm): removes file rounding."""
    u, _, vt = np.linalg.svd(R)
    Q = u @ vt
    if np.linalg.det(Q) < 0:
        u[:, -1] *= -1
        Q = u @ vt
    return Q


def _rectified_translation(right: CameraModel) -> np.ndarray:
    """``t = Kr^-1 P2[:, 3]`` of the right camera's rectified projection (ROS: ``Tx = -fx' B``):
    along x (a horizontal rig) or y (a vertical one) and negative, the right camera lying at +x
    (+y) of the left in the rectified frame; InputError naming the calibration otherwise."""
    P2 = right.P
    t = np.linalg.solve(P2[:, :3], P2[:, 3])  # P2[:, :3] is upper triangular with fx', fy' > 0
    axis = int(abs(t[1]) > abs(t[0]))  # 0: a horizontal rig (Tx), 1: a vertical one (Ty)
    name = f"right camera {right.name!r}: projection matrix P[{axis},3] = {P2[axis, 3]:g}"
    if abs(t[axis]) < 1e-9:
        raise InputError("right projection matrix has no baseline (P[0,3] = P[1,3] = 0): not a stereo pair")
    if math.hypot(t[1 - axis], t[2]) > 1e-6 * abs(t[axis]) + 1e-9:
        raise InputError("rectified translation is neither along x nor along y: not a rectified stereo pair")
    if t[axis] > 0:
        raise InputError(f"stereo calibration: {name} is positive, the baseline has the wrong sign (it puts the "
                         f"right camera {'left of' if axis == 0 else 'above'} the left one: swapped cameras "
                         f"or a sign error in the calibration; ROS wants {'Tx' if axis == 0 else 'Ty'} = -f' * "
                         "baseline)")
    return t
