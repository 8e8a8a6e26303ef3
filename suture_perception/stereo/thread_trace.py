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

"""The left thread traced densely for the depth fit (``depth_fit`` module docstring): the thread's centre
across a darkness profile (``across_offsets``, the right image's too), each segment between key points traced along
the thread, else along the darkest path (``dense_samples``), and on past the grasp (``trace_beyond``). Pure core:
numpy + OpenCV + scipy."""
from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ..geometry.polyline import arc_length
from ..left.darkness import sample_across
from ..left.pale_core import bridge_pale_cores


def unit_normals(v: np.ndarray) -> np.ndarray:
    """Unit normals (N, 2) of the direction rows ``v`` (N, 2), turned a quarter to the left."""
    n = np.column_stack([-v[:, 1], v[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def curve_tangents(p: np.ndarray) -> np.ndarray:
    """Unnormalised tangents (central differences) of the polyline ``p`` (N, 2); one sample: along x."""
    return np.gradient(p, axis=0) if len(p) > 1 else np.array([[1.0, 0.0]])


def across_offsets(points: np.ndarray, normals: np.ndarray, band, width: float, reach: float,
                   unique: bool = False, pale_core: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Signed offset (px, along ``normals``) of the thread's centre from each point, and validity.

    The darkness of ``band`` (a ``binarize.Band``) is sampled across the thread over
    ``+-reach``; the run of darkness above half the band's threshold nearest the point gives
    the centre (its darkness-weighted centroid). A run cut by the profile's end, or none, is
    not valid. ``unique``: valid only when that run is the profile's only one and at most two
    widths wide (a shadow beside the thread, a crossing vessel or strand make it ambiguous).
    ``pale_core`` (``ipdic.pale_core_widths``): a pale-cored thread's two dark edges are one run.
    """
    taus = np.linspace(-reach, reach, 2 * int(np.ceil(2.0 * reach)) + 1)
    prof = sample_across(band.darkness, np.array([band.x0, band.y0], float), points, normals, taus)
    w = np.maximum(prof.astype(np.float64) - 0.5 * band.threshold, 0.0)
    pos, joined = bridge_pale_cores(w > 0, float(taus[1] - taus[0]), width, pale_core, w)
    # run labels along each profile: a new run starts where pos switches on
    starts = pos & ~np.concatenate([np.zeros((len(w), 1), bool), pos[:, :-1]], axis=1)
    label = np.where(pos, np.cumsum(starts, axis=1), 0)
    n_runs = int(label.max()) if label.size else 0
    offs = np.zeros(len(w))
    ok = np.zeros(len(w), bool)
    best = np.full(len(w), np.inf)
    for k in range(1, n_runs + 1):
        wk = np.where(label == k, w, 0.0)
        tot = wk.sum(axis=1)
        c = (wk * taus).sum(axis=1) / np.maximum(tot, 1e-12)
        cut = (wk[:, 0] > 0) | (wk[:, -1] > 0)
        take = (tot > 0) & ~cut & (np.abs(c) < best)
        offs, best, ok = np.where(take, c, offs), np.where(take, np.abs(c), best), ok | take
    ok &= best <= reach - 0.5 * width
    if unique:
        runs = starts.sum(axis=1)
        wide = np.where(joined.any(axis=1), pale_core, 2.0) * width  # a joined pale core: up to its span
        ok &= (runs == 1) & (pos.sum(axis=1) * (taus[1] - taus[0]) <= wide)
    return offs, ok


def _trace_segment(a: np.ndarray, b: np.ndarray, band, width: float, spacing: float,
                   heading: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Samples from key point ``a`` towards ``b`` (``a`` included, ``b`` not) about ``spacing`` px apart,
    each step ahead along the thread's own direction (at first ``heading``, the key points' curve's
    tangent at ``a``, else the chord; then the last step's, turned on by the recent turn and a little
    towards ``b``) centred across the thread on the left darkness: the thread between key points may
    bend away from their chord. Returns (samples, on the thread); a lost thread gives the chord and no
    flags (``dense_samples`` replaces it)."""
    chord = np.linalg.norm(b - a)
    n = max(1, int(np.ceil(chord / spacing)))
    if band is None or n == 1:
        return a + (b - a) * (np.arange(n) / n)[:, None], np.ones(n, bool)
    pts = [a]
    cur, head, turn = a.astype(float), (b - a) if heading is None else np.asarray(heading, float), 0.0
    head = head / max(np.linalg.norm(head), 1e-12)
    lost = a + (b - a) * (np.arange(n) / n)[:, None], np.zeros(0, bool)
    for _ in range(3 * n):
        to_b = b - cur
        dist = float(np.linalg.norm(to_b))
        if dist <= 1.5 * spacing:
            break
        c, sn = np.cos(turn), np.sin(turn)
        head = np.array([c * head[0] - sn * head[1], sn * head[0] + c * head[1]]) + 0.1 * to_b / dist
        head /= max(np.linalg.norm(head), 1e-12)
        p = cur + spacing * head
        off, ok = _centred(p[None], head[None], band, width)
        if not ok[0]:
            return lost
        step = (off[0] - cur) / max(np.linalg.norm(off[0] - cur), 1e-12)
        turn = 0.6 * turn + 0.4 * float(np.arctan2(head[0] * step[1] - head[1] * step[0], head @ step))
        head, cur = step, off[0]
        pts.append(cur)
    if np.linalg.norm(b - cur) > 1.5 * spacing:  # lost the thread: the chord, unmeasured
        return lost
    if len(pts) > 1 and np.linalg.norm(b - cur) < 0.5 * spacing:  # no near-duplicate of ``b``
        pts = pts[:-1]
    return np.asarray(pts), np.ones(len(pts), bool)


def _centred(points: np.ndarray, tangents: np.ndarray, band, width: float) -> tuple[np.ndarray, np.ndarray]:
    """``points`` moved across ``tangents`` onto the left thread's centre (``across_offsets``) and whether
    each found it within ``max(0.75 width, 1.5 px)`` (the others are returned unmoved)."""
    nrm = unit_normals(tangents)
    off, ok = across_offsets(points, nrm, band, width, max(1.25 * width, 3.0))
    ok &= np.abs(off) <= max(0.75 * width, 1.5)
    return points + np.where(ok, off, 0.0)[:, None] * nrm, ok


def _darkest_path(a: np.ndarray, b: np.ndarray, band, width: float) -> np.ndarray | None:
    """The left thread's pixels from ``a`` to ``b``: the cheapest 8-connected path over the band's darkness
    around them (a pixel below the band's threshold costs ``(threshold / darkness)^2``, at most 400 times
    a pixel on the thread), so it follows a bend of any sharpness between two key points. None when the
    path leaves the thread for more than a width or runs over three times the chord (another strand)."""
    chord = float(np.linalg.norm(b - a))
    margin = int(np.ceil(0.75 * chord + 3.0 * width))
    h, w = band.darkness.shape
    lo = np.floor(np.minimum(a, b)).astype(int) - margin - np.array([band.x0, band.y0])
    hi = np.ceil(np.maximum(a, b)).astype(int) + margin + 1 - np.array([band.x0, band.y0])
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), w), min(int(hi[1]), h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    dark = band.darkness[y0:y1, x0:x1].astype(np.float64) / max(float(band.threshold), 1e-12)
    cost = 1.0 / np.clip(dark, 0.05, 1.0) ** 2
    ph, pw = cost.shape
    node = np.arange(ph * pw).reshape(ph, pw)
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        src = node[0:ph - dy, max(0, -dx):pw - max(0, dx)]
        dst = node[dy:ph, max(0, dx):pw - max(0, -dx)]
        c = 0.5 * (cost.ravel()[src.ravel()] + cost.ravel()[dst.ravel()]) * np.hypot(dx, dy)
        rows.append(src.ravel())
        cols.append(dst.ravel())
        wts.append(c)
    graph = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(ph * pw,) * 2)
    off = np.array([band.x0 + x0, band.y0 + y0])
    ia, ib = (np.clip(np.round(p - off).astype(int), 0, [pw - 1, ph - 1]) for p in (a, b))
    _, pred = dijkstra(graph.tocsr(), directed=False, indices=int(node[ia[1], ia[0]]), return_predecessors=True)
    path, k = [], int(node[ib[1], ib[0]])
    while k >= 0 and len(path) <= ph * pw:
        path.append(k)
        k = int(pred[k])
    path = np.array(path[::-1])
    if path[0] != node[ia[1], ia[0]]:
        return None
    xy = np.vstack([a, (np.column_stack([path % pw, path // pw]).astype(float) + off)[1:-1], b])
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    if steps[dark.ravel()[path[1:]] < 0.5].sum() > width + 1.0 or steps.sum() > 3.0 * chord + 2.0 * width:
        return None
    return xy


def _centred_samples(p: np.ndarray, tangents: np.ndarray, band, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples ``p`` (a key point first, the next one after the last) each centred across the thread where
    it finds it (``_centred``); the others shifted by their centred neighbours' offsets interpolated along
    the samples (no zig-zag) and not flagged."""
    n = len(p)
    moved, ok = _centred(p, tangents, band, width)
    ok[0] = True  # the key point itself
    moved[0] = p[0]
    idx = np.arange(n + 1)
    shift = np.vstack([moved - p, np.zeros((1, 2))])  # the next key point: no shift
    known = np.append(ok, True)
    fill = np.column_stack([np.interp(idx, idx[known], shift[known, k]) for k in range(2)])[:n]
    return p + fill, ok


def _segment_samples(a: np.ndarray, b: np.ndarray, band, width: float, spacing: float, curve, u0: float,
                     u1: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples from key point ``a`` (included) to ``b`` (not): traced (``_trace_segment``), else along the
    darkest path (``_darkest_path``), else along the key points' ``curve`` (``u0`` .. ``u1``), the last two
    centred where they find the thread (``_centred_samples``). Returns (samples, on the thread)."""
    p, o = _trace_segment(a, b, band, width, spacing, None if curve is None else curve.derivative()(u0))
    if len(o) or band is None:
        return p, o
    path = _darkest_path(a, b, band, width)
    if path is not None:
        s = arc_length(path)
        n = max(1, int(round(s[-1] / spacing)))
        at = s[-1] * np.arange(n + 1) / n
        q = np.column_stack([np.interp(at, s, path[:, k]) for k in range(2)])
        return _centred_samples(q[:-1], np.gradient(q, axis=0)[:-1], band, width)
    if curve is None:
        return p, np.arange(len(p)) == 0
    uu = u0 + (u1 - u0) * np.arange(len(p)) / len(p)
    return _centred_samples(curve(uu), curve.derivative()(uu), band, width)


def trace_beyond(end: np.ndarray, heading: np.ndarray, band, width: float, spacing: float, length: float,
                 reach: float | None = None) -> np.ndarray:
    """Left samples past the grasp ``end`` along the thread (``heading``: its direction there), each
    step centred across the thread, for at most ``length`` px; stops where the thread is lost. The
    grasp is no end of the thread: a bend just past it tells the grasp's depth. ``reach``: half
    the across profile (default ``max(1.25 width, 3)``)."""
    reach = max(1.25 * width, 3.0) if reach is None else reach
    pts = []
    cur, head = np.asarray(end, float), heading / max(np.linalg.norm(heading), 1e-12)
    if band is None:
        return np.zeros((0, 2))
    for _ in range(int(length / spacing)):
        p = cur + spacing * head
        nrm = unit_normals(head[None])
        off, ok = across_offsets(p[None], nrm, band, width, reach)
        if not ok[0] or abs(off[0]) > 0.75 * width:
            break
        p = p + off[0] * nrm[0]
        head = (p - cur) / max(np.linalg.norm(p - cur), 1e-12)
        pts.append(p)
        cur = p
    return np.asarray(pts).reshape(-1, 2)


def dense_samples(keypoints: np.ndarray, band, width: float, spacing: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Left centreline samples about ``spacing`` px apart from key point to key point (``_trace_segment``;
    the key points kept exactly); returns (samples (S, 2), key point indices (G,), on the thread (S,))."""
    pts, on, idx, count = [], [], [], 0
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(keypoints, axis=0), axis=1))])
    curve = make_interp_spline(u, keypoints, k=min(3, len(u) - 1)) if np.all(np.diff(u) > 0) else None
    for i, (a, b) in enumerate(zip(keypoints[:-1], keypoints[1:])):
        p, o = _segment_samples(a, b, band, width, spacing, curve, u[i], u[i + 1])
        idx.append(count)
        count += len(p)
        pts.append(p)
        on.append(o)
    idx.append(count)
    pts.append(keypoints[-1:])
    on.append(np.ones(1, bool))
    return np.vstack(pts), np.asarray(idx), np.concatenate(on)
