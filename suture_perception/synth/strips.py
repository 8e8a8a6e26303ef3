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

"""Small test images of one thread stretch on a white drape, with their true centrelines.

- ``pale_cored_strip``: a dyed (red) thread whose core is pale (flattened or lit along its top),
  so across it two dark edges with a nearly white core between them;
- ``loop_top``: a thread arching over a loop's top, where it runs along the image rows, in two
  views whose rows disagree by ``row_offset`` px (a rectification a pixel or two off);
- ``lit_side_strip``: a dyed thread lit along one side, pale there and fully dyed on the shaded side
  (the darkness centroid lies on the shaded side);
- ``tip_rows_apart``: the right view of a thread's free end, shallow to the rows, whose rows lie
  ``row_offset`` px above the left view's (the left tip's row passes beside the right thread's end).

The centreline is analytic; the images are anti-aliased by supersampling.
"""
from __future__ import annotations

import numpy as np

RED = np.array([40.0, 40.0, 200.0])    # BGR of the dyed thread's edges
WHITE = np.array([255.0, 255.0, 255.0])
_SUPER = 4                              # supersampling per axis


def _paint(shape: tuple[int, int], across) -> np.ndarray:
    """BGR uint8 image: each supersample coloured by ``across(x, y)`` -> (thread share 0..1)."""
    h, w = shape
    ys, xs = (np.mgrid[0:h * _SUPER, 0:w * _SUPER] + 0.5) / _SUPER - 0.5
    a = across(xs, ys)
    img = WHITE + a[..., None] * (RED - WHITE)
    img = img.reshape(h, _SUPER, w, _SUPER, 3).mean(axis=(1, 3))
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def pale_cored_strip(width: float = 8.0, core: float = 0.5, angle_deg: float = 30.0,
                     size: tuple[int, int] = (64, 64)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A straight thread ``width`` px wide through the image centre at ``angle_deg`` to the rows; its
    middle ``core`` share of the width is white. Returns (image, a centreline point, unit normal)."""
    h, w = size
    c = np.array([w / 2.0, h / 2.0])
    t = np.radians(angle_deg)
    n = np.array([-np.sin(t), np.cos(t)])

    def across(x, y):
        d = np.abs((x - c[0]) * n[0] + (y - c[1]) * n[1])
        return ((d <= width / 2.0) & (d >= core * width / 2.0)).astype(float)

    return _paint(size, across), c, n


def loop_top(width: float = 4.0, radius: float = 30.0, row_offset: float = 2.0,
             size: tuple[int, int] = (80, 120)) -> tuple[np.ndarray, np.ndarray, float]:
    """The right view of a loop's top: an arc of ``radius`` px whose top centreline row is ``row_offset``
    px above the left view's (``top_row``). Returns (right image, top point of the left view, radius)."""
    h, w = size
    top_left = np.array([w / 2.0, h / 3.0])
    centre = top_left + [0.0, radius - row_offset]  # the right view's arc, its top row_offset higher

    def across(x, y):
        d = np.abs(np.hypot(x - centre[0], y - centre[1]) - radius)
        return ((d <= width / 2.0) & (y <= centre[1])).astype(float)

    return _paint(size, across), top_left, radius


def lit_side_strip(width: float = 6.0, lit: float = 0.8, lit_share: float = 0.5, angle_deg: float = 30.0,
                   size: tuple[int, int] = (64, 64)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A straight thread ``width`` px wide through the image centre at ``angle_deg`` to the rows: fully
    dyed on its shaded side (along ``+normal``), its lit ``lit_share`` of the width (along ``-normal``)
    paled to ``1 - lit`` of the dye. Returns (image, a centreline point, unit normal)."""
    h, w = size
    c = np.array([w / 2.0, h / 2.0])
    t = np.radians(angle_deg)
    n = np.array([-np.sin(t), np.cos(t)])

    def across(x, y):
        d = (x - c[0]) * n[0] + (y - c[1]) * n[1]
        share = np.where(d < (lit_share - 0.5) * width, 1.0 - lit, 1.0)
        return np.where(np.abs(d) <= width / 2.0, share, 0.0)

    return _paint(size, across), c, n


def tip_rows_apart(width: float = 4.0, angle_deg: float = 15.0, row_offset: float = 3.0, disparity: float = 30.0,
                   size: tuple[int, int] = (60, 120)) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The right view of a straight thread's free end: the left view's end at ``tip`` runs from it
    along ``direction`` (``angle_deg`` up from the rows); the right view's is the same thread moved
    ``disparity`` px left and ``row_offset`` px up (rows that disagree). Returns (right image, left tip,
    unit direction, right tip)."""
    h, w = size
    t = np.radians(angle_deg)
    direction = np.array([np.cos(t), -np.sin(t)])
    tip = np.array([disparity + 15.0, 0.6 * h])
    tip_r = tip - [disparity, row_offset]
    n = np.array([-direction[1], direction[0]])

    def across(x, y):
        along = (x - tip_r[0]) * direction[0] + (y - tip_r[1]) * direction[1]
        d = (x - tip_r[0]) * n[0] + (y - tip_r[1]) * n[1]
        return ((np.abs(d) <= width / 2.0) & (along >= 0.0)).astype(float)

    return _paint(size, across), tip, direction, tip_r
