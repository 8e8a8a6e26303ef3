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

"""``ThreadOutline``: the thread's outline as edge segments, with fast line intersection tests."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


# below this many edge x line tests the dense test is faster than the pencil search (measured)
_PENCIL_MIN_TESTS = 50_000


class ThreadOutline:
    """The closed outlines bounding one thread region (outer outline, then loop holes), for
    fast line crossings.

    Each outline is oriented so the thread lies on the left of every edge (positive shoelace
    area for the outer outline, negative for holes); a KD-tree over all vertices restricts a
    query to the edges near a point.
    """

    def __init__(self, rings: list[np.ndarray]):
        pts, nxt, start = [], [], 0
        for i, ring in enumerate(rings):
            r = np.asarray(ring, dtype=float)
            x, y = r[:, 0], r[:, 1]
            area = x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]
            if (area > 0) != (i == 0):
                r = r[::-1]
            pts.append(r)
            nxt.append(start + (np.arange(len(r)) + 1) % len(r))
            start += len(r)
        self.points = np.vstack(pts)
        self.next = np.concatenate(nxt)
        self._tree: cKDTree | None = None

    @property
    def tree(self) -> cKDTree:
        """KD-tree over all vertices, built on first use."""
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def centre_crossings(self, line: np.ndarray, centre: np.ndarray, radius: float, max_chord: float) -> np.ndarray:
        """Centreline points where ``line`` (a, b, c; a^2 + b^2 = 1) crosses the thread within
        ``radius`` of ``centre``: midpoints of the chords from an entering to the next leaving
        crossing (the thread is on the left of the edges), chords up to ``max_chord`` long (a
        longer one means the line runs along the thread). ``(M, 2)``, sorted along ``(-b, a)``.
        """
        idx = np.asarray(self.tree.query_ball_point(centre, radius + max_chord), dtype=np.int64)
        if idx.size < 2:
            return np.zeros((0, 2))
        a, b = self.points[idx], self.points[self.next[idx]]
        sa = a @ line[:2] + line[2]
        sb = b @ line[:2] + line[2]
        hit = (sa * sb < 0.0) | ((sa == 0.0) & (sb != 0.0))
        if hit.sum() < 2:
            return np.zeros((0, 2))
        a, b, sa, sb = a[hit], b[hit], sa[hit], sb[hit]
        x = a + (b - a) * (sa / (sa - sb))[:, None]
        d = np.array([-line[1], line[0]])
        e = b - a
        entering = (d[0] * e[:, 1] - d[1] * e[:, 0]) < 0.0
        t = x @ d
        order = np.argsort(t)
        x, t, entering = x[order], t[order], entering[order]
        # pairs: an entering crossing followed directly by a leaving one
        pair = np.flatnonzero(entering[:-1] & ~entering[1:])
        chord = t[pair + 1] - t[pair]
        mid = 0.5 * (x[pair] + x[pair + 1])
        keep = (chord <= max_chord) & (np.linalg.norm(mid - centre, axis=1) <= radius)
        return mid[keep]

    def chords_of_lines(self, lines: np.ndarray, max_chord: float, epipole: np.ndarray | None = None
                        ) -> list[np.ndarray]:
        """``centre_crossings`` for many lines ``(G, 3)`` at once, without the radius limit: for
        each line the midpoints ``(M_k, 2)`` of its chords up to ``max_chord`` long, sorted along
        ``(-b, a)``. Picking from these the ones within ``radius`` of a centre gives exactly
        ``centre_crossings(line, centre, radius, max_chord)`` (both ends of such a chord, and every
        crossing between them, lie within ``radius + max_chord`` of the centre).

        ``epipole`` (homogeneous, optional): a point all the lines pass through (the right epipole
        for epipolar lines, Eq. 8). The crossing edges are then found in ``O(E log G)`` through the
        pencil's parameter (``_pencil_candidates``) instead of testing every edge against every line
        (for large outlines and many lines; the result is the same).
        """
        lines = np.atleast_2d(np.asarray(lines, dtype=float))
        g = len(lines)
        cand = (None if epipole is None or len(self.points) * g < _PENCIL_MIN_TESTS
                else self._pencil_candidates(lines, np.asarray(epipole, dtype=float)))
        if cand is None:  # every edge against every line
            sa = self.points @ lines[:, :2].T + lines[:, 2]          # (E, G)
            sb = sa[self.next]
            edge, li = np.nonzero((sa * sb < 0.0) | ((sa == 0.0) & (sb != 0.0)))
            fa, fb = sa[edge, li], sb[edge, li]
        else:  # the same signed distances as above (same matrix product), for the candidates' vertices
            edge, li = cand
            verts, inv = np.unique(np.concatenate([edge, self.next[edge], [0, 1]]), return_inverse=True)
            s = self.points[verts] @ lines[:, :2].T + lines[:, 2]   # >= 2 rows: the same kernel as (E, G)
            fa, fb = s[inv[:len(edge)], li], s[inv[len(edge):2 * len(edge)], li]
            hit = (fa * fb < 0.0) | ((fa == 0.0) & (fb != 0.0))
            edge, li, fa, fb = edge[hit], li[hit], fa[hit], fb[hit]
        if not len(edge):
            return [np.zeros((0, 2)) for _ in range(g)]
        pa, pb = self.points[edge], self.points[self.next[edge]]
        x = pa + (pb - pa) * (fa / (fa - fb))[:, None]
        d = np.column_stack([-lines[li, 1], lines[li, 0]])
        e = pb - pa
        entering = (d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]) < 0.0
        t = np.einsum("ij,ij->i", x, d)
        order = np.lexsort((t, li))
        x, t, entering, li = x[order], t[order], entering[order], li[order]
        pair = np.flatnonzero(entering[:-1] & ~entering[1:] & (li[:-1] == li[1:]))
        pair = pair[t[pair + 1] - t[pair] <= max_chord]
        mid = 0.5 * (x[pair] + x[pair + 1])
        bounds = np.searchsorted(li[pair], np.arange(g + 1))
        return [mid[bounds[k]:bounds[k + 1]] for k in range(g)]

    def _pencil_candidates(self, lines: np.ndarray, epipole: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(edge, line) index pairs that may cross, for lines through the common point ``epipole``.

        The lines through a point form a pencil ``l = alpha m0 + beta m1``; with ``m1`` a pencil line
        clear of all outline points (``m1 . p > 0``), ``l . p = (m1 . p) (alpha t(p) + beta)`` for
        ``t(p) = (m0 . p) / (m1 . p)``, so an edge ``(a, b)`` crosses exactly the lines whose parameter
        ``-beta / alpha`` lies between ``t(a)`` and ``t(b)``: a binary search over the sorted line
        parameters per vertex. The range is widened by a relative 1e-9 so the exact sign test that
        follows sees every crossing. None when no such ``m1`` exists (use the dense test).
        """
        pts = self.points
        # any point inside gives a valid pencil; column means are much faster than pts.mean(axis=0)
        ref = np.array([pts[:, 0].mean(), pts[:, 1].mean(), 1.0])
        m0 = np.cross(epipole, ref)                       # the pencil line through the centroid
        d = np.array([-m0[1], m0[0]]) / max(np.hypot(m0[0], m0[1]), 1e-300)  # along m0
        m1 = np.array([d[0] * epipole[2], d[1] * epipole[2], -(d @ epipole[:2])])  # through e, normal d
        m0, m1 = m0 / np.linalg.norm(m0), m1 / np.linalg.norm(m1)
        den = pts @ m1[:2] + m1[2]
        if den @ den == 0.0:
            return None
        if den[0] < 0:
            m1, den = -m1, -den
        if den.min() <= 1e-6 * np.abs(den).max():
            return None
        t = (pts @ m0[:2] + m0[2]) / den
        ab = np.linalg.pinv(np.column_stack([m0, m1])) @ lines.T  # (alpha, beta) of every line
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = -ab[1] / ab[0]
        tau = np.where(np.isfinite(tau), tau, np.inf)
        order = np.argsort(tau)
        ts = tau[order]
        tb = t[self.next]
        eps = 1e-9 * (np.abs(t).max() + 1e-12)
        lo = np.searchsorted(ts, np.minimum(t, tb) - eps, side="left")
        hi = np.searchsorted(ts, np.maximum(t, tb) + eps, side="right")
        cross = np.flatnonzero(hi > lo)  # the few edges with candidates
        count = hi[cross] - lo[cross]
        edge = np.repeat(cross, count)
        k = np.repeat(lo[cross] - (np.cumsum(count) - count), count) + np.arange(len(edge))
        return edge, order[k]
