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

"""Three-layer contour segmentation (Eq. 1-4, Algorithm 1, layer 3) on hand-made binary patterns."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.left.contour import (LUT_F1, LUT_F2, LUT_KEEP, layer1_local_scanning, local_patch_evaluator,
                                            neighbour_codes, neighbour_count, three_layer_contour, trace_contours)


def _check_criteria(c: np.ndarray) -> None:
    """Both criteria of Sec. II-A: one pixel wide closed curves, every pixel with two 8-neighbours."""
    assert c.any()
    assert set(np.unique(neighbour_count(c)[c > 0])) == {2}
    # one pixel wide: no 2x2 block of contour pixels, no pixel with three 4-neighbours (zigzag corner)
    blocks = c[:-1, :-1] & c[1:, :-1] & c[:-1, 1:] & c[1:, 1:]
    assert not blocks.any()
    # every contour is closed and traced once: traced length == pixel count per component
    n, labels = cv2.connectedComponents(c, connectivity=8)
    traced = trace_contours(c, min_length=1)
    assert len(traced) == n - 1
    assert sum(len(t) for t in traced) == int(c.sum())


def test_layer1_keeps_exactly_pixels_with_a_background_4_neighbour():
    m = np.zeros((9, 9), np.uint8)
    m[2:7, 2:7] = 1
    b = layer1_local_scanning(m)
    expected = m.copy()
    expected[3:6, 3:6] = 0
    np.testing.assert_array_equal(b, expected)


def test_evaluator_definition_2():
    # successive neighbours not adjacent -> 1; a chain of adjacent neighbours -> 0
    assert local_patch_evaluator([(0, -1), (0, 1)]) == 1
    assert local_patch_evaluator([(-1, 0), (0, 1)]) == 0
    assert local_patch_evaluator([(-1, -1), (-1, 0), (-1, 1)]) == 0
    assert local_patch_evaluator([(1, 1)]) == 0          # line end
    assert local_patch_evaluator([]) == 0                # isolated pixel


def test_lookup_tables_match_a_direct_evaluation_of_random_patches():
    rng = np.random.default_rng(1)
    img = (rng.random((40, 40)) < 0.45).astype(np.uint8)
    codes = neighbour_codes(img)
    offs = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
    for r in range(1, 39):
        for c in range(1, 39):
            nb = [(dr, dc) for dr, dc in offs if img[r + dr, c + dc]]
            assert codes[r, c] == sum(1 << k for k, (dr, dc) in enumerate(offs) if img[r + dr, c + dc])
            assert LUT_F1[codes[r, c]] == local_patch_evaluator(sorted(nb))
            # O_2: the patch rotated 90 deg clockwise, scanned row by row
            assert LUT_F2[codes[r, c]] == local_patch_evaluator(sorted((dc, -dr) for dr, dc in nb))


def test_straight_line_interior_is_kept_and_staircase_corner_removed():
    horizontal = 1 << 3 | 1 << 4            # left and right neighbours
    corner = 1 << 1 | 1 << 4                # up and right neighbours (an L corner)
    assert LUT_KEEP[horizontal] == 1
    assert LUT_KEEP[corner] == 0


def test_filled_rectangle_gives_its_closed_one_pixel_outline():
    m = np.zeros((30, 40), np.uint8)
    m[5:25, 8:33] = 1
    c = three_layer_contour(m)
    _check_criteria(c)
    # the outline is the rectangle border with its four corner pixels cut
    border = m - cv2.erode(m, np.ones((3, 3), np.uint8))
    for r, col in [(5, 8), (5, 32), (24, 8), (24, 32)]:
        border[r, col] = 0
    np.testing.assert_array_equal(c, border)


@pytest.mark.parametrize("shape", ["L", "staircase", "disc", "ring"])
def test_shapes_meet_both_criteria(shape):
    m = np.zeros((60, 60), np.uint8)
    if shape == "L":
        m[5:50, 10:16] = 1
        m[44:50, 10:55] = 1
    elif shape == "staircase":
        for k in range(8):
            m[5 + 6 * k:12 + 6 * k, 5 + 6 * k:14 + 6 * k] = 1
    elif shape == "disc":
        cv2.circle(m, (30, 30), 20, 1, -1)
    else:
        cv2.circle(m, (30, 30), 22, 1, -1)
        cv2.circle(m, (30, 30), 12, 0, -1)
    c = three_layer_contour(m)
    _check_criteria(c)
    if shape == "ring":
        assert len(trace_contours(c, 8)) == 2   # outer and inner outline


def test_zigzag_is_straightened_and_spur_removed():
    m = np.zeros((20, 30), np.uint8)
    m[5:15, 5:25] = 1
    m[4, 10] = 1                   # a one-pixel bump on the top side
    m[15:19, 20] = 1               # a spur sticking out of the bottom
    c = three_layer_contour(m)
    _check_criteria(c)
    assert c[17:19, 20].sum() == 0  # spur eaten from its end


@pytest.mark.parametrize("width", [2.0, 3.0, 6.0])
def test_binarised_noisy_thread_outline_meets_criteria(width):
    from left_scene import arc, render
    from suture_perception.left.binarize import binarize
    from suture_perception.params import load_params

    curve = arc()
    img = render(curve, width=width, seed=int(width * 10))
    p = load_params()
    band = binarize(img, p.binarize, p.contour, p.ccic, p.keypoints, curve[0] + [20, 20], curve[1000] + [0, 30])
    c = three_layer_contour(band.mask)
    _check_criteria(c)
    assert len(trace_contours(c, 8)) == 1     # the thread: one closed outline


def test_word_layer1_equals_the_dense_eq_1_2():
    rng = np.random.default_rng(3)
    for shape in ((40, 53), (64, 64), (17, 120)):  # widths not a multiple of 8 too
        m = (cv2.GaussianBlur(rng.random(shape), (5, 5), 0) > 0.5).astype(np.uint8)
        m[0, :] = m[:, -1] = 1                                  # regions touching the image edge
        np.testing.assert_array_equal(three_layer_contour(m, 0), layer1_local_scanning(m))


def _dense_layers_2_3(m: np.ndarray, max_iterations: int) -> np.ndarray:
    """Reference: every pass of layer 2 evaluates every contour pixel of each checkerboard colour."""
    c = layer1_local_scanning(m)
    colour = np.add.outer(np.arange(m.shape[0]), np.arange(m.shape[1])) & 1
    for _ in range(max_iterations):
        removed = 0
        for k in (0, 1):
            drop = (c > 0) & (colour == k) & (LUT_KEEP[neighbour_codes(c)] == 0)
            c[drop] = 0
            removed += int(drop.sum())
        if removed == 0:
            break
    return c


def test_passes_re_evaluating_only_pixels_next_to_a_removal_equal_full_passes():
    rng = np.random.default_rng(5)
    for shape, p in (((40, 53), 0.5), ((33, 70), 0.35), ((25, 31), 0.6)):
        for _ in range(5):
            m = (cv2.GaussianBlur(rng.random(shape), (3, 3), 0) > p).astype(np.uint8)
            for it in (1, 2, 50):
                np.testing.assert_array_equal(three_layer_contour(m, it), _dense_layers_2_3(m, it))


def test_outlines_on_the_image_edge_are_traced_whole():
    m = np.zeros((12, 15), np.uint8)
    m[0:6, 0:7] = 1                 # a block in the corner: two of its sides on the image edge
    c = three_layer_contour(m)
    (outline,) = trace_contours(c, 8)
    assert len(outline) == int(c.sum())
    assert outline[:, 0].min() == 0 and outline[:, 1].min() == 0
