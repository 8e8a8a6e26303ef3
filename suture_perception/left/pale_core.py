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

"""A pale-cored thread read as one thread across its darkness profile.

A dyed thread that is flattened, twisted or lit along its top shows a pale (nearly background)
core between two dark edges: across the thread the darkness profile has two short dark runs with
a gap between them. Taken run by run, a profile centre lands on one edge, up to half the thread's
apparent width off its centre (and a right key point on its epipolar line ``1 / sin`` times that).
The two runs are one thread when neither is as wide as the thread (an edge strip, not a strand of
its own: two strands side by side each show a full width), they are alike (the narrower at least half
the wider, and the fainter's peak darkness above the run threshold at least half the darker's: the
two sides of one core, not a thread beside a faint fibre or shadow), the core is at least as wide as
the narrower edge (a pixel of noise inside a thread is no core) and their outer extent is at most
``span_widths`` thread widths (``ipdic.pale_core_widths``). Scaled with the thread width only.
"""
from __future__ import annotations

import numpy as np


def _run_bounds(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample of each row of ``pos`` (N, M) bool: the first and last index of the True run it is
    in (for False samples: of the run before, resp. after it; -1 / M when there is none)."""
    n, m = pos.shape
    idx = np.broadcast_to(np.arange(m), (n, m))
    starts = pos & ~np.concatenate([np.zeros((n, 1), bool), pos[:, :-1]], axis=1)
    ends = pos & ~np.concatenate([pos[:, 1:], np.zeros((n, 1), bool)], axis=1)
    start = np.maximum.accumulate(np.where(starts, idx, -1), axis=1)
    end = np.minimum.accumulate(np.where(ends, idx, m)[:, ::-1], axis=1)[:, ::-1]
    return start, end


def _run_peaks(pos: np.ndarray, start: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Per sample of ``pos`` (N, M) bool: the largest ``weight`` of the True run it is in (0 off runs);
    ``start``: the first index of each sample's run (``_run_bounds``), with the row a run's label."""
    n, m = pos.shape
    label = np.where(pos, np.arange(n)[:, None] * m + start, -1)
    peaks = np.zeros(n * m)
    np.maximum.at(peaks, label[pos], weight[pos])
    return np.where(pos, peaks[np.maximum(label, 0)], 0.0)


def bridge_pale_cores(pos: np.ndarray, step: float, width: float, span_widths: float,
                      weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``pos`` (N, M): samples across the thread (``step`` px apart) dark enough to be thread;
    ``weight`` (N, M), optional: their darkness above that level (the two edges' peaks must be alike).
    Returns (pos with each pale core between two edge runs filled, mask of the samples of the
    runs so joined). Off when ``span_widths`` <= 0."""
    bridged = np.zeros_like(pos, dtype=bool)
    if span_widths <= 0.0 or pos.size == 0 or width <= 0.0:
        return pos, bridged
    n, m = pos.shape
    start, end = _run_bounds(pos)
    # for a gap sample: the run before it ends at prev_end, the run after it starts at next_start
    idx = np.broadcast_to(np.arange(m), (n, m))
    prev_end = np.maximum.accumulate(np.where(pos, idx, -1), axis=1)
    next_start = np.minimum.accumulate(np.where(pos, idx, m)[:, ::-1], axis=1)[:, ::-1]
    gap = ~pos & (prev_end >= 0) & (next_start < m)
    pe, ns = np.clip(prev_end, 0, m - 1), np.clip(next_start, 0, m - 1)
    first = np.take_along_axis(start, pe, axis=1)   # the run before the gap: first..pe
    last = np.take_along_axis(end, ns, axis=1)      # the run after it: ns..last
    before, after, core = pe - first + 1, last - ns + 1, ns - pe - 1  # samples
    edges = (np.maximum(before, after) * step < width) & (2 * np.minimum(before, after) >= np.maximum(before, after))
    span = (last - first + 1) * step <= span_widths * width
    fill = gap & edges & (core >= np.minimum(before, after)) & span
    if weight is not None and fill.any():
        peaks = _run_peaks(pos, start, weight)
        pb, pa = np.take_along_axis(peaks, pe, axis=1), np.take_along_axis(peaks, ns, axis=1)
        fill &= 2.0 * np.minimum(pb, pa) >= np.maximum(pb, pa)
    if not fill.any():
        return pos, bridged
    out = pos | fill
    # the joined runs: every sample of a run of ``out`` that holds a filled sample
    s2, e2 = _run_bounds(out)
    lab = np.where(out, s2, -1)
    for r in np.flatnonzero(fill.any(axis=1)):
        for s in np.unique(lab[r][fill[r]]):
            bridged[r, s:e2[r, s] + 1] = True
    return out, bridged
