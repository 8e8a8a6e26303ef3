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

"""A thread lit along one side centred on its extent, not on its darkness.

Light falling on one side of a round thread makes that side pale: across the thread the darkness
profile is high on the shaded side and low (yet above the background) on the lit one, and its
centroid lies on the shaded side, up to half a width off the thread's centre. The thread's two
edges are still where the profile rises out of the background: the run of samples above a low
level (``keypoints.lit_side_level`` times the binarisation threshold) round the centroid. When that
run ends inside the profile on both sides, is at most ``keypoints.max_width_ratio`` widths wide (the
thread, not a shadow or a neighbour joined to it) and its mid-point lies more than
``keypoints.lit_side_min_offset`` widths from the centroid (a one-sided profile: a symmetric one has
both at the same place), the mid-point between the edges is the centre. Scaled with the width only.
"""
from __future__ import annotations

import numpy as np

from ..params import KeypointsConfig


def _edge(prof: np.ndarray, taus: np.ndarray, inside: np.ndarray, outside: np.ndarray, level: float) -> np.ndarray:
    """Subpixel position where each profile crosses ``level`` between samples ``inside`` and ``outside``."""
    rows = np.arange(len(prof))
    a, b = prof[rows, inside], prof[rows, outside]
    f = np.clip((a - level) / np.maximum(a - b, 1e-12), 0.0, 1.0)
    return taus[inside] + f * (taus[outside] - taus[inside])


def extent_centres(prof: np.ndarray, taus: np.ndarray, shift: np.ndarray, width: float, threshold: float,
                   cfg: KeypointsConfig) -> np.ndarray:
    """``shift`` (N,): the darkness centroids of the profiles ``prof`` (N, M) sampled at ``taus`` (M,)
    across the thread; returns them with the lit-sided ones replaced by their extent's mid-point
    (``cfg.lit_side_level``, ``lit_side_min_offset``; at most ``max_width_ratio`` widths). Off when
    ``lit_side_level`` <= 0."""
    level, min_offset, max_widths = cfg.lit_side_level, cfg.lit_side_min_offset, cfg.max_width_ratio
    if level <= 0.0 or len(prof) == 0:
        return shift
    low = level * threshold
    above = prof > low
    m = len(taus)
    c = np.clip(np.searchsorted(taus, shift), 0, m - 1)
    idx = np.broadcast_to(np.arange(m), prof.shape)
    below = ~above
    # the last sample below the level before the centroid, the first one after it
    lo = np.where(below & (idx < c[:, None]), idx, -1).max(axis=1)
    hi = np.where(below & (idx > c[:, None]), idx, m).min(axis=1)
    rows = np.arange(len(prof))
    ok = above[rows, c] & (lo >= 0) & (hi < m)
    lo_c, hi_c = np.clip(lo, 0, m - 2), np.clip(hi, 1, m - 1)
    a = _edge(prof, taus, lo_c + 1, lo_c, low)
    b = _edge(prof, taus, hi_c - 1, hi_c, low)
    mid = 0.5 * (a + b)
    ok &= (b - a <= max_widths * width) & (np.abs(mid - shift) > min_offset * width)
    return np.where(ok, mid, shift)
