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

"""Key points that follow tight bends (``keypoints.bend_widths``).

The outline walk puts a key point every ``eta_2`` of outline arc; on a hairpin bend tighter than that
spacing, the chord between two consecutive key points cuts across the bend, off the thread (the self-check's
``left_on_thread`` then fails, and the length comes out short). The thread's centreline is sampled densely
along the same walked side (Algorithm 4's mid-points every ``eta_2 / k`` of arc, ``k`` so that the step is
at most a width and a quarter of ``eta_2``). Where the chord between two consecutive key points strays more
than ``bend_widths`` widths from the centreline through the samples between them, the sample farthest from
the chord becomes a key point and both halves are checked again (like Douglas-Peucker, at most ``MAX_DEPTH``
levels). The tolerance scales with the thread width, not pixels. Never inserted: samples within a width of
either end (the tip's cap), samples of an implausible pair width (more than ``PAIR_WIDTHS`` widths: a
junction with clutter), a lone sample off the chord (a glitch of the outline: the distance is the median of
three neighbours), and anything between key points that are not consecutive one-``eta_2`` steps of the walk
(an invalid walk point between: a crossing, a junction) or on the last step to the grasp (Alg. 3's crossings).
The centreline is sampled only when consecutive chords turn enough for such a cut (``may_cut_bends``).

The default, 1.75 widths, is where the chord leaves what the self-check's ``left_on_thread`` counts as on the
thread (a curve sample within half a width plus ``verify.tolerance_px`` of the mask: ``w + 1.5`` px from the
centreline, 1.75 widths for a 2 px thread); closer to the centreline the curve through the key points stays
on the thread. The inserted key points are marked (``KeyPoints.inserted``): their right match is optional
(``stereo.bend_match``), and the walk's own key points are matched as without them.
"""
from __future__ import annotations

import numpy as np

from .grasp import on_edge_batch
from ..geometry.rings import Rings
from ..params import KeypointsConfig

MAX_DEPTH = 3       # recursion levels of the insertion (up to 7 points per key point gap)
PAIR_WIDTHS = 1.5   # a sample's Alg. 4 pair at most this many widths apart (a single thread section)
MAX_INVALID = 0.25  # share of invalid samples between two key points above which nothing is inserted there


def may_cut_bends(pts: list, tip: np.ndarray, grasp: np.ndarray, width: float, kp: KeypointsConfig) -> bool:
    """Whether a step of the walk may cut across a bend (cheap, before sampling the centreline). A chord of
    length ``c`` cutting a circular bend by ``h`` spans a turn of ``4 atan(2 h / c)``; straight chords on either
    side meet it at half that. So a bend cut by more than ``bend_widths`` widths shows as a turn between
    consecutive chords (tip and grasp included) of about ``2 atan(2 h / c)``; half of that is asked."""
    if kp.bend_widths <= 0.0 or not pts:
        return False
    path = np.vstack([np.asarray(tip, float)] + [np.asarray(p, float) for p in pts] + [np.asarray(grasp, float)])
    d = np.diff(path, axis=0)
    c = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    u = d / c[:, None]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0))
    need = np.arctan(2.0 * float(kp.bend_widths) * width / np.maximum(c[:-1], c[1:]))
    return bool(np.any(turn > need))


def centreline_samples(rings: Rings, s: np.ndarray, end_arc: float, width: float, eta: float,
                       kp: KeypointsConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Alg. 4 ("tangent") mid-points, normals and validity (a plausible single-thread pair) along the walked
    outline (arc ``s``) up to ``end_arc``, every ``eta / k`` of arc from there, in walk order; and ``k``."""
    k = max(int(np.ceil(eta / max(min(width, 0.25 * eta), 1.0))), 1)
    arcs = np.arange(1, int(end_arc * k / eta) + 1) * (eta / k)
    arcs = arcs[arcs < end_arc]
    idx = np.minimum(np.searchsorted(s, arcs), len(s) - 1)
    mids, nrm, gaps, ok = on_edge_batch(rings, idx, width, kp)
    return mids, nrm, ok & (gaps <= PAIR_WIDTHS * width), k


def _chord_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of ``points`` (N, 2) to the segment ``a``-``b``."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - a - t[:, None] * ab, axis=1)


def _off_thread(samples: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """How far the chord ``a``-``b`` strays from the centreline through ``samples``: the largest distance of its
    points (1 px apart) to the polyline ``a``, samples, ``b``."""
    n = max(int(np.ceil(float(np.linalg.norm(b - a)))), 2)
    chord = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
    return float(_to_polyline(chord, np.vstack([a, samples, b])).max())


def _to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distances of ``points`` (N, 2) to the polyline ``line`` (M, 2)."""
    a, d = line[:-1], np.diff(line, axis=0)
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("kij,ij->ki", points[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    return np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


def _split(samples: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float, width: float, depth: int) -> list[int]:
    """Indices into ``samples`` (those between key points ``a`` and ``b``, in order) to insert, in order: where
    the chord leaves the centreline by more than ``tol``, the sample farthest from the chord."""
    if depth <= 0 or len(samples) == 0:
        return []
    d = _chord_distance(samples, a, b)
    if d.max() <= tol or _off_thread(samples, a, b) <= tol:  # (samples near the chord: so is the chord to them)
        return []
    if len(d) >= 3:  # a bend is off the chord over several samples; one sample off is an outline glitch
        d = np.median(np.stack([np.r_[d[0], d[:-1]], d, np.r_[d[1:], d[-1]]]), axis=0)
    near_end = (np.linalg.norm(samples - a, axis=1) < width) | (np.linalg.norm(samples - b, axis=1) < width)
    d[near_end] = 0.0
    j = int(np.argmax(d))
    if d[j] <= tol:
        return []
    left = _split(samples[:j], a, samples[j], tol, width, depth - 1)
    right = _split(samples[j + 1:], samples[j], b, tol, width, depth - 1)
    return left + [j] + [j + 1 + r for r in right]


def _positions(points: list, samples: np.ndarray, ok: np.ndarray) -> list[int]:
    """For each key point, in order, the nearest valid sample after the previous key point's (walk order);
    ``len(samples)`` when none is left."""
    pos, last = [], -1
    for p in points:
        cand = np.flatnonzero(ok[last + 1:]) + last + 1
        if len(cand) == 0:
            pos.append(len(samples))
            continue
        last = int(cand[np.argmin(np.linalg.norm(samples[cand] - np.asarray(p, float), axis=1))])
        pos.append(last)
    return pos


def follow_bends(pts: list, normals: list, samples: tuple, tip: np.ndarray, width: float, kp: KeypointsConfig
                 ) -> tuple[list, list]:
    """The walk's key points ``pts``/``normals`` (tip and grasp excluded) with centreline samples
    (``centreline_samples``) inserted where the chord between consecutive key points (the tip included)
    cuts a bend by more than ``bend_widths`` widths. Only between key points that follow each other on the
    walk, one ``eta_2`` step apart (no invalid walk point between: a crossing or a junction, where the samples
    may leave the thread), not on the last step to the grasp (Alg. 3's crossings; the grasp's depth may be
    interpolated from its neighbours) and where at least ``1 - MAX_INVALID`` of the
    samples between are valid."""
    mids, nrm, ok, k = samples
    if kp.bend_widths <= 0.0 or not ok.any():
        return pts, normals
    tol = float(kp.bend_widths) * width
    anchors = [np.asarray(tip, float)] + [np.asarray(p, float) for p in pts]
    pos = [-1] + _positions(pts, mids, ok)
    out_p, out_n = [], []
    for g in range(len(pts)):  # the step from the previous key point (or the tip) to pts[g]
        lo, hi = pos[g] + 1, pos[g + 1]
        if lo < hi <= lo + k + 1 and np.mean(ok[lo:hi]) >= 1.0 - MAX_INVALID:
            sel = lo + np.flatnonzero(ok[lo:hi])
            for j in _split(mids[sel], anchors[g], anchors[g + 1], tol, width, MAX_DEPTH):
                out_p.append(mids[sel[j]])
                out_n.append(nrm[sel[j]])
        out_p.append(pts[g])
        out_n.append(normals[g])
    return out_p, out_n
