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
level (``keypoints.lit_side_level`` times the binarisation threshold) round the centroid, each edge
where the profile crosses half its height just inside (a sharp dark edge and a faint lit one alike). When that
run ends inside the profile on both sides, is at most ``keypoints.max_width_ratio`` widths wide (the
thread, not a shadow or a neighbour joined to it) and its mid-point lies more than
``keypoints.lit_side_min_offset`` widths from the centroid (a one-sided profile: a symmetric one has
both at the same place), the mid-point between the edges is the centre. Scaled with the width only.
"""
from __future__ import annotations

import numpy as np

from ..params import KeypointsConfig


def _edge(prof: np.ndarray, taus: np.ndarray, outside: np.ndarray, step: int, low: float) -> np.ndarray:
    """Subpixel edge of each profile on one side: from its last sample ``outside`` the run (below
    ``low``), ``step`` (+1 / -1) samples inwards, where the profile crosses half its height two samples
    in (at least ``low``: a sharp dark edge and a faint lit one located alike)."""
    rows, m = np.arange(len(prof)), len(taus)
    i1, i2 = np.clip(outside + step, 0, m - 1), np.clip(outside + 2 * step, 0, m - 1)
    level = np.maximum(low, 0.5 * prof[rows, i2])
    first = prof[rows, i1] >= level  # crossed between the outside sample and the next one in
    a = np.where(first, outside, i1)
    b = np.where(first, i1, i2)
    pa, pb = prof[rows, a], prof[rows, b]
    f = np.clip((level - pa) / np.maximum(pb - pa, 1e-12), 0.0, 1.0)
    return taus[a] + f * (taus[b] - taus[a])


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
    a = _edge(prof, taus, np.clip(lo, 0, m - 1), 1, low)
    b = _edge(prof, taus, np.clip(hi, 0, m - 1), -1, low)
    mid = 0.5 * (a + b)
    ok &= (b - a <= max_widths * width) & (np.abs(mid - shift) > min_offset * width)
    return np.where(ok, mid, shift)
