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

"""The centreline tracer: follows the thread between its contour sides from the tip to the grasp."""
from __future__ import annotations

import math

import numpy as np

from scipy.spatial import cKDTree

from ..geometry.polyline import arc_length
from ..geometry.rings import Rings, _perp


class _Sections:
    """Cross-sections for the tracer: the outline segments near the trace head (those starting in
    a disc round it), fetched again only when the head has moved so far that a segment crossing a
    section within ``reach`` of it could lie outside the fetched disc (its start point farther
    than the reach plus the longest outline segment from the head). A new disc is centred ahead
    of the head along its heading, within that bound: the head stays inside it for longer.

    A section costs a fixed handful of array operations: one matrix product gives the signed
    distances of all fetched segment ends from the section line, and the segments whose ends it
    puts on both sides of the line (within ``slack``, far above the product's rounding error)
    are the candidates. Only for these are the distances computed again, term by term in Python
    floats (``n0 y - n1 x - c``), and these decide which of them cross and where."""

    def __init__(self, rings: Rings, radius: float):
        self.rings, self.radius = rings, float(radius)
        self.centre = (math.inf, math.inf)
        self.margin = self.radius - rings.longest_segment - 2.0
        self.line = np.empty(3)  # (n0, -n1, -c) of the current section line n0 y - n1 x - c = 0
        # for a crossing (exact distances of opposite signs, or zero) the product's distances,
        # each within 1e-6 px of the exact one and none beyond two radii and a segment (the head
        # lies in the disc), multiply to at most this
        self.slack = 1e-6 * (2.0 * self.radius + rings.longest_segment + 1.0)

    def _fetch(self, cx: float, cy: float) -> None:
        self.centre = (cx, cy)
        ends = self.rings.segments
        d = ends[0] - cx  # squared distances of all segment starts (cheaper here than a tree query)
        d *= d
        e = ends[2] - cy
        e *= e
        d += e
        idx = (d <= self.radius * self.radius).nonzero()[0]
        m = len(idx)
        self.ends = ends.take(idx, 1)  # rows x_a, x_b, y_a, y_b
        # columns: the ends a then b as (y, x, 1), for the product with ``line``
        self.coords = np.ones((3, 2 * m))
        self.coords[0] = self.ends[2:4].reshape(-1)
        self.coords[1] = self.ends[0:2].reshape(-1)
        self.h = np.empty(2 * m)
        self.ha, self.hb = self.h[:m], self.h[m:]
        self.prod, self.hit = np.empty(m), np.empty(m, bool)

    def __call__(self, qx: float, qy: float, n0: float, n1: float, reach: float
                 ) -> tuple[float | None, float | None]:
        """Signed positions of the outline crossings of the line ``q + t n`` nearest to ``q`` on
        either side within ``reach`` (None for a side without one; ``line_crossings`` reduced
        to what the tracer needs)."""
        allowed = self.margin - reach  # farthest the head may be from the disc's centre
        if math.hypot(qx - self.centre[0], qy - self.centre[1]) > allowed:
            lead = 0.8 * max(allowed, 0.0)  # the new centre, ahead along the heading (n1, -n0)
            self._fetch(qx + lead * n1, qy - lead * n0)
        c = n0 * qy - n1 * qx
        line = self.line
        line[0], line[1], line[2] = n0, -n1, -c
        np.dot(line, self.coords, self.h)
        np.less_equal(np.multiply(self.ha, self.hb, self.prod), self.slack, self.hit)
        lo, hi = -reach, reach
        neg, pos = None, None
        # the candidates in Python floats: signed distances n0 y - n1 x - c, a crossing where
        # their product is not positive, then its position along the line
        for ax, bx, ay, by in self.ends.take(self.hit.nonzero()[0], 1).T.tolist():
            fa = ay * n0 - ax * n1 - c
            fb = by * n0 - bx * n1 - c
            if fa * fb > 0:
                continue
            f = 0.0 if fa == fb else fa / (fa - fb)
            x = ax + f * (bx - ax) - qx
            y = ay + f * (by - ay) - qy
            t = x * n0 + y * n1
            if lo <= t < 0 and (neg is None or t > neg):
                neg = t
            elif 0 < t <= hi and (pos is None or t < pos):
                pos = t
        return neg, pos


class _PastCentres:
    """The tracer's centres older than its recent steps, in a uniform grid of ``cell`` px: the
    loop test (does a new centre come within ``r`` of a stretch traced before?) looks at the few
    centres in the cells around it instead of measuring the distance to every earlier centre.

    Between two loop tests the tracer steps back at most two centres (fewer than its recent
    steps), so it never rewrites a centre while it is held."""

    def __init__(self, pts: list, cell: float):
        self.pts, self.cell = pts, float(cell)  # the tracer's list of centres (read, not copied)
        self.grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
        self.keys: list[tuple[int, int]] = []  # cell of each held centre, in order

    def hold(self, n: int) -> None:
        """Hold exactly the centres ``0 .. n - 1`` (the tracer may step back and overwrite later ones)."""
        grid, keys, g = self.grid, self.keys, self.cell
        while len(keys) > n:
            grid[keys.pop()].pop()  # a cell's centres are appended in order: its last is the latest
        while len(keys) < n:
            x, y = self.pts[len(keys)]
            key = (math.floor(x / g), math.floor(y / g))
            grid.setdefault(key, []).append((x, y))
            keys.append(key)

    def clear_of(self, cx: float, cy: float, r: float) -> bool:
        """No held centre within ``r`` of ``(cx, cy)`` (squared distances compared with ``r * r``)."""
        g, rr, m = self.cell, r * r, r * (1.0 + 1e-9) + 1e-9  # cells reaching a hair beyond r
        get = self.grid.get
        for i in range(math.floor((cx - m) / g), math.floor((cx + m) / g) + 1):
            for j in range(math.floor((cy - m) / g), math.floor((cy + m) / g) + 1):
                for x, y in get((i, j), ()):
                    x -= cx
                    y -= cy
                    if x * x + y * y <= rr:
                        return False
        return True


def trace_centreline(rings: Rings, start: np.ndarray, direction: np.ndarray, width: float, bridge_widths: float,
                     stop: np.ndarray | None = None, max_length: float = 1e5, one_sided: bool = True,
                     curved: bool = True, step_widths: float = 1.0, bridge_turn: float = 0.5
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Follow the thread's centreline from ``start`` along ``direction`` through self-crossings.

    Every step of ``step_widths`` widths predicts the next centre with the recent curvature
    (``curved``; else straight), then centres it on the cross-section orthogonal to the heading:
    the outline crossings nearest to the prediction on either side (an Alg. 4 pair). A pair
    0.6-1.4 running widths apart and centred within 0.4 width is a single thread: position,
    heading, curvature and width follow it. With ``one_sided``, a section with only one edge at
    its expected half-width offset (the other replaced by a crossing strand's rim) keeps the
    heading and shifts by at most 0.2 width. A centre on a stretch traced before (the loop's
    first pass) does not count (``_probe``). Otherwise the prediction is retried straight, then
    the step is bridged (turning by ``bridge_turn`` times the recent turn per step; where it
    starts: ``_rewind``) for at most ``bridge_widths`` widths (``keypoints.trace_bridge_widths``: a
    shallow crossing with a wider, lifted strand is that long), so the trace goes straight on
    through a crossing; beyond that the thread has ended and the bridged tail is dropped. The first
    single-thread section after a bridge moves the centre onto the thread but keeps the bridge's
    heading and turn (``_take``); unless the next step finds the thread too, it was the other
    strand's rims and the bridge goes on from before it. With ``stop`` the trace ends where it
    passes within 1.5 widths of it. Returns (points (N, 2), unit headings (N, 2), reached ``stop``).
    """
    step = max(step_widths * float(width), 2.5 * step_widths)
    blind_max = max(int(np.ceil(bridge_widths * width / step)), 3)
    recent = blind_max + 4  # steps behind the head that may lie within a width of it
    px, py = (float(v) for v in start)
    gx, gy = (float(v) for v in stop) if stop is not None else (0.0, 0.0)  # Python floats: cheaper per step
    dx, dy = (float(v) for v in np.asarray(direction, float) / max(np.linalg.norm(direction), 1e-12))
    cap = int(max_length / (0.25 * step)) + 4  # a bound on the steps
    # per step: centre, heading, on the thread (not bridged), turn; Python lists, cheaper per item
    pts, heads, seen, turns = [None] * cap, [None] * cap, [False] * cap, [0.0] * cap
    pts[0], heads[0], seen[0], k = (px, py), (dx, dy), True, 1
    past = _PastCentres(pts, 2.0 * max(float(width), 1.0))
    w_run, turn, blind, length, reached, recaptured = float(width), 0.0, 0, 0.0, False, 0
    section = _Sections(rings, 10.0 * max(width, 2.5) + 4.0)
    while length < max_length and k < cap - 1:
        ok, both, mid, qx, qy, ex, ey, a, b = _probe(section, past, (px, py, dx, dy), turn, step, w_run,
                                                     blind, one_sided, k - recent)
        if ok:
            cx, cy, nx, ny, turn, w_run, blind, recaptured = _take(
                both, blind, mid, (qx, qy, ex, ey), a, b, (px, py, dx, dy), turn, w_run, curved)
        else:  # bridge half-way between the curved and the straight prediction
            k, length, px, py, dx, dy, turn, blind, recaptured = _rewind(
                pts, heads, turns, seen, k, length, step, (px, py, dx, dy), turn, blind, recaptured)
            cx, cy, nx, ny = _ahead(px, py, dx, dy, bridge_turn * turn, step)
            blind += 1
            if blind > blind_max:
                break
        length += math.hypot(cx - px, cy - py)
        reached = stop is not None and _passes(px, py, cx, cy, gx, gy, 1.5 * w_run)
        if reached:
            pts[k], heads[k], seen[k] = (gx, gy), (nx, ny), True
            k += 1
            break
        px, py, dx, dy = cx, cy, nx, ny
        pts[k], heads[k], seen[k], turns[k] = (px, py), (dx, dy), ok, turn
        k += 1
    return _without_bridged_tail(pts, heads, seen, k, reached)


def _without_bridged_tail(pts, heads, seen, k, reached):
    """The trace's first ``k`` centres and headings as arrays, without the bridged run past the
    thread's end (the centres after the last one seen on the thread), and ``reached``."""
    last = k - 1
    while last > 0 and not seen[last]:  # the bridged run past the thread's end
        last -= 1
    return np.array(pts[:last + 1], dtype=float), np.array(heads[:last + 1], dtype=float), reached


def _probe(section, past, head, turn, step, w_run, blind, one_sided, hold_to):
    """One step's cross-section: the curved prediction, else straight, else half-way.

    While bridging (``blind``), a section meeting a single edge within a width of the prediction
    (the bridge drifted off beside a curving thread) is taken again half a width beyond that edge.
    Returns (ok, both edges, centre offset, prediction and heading (qx, qy, ex, ey), edges a, b)
    of the first accepted section (one_sided: a single edge at its half-width offset will do;
    hold_to > 0: a centre on the past trace up to that step is refused), else of the last tried.
    """
    px, py, dx, dy = head
    ok = False
    for tr in dict.fromkeys((turn, 0.0, 0.5 * turn)):  # curved on, else straight through
        qx, qy, ex, ey = _ahead(px, py, dx, dy, tr, step)
        a, b = section(qx, qy, -ey, ex, 2.0 * w_run)
        centred = 1.6 if blind else 0.8  # after a bridge: its drift
        if blind and (a is None) != (b is None) and abs(a if b is None else b) <= w_run:
            # a bridge drifting off beside the thread: its one edge in reach is the near rim,
            # the thread lies half a width beyond it (a section there must find both rims)
            t = a - 0.5 * w_run if b is None else b + 0.5 * w_run
            qx, qy = qx - t * ey, qy + t * ex
            a, b = section(qx, qy, -ey, ex, 2.0 * w_run)
            centred = 0.8  # aimed at the centre: no drift to allow for
        tol = 0.25 * w_run + 0.6 + (0.5 * w_run if blind else 0.0)  # after a bridge: its drift
        ok_a = a is not None and abs(a + 0.5 * w_run) <= tol
        ok_b = b is not None and abs(b - 0.5 * w_run) <= tol
        both = (a is not None and b is not None and 0.6 * w_run <= b - a <= 1.4 * w_run
                and abs(a + b) <= centred * w_run)  # centred within 0.4 (0.8) w
        # one edge where the other strand's outline replaced the second: centre from that edge
        ok = both or (one_sided and (ok_a or ok_b) and not blind)
        mid = 0.5 * (a + b) if both else (a + 0.5 * w_run if ok_a else (b - 0.5 * w_run if ok_b else 0.0))
        if ok and hold_to > 0:  # not back onto a strand already traced (the loop)
            past.hold(hold_to)
            ok = past.clear_of(qx - mid * ey, qy + mid * ex, w_run)
        if ok:
            break
    return ok, both, mid, qx, qy, ex, ey, a, b


def _take(both, blind, mid, probe, a, b, head, turn, w_run, curved):
    """The next centre and heading from an accepted section (returns cx, cy, nx, ny, turn, w_run, blind,
    recaptured): one edge only holds the heading, a recapture after a bridge keeps it too."""
    qx, qy, ex, ey = probe
    px, py, dx, dy = head
    if not both:  # one edge only (a crossing's rim): hold the heading, shift at most 0.2 w
        mid = min(max(mid, -0.2 * w_run), 0.2 * w_run)
        cx, cy, nx, ny, recaptured = qx - mid * ey, qy + mid * ex, ex, ey, 0
    elif blind:  # recaptured after a bridge: its lateral drift is corrected, the heading kept
        cx, cy, nx, ny = qx - mid * ey, qy + mid * ex, ex, ey
        w_run = 0.9 * w_run + 0.1 * (b - a)
        blind, recaptured = 0, blind
    else:
        cx, cy = qx - mid * ey, qy + mid * ex
        nx, ny = cx - px, cy - py
        nn = max(math.hypot(nx, ny), 1e-12)
        nx, ny = nx / nn, ny / nn
        if not curved:
            turn = 0.0
        else:
            turn = 0.6 * turn + 0.4 * math.atan2(dx * ny - dy * nx, dx * nx + dy * ny)
        w_run, recaptured = 0.9 * w_run + 0.1 * (b - a), 0
    return cx, cy, nx, ny, turn, w_run, blind, recaptured


def _rewind(pts, heads, turns, seen, k, length, step, head, turn, blind, recaptured):
    """Where a bridge starts: before an unconfirmed recapture, or two steps back on entering a
    crossing (their sections may already lean towards the other strand; only when both are centres
    on the thread, not right after a bridge) along the chord of the four steps before.
    Returns (k, length, px, py, dx, dy, turn, blind, recaptured)."""
    px, py, dx, dy = head
    if recaptured:  # the recapture just before is not confirmed: the bridge goes on from before it
        k -= 1
        length = max(length - step, 0.0)
        px, py = pts[k - 1]
        dx, dy = heads[k - 1]
        blind, recaptured = recaptured, 0
    elif blind == 0 and k > 3 and seen[k - 2]:  # entering a crossing: the last two centres may lean
        k -= 2
        length = max(length - 2.0 * step, 0.0)
        px, py = pts[k - 1]
        m = min(4, k - 1)
        hx, hy = pts[k - 1][0] - pts[k - 1 - m][0], pts[k - 1][1] - pts[k - 1 - m][1]
        hn = max(math.hypot(hx, hy), 1e-12)
        dx, dy, turn = hx / hn, hy / hn, turns[k - 1]
    return k, length, px, py, dx, dy, turn, blind, recaptured


def _ahead(px, py, dx, dy, turn, step):
    """The point one ``step`` ahead of (px, py) along (dx, dy) turned by ``turn``, and that heading."""
    c, sn = math.cos(turn), math.sin(turn)
    ex, ey = c * dx - sn * dy, sn * dx + c * dy
    return px + step * ex, py + step * ey, ex, ey


def _passes(px, py, cx, cy, gx, gy, reach):
    """Whether the step from (px, py) to (cx, cy) passes within ``reach`` of (gx, gy)."""
    sx, sy = cx - px, cy - py
    f = min(max(((gx - px) * sx + (gy - py) * sy) / max(sx * sx + sy * sy, 1e-12), 0.0), 1.0)
    return math.hypot(px + f * sx - gx, py + f * sy - gy) < reach


def _resample(points: np.ndarray, heads: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` px of arc along a traced polyline (its first point excluded)."""
    s = arc_length(points)
    at = np.arange(spacing, s[-1] - 0.5 * spacing, spacing) if s[-1] > spacing else np.zeros(0)
    j = np.clip(np.searchsorted(s, at), 1, len(points) - 1)
    f = ((at - s[j - 1]) / np.maximum(s[j] - s[j - 1], 1e-12))[:, None]
    pts = points[j - 1] + f * (points[j] - points[j - 1])
    h = heads[j]
    nrm = np.stack([-h[:, 1], h[:, 0]], 1) if len(h) else np.zeros((0, 2))
    return pts, nrm


def _within(tree: cKDTree, pts: np.ndarray, r: float, stride: int = 4) -> np.ndarray:
    """``np.isfinite(tree.query(pts, distance_upper_bound=r)[0])``, the points of ``pts`` closer
    than ``r`` to the tree's, for outline points (neighbours in ``pts`` lie close together) with
    about one query in ``stride``: by the triangle inequality a point is within ``r`` when the
    sample before it is closer than ``r`` by more than their distance, beyond ``r`` when farther
    by more; only the points in between (margins far above the rounding) are queried as before,
    so the mask is the same."""
    if len(pts) == 0:
        return np.zeros(0, bool)
    sample = np.arange(len(pts)) // stride * stride
    gap = np.linalg.norm(pts - pts[sample], axis=1)
    dist = tree.query(pts[::stride], distance_upper_bound=r + float(gap.max()) + 1.0)[0][sample // stride]
    margin = 1e-9 * (r + 1.0)
    near = dist + gap < r - margin
    unsure = np.flatnonzero(~near & (dist - gap <= r + margin))
    if len(unsure):
        near[unsure] = np.isfinite(tree.query(pts[unsure], distance_upper_bound=r)[0])
    return near


def _traced_sets(rings: Rings, tip: np.ndarray, into: np.ndarray, grasp: np.ndarray, width: float, eta: float,
                 max_length: float, min_length: float, bridge_widths: float):
    """(points, normals) tip->grasp and grasp->end along the traced centreline, or None.

    The trace is run in six variants (``trace_centreline``: with one-edge sections and the
    curvature prediction; without one-edge sections; with straight predictions; with half-width
    steps; bridging a crossing along the full recent turn, for a small loop whose strand leaves
    the crossing still curving; straight predictions in half-width steps, for a strand that bends
    within a shallow crossing: the finer steps recapture it before a straight bridge leaves it),
    since which one gets through a given crossing differs;
    of the traces that reach the grasp at least ``min_length`` px of arc from the tip (a grasp
    at the crossing is also passed at its other strand, before the loop) and whose centreline
    (tip -> grasp -> end) passes within ``w + 1`` px (half a width + tolerance) of at least
    90 % of the points of the loops' inner outlines (the holes; a trace that turned onto the
    other strand at a crossing leaves the loop uncovered), the one passing near the most outline
    points of all wins (the first passing near 98 % of them ends the search). None when no trace
    qualifies (the caller walks the outline instead). ``bridge_widths``: ``trace_centreline``'s.
    """
    best, best_cover = None, 0.0
    for one_sided, curved, sw, bt in ((True, True, 1.0, 0.5), (False, True, 1.0, 0.5), (True, False, 1.0, 0.5),
                                      (True, True, 0.5, 0.5), (True, True, 1.0, 1.0), (True, False, 0.5, 0.5)):
        tr, hd, reached = trace_centreline(rings, tip, into, width, bridge_widths, stop=grasp, max_length=max_length,
                                           one_sided=one_sided, curved=curved, step_widths=sw, bridge_turn=bt)
        if not reached or arc_length(tr)[-1] < min_length:
            continue
        tail, thd, _ = trace_centreline(rings, grasp, hd[-1], width, bridge_widths, max_length=max_length,
                                        one_sided=one_sided, curved=curved, step_widths=sw, bridge_turn=bt)
        near = _within(cKDTree(np.vstack([tr, tail])), rings.points, width + 1.0)
        cover = float(np.mean(near))
        if np.mean(near[len(rings[0]):]) >= 0.9 and cover > best_cover:
            best, best_cover = (tr, hd, tail, thd), cover
            if cover >= 0.98:  # the whole thread is accounted for: no variant can do better
                break
    if best is None:
        return None
    tr, hd, tail, thd = best
    pts, nrm = _resample(tr, hd, eta)
    e_pts, e_nrm = _resample(tail, thd, eta)
    if len(tail) > 1 and np.linalg.norm(tail[-1] - (e_pts[-1] if len(e_pts) else grasp)) > 0.5 * eta:
        e_pts = np.vstack([e_pts, tail[-1]])
        e_nrm = np.vstack([e_nrm, _perp(thd[-1])])
    return list(pts), list(nrm), list(e_pts), list(e_nrm)
