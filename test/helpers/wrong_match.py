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

"""Right images that make a wrong match: the right thread cut, or moved along the epipolar line past a
glint (the left image untouched). For the self-check tests (``suture_perception.stereo.verify``)."""
from __future__ import annotations

import cv2
import numpy as np


def _stretch(truth: dict, frac: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The right centreline up to the grasp, its arc length and the index at ``frac`` of it."""
    uv = np.asarray(truth["centreline_right"], float)[: int(truth["grasp_index"]) + 1]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    return uv, s, int(np.clip(np.searchsorted(s, frac * s[-1]), 1, len(uv) - 2))


def _thread_mask(shape, uv: np.ndarray, width: float) -> np.ndarray:
    mask = np.zeros(shape[:2], np.uint8)
    cv2.polylines(mask, [np.round(uv * 16).astype(np.int32).reshape(-1, 1, 2)], False, 1,
                  int(np.ceil(2.2 * width)), cv2.LINE_AA, 4)
    return mask


def cut_right(scene, frac: float = 0.8, widths: float = 3.0) -> np.ndarray:
    """The right image with ``widths`` thread widths of the thread, at ``frac`` of its arc from the
    tip to the grasp, replaced by the background around it."""
    w = float(scene.truth["thread_width_px"])
    uv, s, i = _stretch(scene.truth, frac)
    mask = _thread_mask(scene.right.shape, uv[np.abs(s - s[i]) <= 0.5 * widths * w], w)
    return cv2.inpaint(scene.right, mask, 3, cv2.INPAINT_TELEA)


def shifted_past_glint(scene, frac: float = 0.6, shift_px: float = 12.0) -> np.ndarray:
    """The right image with the thread beyond ``frac`` of its arc moved ``shift_px`` along the rows
    (the epipolar direction of the horizontal synthetic rig) and a glint painted across the break."""
    truth = scene.truth
    w = float(truth["thread_width_px"])
    uv, s, i = _stretch(truth, frac)
    beyond = _thread_mask(scene.right.shape, np.asarray(truth["centreline_right"], float)[i:], w)
    out = cv2.inpaint(scene.right, beyond, 3, cv2.INPAINT_TELEA)
    h, width = beyond.shape
    move = np.float32([[1, 0, shift_px], [0, 1, 0]])
    moved = cv2.warpAffine(scene.right, move, (width, h))
    sel = cv2.warpAffine(beyond, move, (width, h)).astype(bool)
    out[sel] = moved[sel]
    glint = _thread_mask(scene.right.shape, uv[np.abs(s - s[i]) <= w], 0.6 * w).astype(bool)
    out[glint] = (0.15 * out[glint] + 0.85 * 245).astype(np.uint8)
    return out
