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

"""Three-layer contour segmentation (paper Sec. II-A, Eq. 1-4, Algorithm 1, layer 3 loop).

Layer 1, local scanning (Eq. 1-2): a pixel of the binary image B keeps its value iff the product
of the minimum of its two horizontal neighbours and the minimum of its two vertical neighbours
is 0 (``e^0 = 1``), i.e. iff it has a background 4-neighbour: the rough (8-connected) boundary.

Layer 2, double-channel local patch evaluator (Eq. 3-4, Algorithm 1): the non-zero neighbours
of a contour pixel, taken in scan order, form a sequence. ``f`` is 1 when two successive members
of it are *not* 8-adjacent (their U **or** V coordinates differ by more than 1 - Definition 2;
Algorithm 1 line 5 repeats the U test by mistake), else 0. The two channels scan the patch as it
is (``O_1``) and rotated 90 degrees clockwise (``O_2``). A pixel is removed when
``f(G) * f(G rotated) = 0``: its neighbours form a chain that stays connected without it
(staircase corners, zigzags, spurs, the line ends of open curves).

Vectorised: the 3x3 neighbourhood is an 8-bit code (weights 1, 2, 4, ... 128 in row-major order,
centre excluded); ``f`` of both channels is tabulated once for all 256 codes. The code of each
contour pixel is gathered with numpy indexing on the (sparse) contour pixels only.
Removing neighbours simultaneously could cut the curve, so each pass of layer 2 updates the two
checkerboard colours ((row + col) even, then odd) one after the other; two pixels of one colour
are never 4-adjacent.

Layer 3: repeat layer 2 until no pixel changes (or ``contour.max_iterations``). A pixel's verdict
depends on its 8 neighbours only, so a pass re-evaluates just the pixels next to one removed since
their last evaluation; the others would be kept again (the first pass evaluates all).

Result: every closed outline is one pixel wide, 8-connected, without zigzags; away from junctions
every contour pixel has exactly two 8-neighbours. ``trace_contours`` returns each closed outline
as an ordered pixel list (OpenCV border following on the one-pixel image).
"""
from __future__ import annotations

import cv2
import numpy as np

# row-major neighbour offsets (drow, dcol), centre excluded; bit k has weight 2**k
OFFSETS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])
WEIGHTS = np.array([[1, 2, 4], [8, 0, 16], [32, 64, 128]], dtype=np.float32)


def local_patch_evaluator(neighbours: list[tuple[int, int]]) -> int:
    """Algorithm 1 / Definition 2: ``f`` of a sequence of non-zero neighbour coordinates.

    Returns 1 if two successive elements differ by more than one in U or in V (not 8-adjacent),
    0 otherwise (also for fewer than two neighbours).
    """
    for (r0, c0), (r1, c1) in zip(neighbours[:-1], neighbours[1:]):
        if abs(r1 - r0) > 1 or abs(c1 - c0) > 1:
            return 1
    return 0


def _channel_sequences(code: int) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Non-zero neighbours of ``code`` in scan order of the patch as is (O_1) and rotated 90 deg cw (O_2)."""
    pts = [tuple(OFFSETS[k]) for k in range(8) if code >> k & 1]
    as_is = sorted(pts)                                  # row-major
    # rotating cw maps (r, c) -> (c, -r); row-major scan of the rotated patch
    rotated = sorted((c, -r) for r, c in pts)
    return as_is, rotated


def _build_luts() -> tuple[np.ndarray, np.ndarray]:
    f1 = np.zeros(256, np.uint8)
    f2 = np.zeros(256, np.uint8)
    for code in range(256):
        a, b = _channel_sequences(code)
        f1[code] = local_patch_evaluator(a)
        f2[code] = local_patch_evaluator(b)
    return f1, f2


LUT_F1, LUT_F2 = _build_luts()
#: Eq. 4 per code: 1 = the centre pixel stays
LUT_KEEP = (LUT_F1 * LUT_F2).astype(np.uint8)


def neighbour_codes(img: np.ndarray) -> np.ndarray:
    """8-bit neighbourhood code of every pixel of a 0/1 image (cv2.filter2D with weights 1..128)."""
    return cv2.filter2D(img.astype(np.float32), -1, WEIGHTS, borderType=cv2.BORDER_CONSTANT).astype(np.uint8)


def neighbour_count(img: np.ndarray) -> np.ndarray:
    """Number of non-zero 8-neighbours of each pixel of a 0/1 image."""
    k = np.ones((3, 3), np.float32)
    k[1, 1] = 0
    return cv2.filter2D(img.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT).astype(np.uint8)


def layer1_local_scanning(mask: np.ndarray) -> np.ndarray:
    """Eq. 1-2: keep a pixel of B iff min(horizontal neighbours) * min(vertical neighbours) == 0."""
    b = (mask > 0).astype(np.uint8)
    h_min = cv2.erode(b, np.array([[1, 0, 1]], np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    v_min = cv2.erode(b, np.array([[1], [0], [1]], np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return b & (1 - (h_min & v_min))


def _codes_at(flat: np.ndarray, around: list[int], idx: np.ndarray) -> np.ndarray:
    """Neighbourhood codes at the flat indices ``idx`` of a raveled 0/1 image padded by one pixel
    of zeros, ``around`` the flat offsets of the neighbours in ``OFFSETS`` order."""
    code = np.zeros(idx.shape, np.uint8)
    for k, off in enumerate(around):
        code |= flat.take(idx + off) << k
    return code


def layer2_patch_evaluator(padded: np.ndarray, todo: np.ndarray) -> np.ndarray:
    """One pass of Eq. 4, in two checkerboard sub-passes (in place), over the contour pixels ``todo``.

    ``padded`` is the (C-contiguous) contour image with a one-pixel zero border and an even row
    length; ``todo`` are flat indices in it of the pixels to evaluate (entries no longer set are
    skipped, repeated ones evaluated alike). Returns the pixels to evaluate in the next pass:
    those of the first colour evaluated before a neighbour was removed, and the neighbours of the
    pixels removed here.
    """
    flat, width = padded.reshape(-1), padded.shape[1]
    around = [int(dr) * width + int(dc) for dr, dc in OFFSETS]
    for colour in (0, 1):
        todo = todo[flat[todo] != 0]
        sel = ((todo // width + todo) & 1) == colour  # (row + col) & 1, as the row length is even
        now = todo[sel]
        drop = now[LUT_KEEP[_codes_at(flat, around, now)] == 0]
        todo = todo[~sel]
        if len(drop):
            flat[drop] = 0
            todo = np.concatenate([todo, np.unique(drop[:, None] + np.array(around))])
    return todo


def three_layer_contour(mask: np.ndarray, max_iterations: int = 50) -> np.ndarray:
    """Layers 1-3: one-pixel closed outlines (uint8 0/1) of the regions of ``mask``.

    Layer 1 is evaluated eight pixels at a time, on the 8-byte words of the image holding set
    pixels only (a thread mask fills a few % of its band); equal to ``layer1_local_scanning``.
    """
    b = mask if mask.dtype == np.uint8 else (mask > 0).astype(np.uint8)
    h, w = b.shape
    # zero border of one pixel, the right one widened so that rows are whole 8-byte words
    padded = cv2.copyMakeBorder(b, 1, 1, 1, 1 + (-(w + 2)) % 8, cv2.BORDER_CONSTANT, value=0)
    words = padded.reshape(-1).view("<u8")  # byte j of word i: pixel 8 i + j
    at = np.flatnonzero(words != 0)
    if not len(at):
        return padded[1:h + 1, 1:w + 1]
    row = padded.shape[1] // 8  # words per row
    pix = words[at]
    if pix.view(np.uint8).max() > 1:  # e.g. a 0/255 mask: its set pixels become 1
        pix = (pix.view(np.uint8) != 0).view("<u8")
        words[at] = pix
    # each byte's left / right neighbour: the word shifted by a byte, the byte crossing from the
    # word before / after (the zero border keeps rows apart); up / down: the words a row away
    left = (pix << np.uint64(8)) | (words.take(at - 1) >> np.uint64(56))
    right = (pix >> np.uint64(8)) | (words.take(at + 1) << np.uint64(56))
    inner = pix & left & right & words.take(at - row) & words.take(at + row)
    pix ^= inner  # Eq. 1-2: a pixel without a background 4-neighbour is not on the boundary
    words[at] = pix
    byte = np.flatnonzero(pix.view(np.uint8))
    todo = at[byte >> 3] * 8 + (byte & 7)
    for _ in range(max_iterations):  # layer 3: until the contour set no longer changes
        if not len(todo):
            break
        todo = layer2_patch_evaluator(padded, todo)
    return padded[1:h + 1, 1:w + 1]


def trace_contours(contour_img: np.ndarray, min_length: int) -> list[np.ndarray]:
    """Ordered closed outlines (each (N, 2) int (x, y)) of a one-pixel contour image.

    Border following (cv2.findContours, outer borders only, no approximation) visits each pixel
    of a one-pixel closed curve once, in order; outlines shorter than ``min_length`` pixels
    (``contour.min_outline``: specks) are dropped.
    cv2.findContours pads its own copy of the image with zeros, so outlines on the image edge are whole.
    """
    contours, hierarchy = cv2.findContours(contour_img, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    out = []
    for c, hr in zip(contours, hierarchy[0]):
        if hr[3] < 0 and len(c) >= min_length:
            out.append(c[:, 0, :].astype(np.int64))
    return out
