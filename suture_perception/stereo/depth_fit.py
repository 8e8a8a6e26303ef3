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

"""Depth along the thread fitted so the 3D curve reprojects onto the thread in both images.

IPdIC matches the right key points one by one; a key point where the thread runs near the
epipolar lines, or where the right outline ends (a thread leaving the band, the grasp), gets a
depth that is interpolated or pinned to an outline end. Here the depth is a smooth function of
the left arc length instead, fitted to what the right image shows along the whole thread. It
runs where the thread has few pixels of disparity (``depth_fit_max_disparity_px``; a rig 20-100
baselines away, a 640x480 camera): there one pixel of disparity is ``1/d`` of the depth (over
1.7 % below 60 px), a subpixel error is a large share of it, and a sample every two widths
measures far more than a key point every 20 px. With hundreds of pixels of disparity IPdIC's
key points are already precise and the result is left as it is (the dense profiles there cost
about twice the detection's time and add the texture's noise: bench_stereo with the limit off).

- the left thread is traced densely from key point to key point (each step along the thread's
  own direction, centred across the thread on the left darkness; a segment the trace loses
  follows the darkest path over the left darkness between its key points, a bend sharper than
  their spacing included), and on past the grasp (``depth_fit_beyond_widths``): the grasp is no
  end of the thread, a bend just past it tells the grasp's depth;
- each sample, at its current depth, projects into the right image; the right darkness profile
  across the projected curve there gives the offset of the right thread's centre. Moving the
  depth moves the projection along the epipolar direction ``J`` (px per depth unit), so an
  across offset ``d`` along the curve's normal ``n`` asks for a depth change ``d / (n . J)``
  with the sigma ``disparity_noise_px / |n . J|``: well conditioned where the thread crosses
  the epipolar lines, no measurement where it runs within ``depth_fit_min_sine`` of them, at a
  kink (``depth_fit_max_turn_deg``) or where the profile holds a second dark run (a shadow, a
  vessel, another strand);
- the right tip (an end, found along the tip's epipolar curve) measures the tip's depth along
  ``J`` itself, so a thread that starts along the epipolar lines still has its first depth;
  IPdIC's measured key points count as measurements too;
- one penalised smoothing spline over all the samples fits the measurements
  (``reconstruction._smooth_depths`` with the measured ones marked: weights, modified GCV
  ``depth_fit_gcv_gamma`` for the neighbouring samples' correlated errors) and is refitted
  without outliers; an unmeasured stretch takes the least bent curve through the fit, a cubic
  matching the depth and its slope on both sides of a gap and a straight continuation past the
  last measurement, so an ambiguous stretch follows 3D continuity from the well-conditioned
  parts (the tip, the bends, past the grasp) and no key point is pinned to where the right
  outline ends or held at IPdIC's interpolated depth.

The fit is iterated (each pass re-projects with the new depths), no sample moving farther than
two widths from IPdIC's start in the right image (a continuous clamp of the depth change).
Output: right key points at the fitted depths, the dense samples at the fitted depths (the
reconstruction's curve follows the left thread's bends between key points), and which key
points had no right-image measurement nearby.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ..geometry.calibration import StereoCalibration
from ..geometry.polyline import arc_length
from ..left.darkness import ImageDarkness
from .reconstruction import _smooth_depths


@dataclass
class DepthFit:
    """Right key points (original pixels) at the fitted depths and the share that was measured."""

    keypoints_right: np.ndarray   # (G, 2)
    samples_left: np.ndarray      # (S, 2) the dense left samples (the key points among them)
    samples_right: np.ndarray     # (S, 2) their right pixels at the fitted depths
    depth_filled: np.ndarray      # (G,) bool: no right-image measurement within a key point spacing
    measured: float               # share of the dense samples with a right-image measurement


def _perp(v: np.ndarray) -> np.ndarray:
    n = np.column_stack([-v[:, 1], v[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _tangents(p: np.ndarray) -> np.ndarray:
    return np.gradient(p, axis=0) if len(p) > 1 else np.array([[1.0, 0.0]])


def across_offsets(points: np.ndarray, normals: np.ndarray, band, width: float, reach: float,
                   unique: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Signed offset (px, along ``normals``) of the thread's centre from each point, and validity.

    The darkness of ``band`` (a ``binarize.Band``) is sampled across the thread over
    ``+-reach``; the run of darkness above half the band's threshold nearest the point gives
    the centre (its darkness-weighted centroid). A run cut by the profile's end, or none, is
    not valid. ``unique``: valid only when that run is the profile's only one and at most two
    widths wide (a shadow beside the thread, a crossing vessel or strand make it ambiguous).
    """
    taus = np.linspace(-reach, reach, 2 * int(np.ceil(2.0 * reach)) + 1)
    xy = points[:, None, :] + taus[None, :, None] * normals[:, None, :] - np.array([band.x0, band.y0], float)
    prof = cv2.remap(band.darkness, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    w = np.maximum(prof.astype(np.float64) - 0.5 * band.threshold, 0.0)
    pos = w > 0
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
        ok &= (runs == 1) & (pos.sum(axis=1) * (taus[1] - taus[0]) <= 2.0 * width)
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
    nrm = _perp(tangents)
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
        nrm = _perp(head[None])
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
    pts, on, idx = [], [], []
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(keypoints, axis=0), axis=1))])
    curve = make_interp_spline(u, keypoints, k=min(3, len(u) - 1)) if np.all(np.diff(u) > 0) else None
    for i, (a, b) in enumerate(zip(keypoints[:-1], keypoints[1:])):
        p, o = _segment_samples(a, b, band, width, spacing, curve, u[i], u[i + 1])
        idx.append(sum(len(q) for q in pts))
        pts.append(p)
        on.append(o)
    idx.append(sum(len(q) for q in pts))
    pts.append(keypoints[-1:])
    on.append(np.ones(1, bool))
    return np.vstack(pts), np.asarray(idx), np.concatenate(on)


def _turn_deg(p: np.ndarray) -> np.ndarray:
    """Turn of the polyline ``p`` at each vertex (deg; 0 at the ends)."""
    d = np.diff(p, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    cos = np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)
    return np.concatenate([[0.0], np.degrees(np.arccos(cos)), [0.0]]) if len(p) > 2 else np.zeros(len(p))


def _project_right(calib: StereoCalibration, rays: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right pixels of the points at depth ``z`` on the left ``rays`` and ``J``, their px per depth unit."""
    q = calib.right.project(calib.to_right(rays * z[:, None]))
    dz = 1e-4 * z
    q2 = calib.right.project(calib.to_right(rays * (z + dz)[:, None]))
    return q, (q2 - q) / dz[:, None]


def _measure(calib, rays, z, thread, dark, params, reach: float, anchors: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Measured depths (NaN: none) and their sigmas at the samples (module docstring); ``anchors``
    (sample indices, depths): IPdIC's matched key points, merged in where the thread crosses the
    epipolar direction well enough."""
    q, J = _project_right(calib, rays, z)
    n = _perp(_tangents(q))
    g = np.einsum("ij,ij->i", n, J)
    sine = np.abs(g) / np.maximum(np.linalg.norm(J, axis=1), 1e-12)
    off, ok = across_offsets(q, n, dark, float(thread.width), reach, unique=True)
    well = sine >= float(params["depth_fit_min_sine"])
    ok &= well
    noise = np.sqrt(2.0) * float(params["disparity_noise_px"])  # the left sample's own error too
    zm = np.where(ok, z + off / np.where(ok, g, 1.0), np.nan)
    sig = noise / np.maximum(np.abs(g), 1e-12)
    idx, za = anchors
    use = well[idx]
    _merge(zm, sig, idx[use], za[use], sig[idx[use]])
    jj = float(J[0] @ J[0])
    if jj > 0:  # the right tip: an end, along J itself
        _merge(zm, sig, np.array([0]), np.array([z[0] + float((thread.tip - q[0]) @ J[0]) / jj]),
               np.array([noise / np.sqrt(jj)]))
    return zm, sig


def _merge(zm: np.ndarray, sig: np.ndarray, idx: np.ndarray, za: np.ndarray, sa: np.ndarray) -> None:
    """Inverse-variance merge of the measurements ``za`` (sigmas ``sa``) at ``idx`` into ``zm``, ``sig``."""
    have = np.isfinite(zm[idx])
    wa, wm = 1.0 / sa**2, np.where(have, 1.0 / sig[idx] ** 2, 0.0)
    zm[idx] = (za * wa + np.where(have, zm[idx], 0.0) * wm) / (wa + wm)
    sig[idx] = 1.0 / np.sqrt(wa + wm)


@dataclass
class _Darkness:
    """The right image's darkness over a box, shaped like a ``binarize.Band`` for ``across_offsets``."""

    darkness: np.ndarray
    x0: int
    y0: int
    threshold: float


def _right_darkness(right: np.ndarray, q: np.ndarray, margin: float, threshold: float, params) -> _Darkness:
    """Darkness (``darkness.ImageDarkness``) of the right image around the points ``q``: the match's
    band may end before the thread does (the grasp side of a thread leaving the band)."""
    h, w = right.shape[:2]
    lo = np.floor(np.nanmin(q, axis=0) - margin).astype(int)
    hi = np.ceil(np.nanmax(q, axis=0) + margin).astype(int) + 1
    x0, y0 = int(np.clip(lo[0], 0, w - 1)), int(np.clip(lo[1], 0, h - 1))
    x1, y1 = int(np.clip(hi[0], x0 + 1, w)), int(np.clip(hi[1], y0 + 1, h))
    return _Darkness(ImageDarkness(right, params).ratio((x0, y0, x1, y1)), x0, y0, threshold)


def fits(calib: StereoCalibration, depth: float, params) -> bool:
    """Whether the fit runs for a thread at ``depth`` (``params`` the full parameters): enabled
    (``reconstruction.depth_fit``) and at most ``depth_fit_max_disparity_px`` of disparity there."""
    rec = params.reconstruction
    return bool(rec["depth_fit"]) and \
        calib.right.K[0, 0] * calib.baseline / depth <= float(rec["depth_fit_max_disparity_px"])


def fit_depths(calib: StereoCalibration, keypoints_left: np.ndarray, keypoints_right: np.ndarray, left, thread,
               right: np.ndarray, params, filled: np.ndarray | None = None) -> DepthFit | None:
    """Refit the right key points (module docstring). ``params`` the full parameters (the fit's in
    ``params.reconstruction``); ``left`` a ``detect.LeftDetection``, ``thread`` an ``ipdic.RightThread``,
    ``right`` the right image; ``filled`` IPdIC's key points without a measured depth (the others are
    measurements too). None when fewer than three matched key points give a start, their disparity
    exceeds ``depth_fit_max_disparity_px`` or too few samples are measured."""
    kl = np.asarray(keypoints_left, float)
    kr = np.asarray(keypoints_right, float)
    good = np.all(np.isfinite(kr), axis=1)
    if good.sum() < 3 or thread.band is None:
        return None
    rp = params
    params = params.reconstruction
    z0 = calib.triangulate(kl[good], kr[good])[0][:, 2]
    if not fits(calib, float(np.median(z0)), rp):
        return None  # many pixels of disparity: IPdIC's key points are precise, dense profiles add texture noise
    samples, kidx, on = _left_samples(kl, left, params)
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    xl = calib.left.undistort_normalized(samples)
    rays = np.column_stack([xl, np.ones(len(xl))])
    z = np.interp(t, t[kidx[good]], z0)
    measured_kp = good if filled is None else good & ~np.asarray(filled, bool)
    anchors = (kidx[measured_kp], np.interp(t[kidx[measured_kp]], t[kidx[good]], z0))
    z_prior = z.copy()
    reach = trust = max(2.0 * float(thread.width), 3.0)
    q0 = _project_right(calib, rays, z)[0]
    if not np.all(np.isfinite(q0)):
        return None
    dark = _right_darkness(right, q0, 4.0 * reach, float(thread.band.threshold), rp)
    measured = np.zeros(len(t), bool)
    for _ in range(int(params["depth_fit_iterations"])):
        zm, sig = _measure(calib, rays, z, thread, dark, params, reach, anchors)
        zm[~on] = np.nan
        fit = _robust_fit(t, zm, sig, float(params["outlier_sigma"]), float(params["depth_fit_gcv_gamma"]))
        if fit is None:
            return None
        z_new, measured = fit
        # trust region: no sample moves farther than ``trust`` from the IPdIC start in the right image (a
        # continuous clamp of the depth change: an extrapolated stretch bends no kink into the curve)
        q_new, J = _project_right(calib, rays, z_new)
        if not np.all(np.isfinite(q_new)):
            return None
        step = trust / np.maximum(np.linalg.norm(J, axis=1), 1e-12)
        z = z_prior + np.clip(z_new - z_prior, -step, step)
        reach = max(1.25 * float(thread.width), 2.5)
    g = int(kidx[-1]) + 1  # the samples past the grasp only measured
    q = _project_right(calib, rays[:g], z[:g])[0]
    near = np.interp(t[kidx], t, measured.astype(float))
    # every sample, on the thread or on a chord: an uneven spacing would make the interpolating curve overshoot
    return DepthFit(keypoints_right=q[kidx], samples_left=samples[:g], samples_right=q,
                    depth_filled=near < 0.5, measured=float(measured[:g].mean()))


def _left_samples(kl: np.ndarray, left, params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``dense_samples`` from tip to grasp, then ``trace_beyond`` the grasp; kinks (``_turn_deg``) are
    not measured. Returns (samples, key point indices, measured there)."""
    width = float(left.thread_width)
    chain = float(np.linalg.norm(np.diff(kl, axis=0), axis=1).sum())
    spacing = max(float(params["depth_fit_spacing_widths"]) * width, 2.0,
                  chain / float(params["depth_fit_max_samples"]))  # a long thread: fewer, wider-spaced samples
    samples, kidx, on = dense_samples(kl, left.band, width, spacing)
    past = trace_beyond(samples[-1], samples[-1] - samples[-2], left.band, width, spacing,
                        float(params["depth_fit_beyond_widths"]) * width)
    samples, on = np.vstack([samples, past]), np.concatenate([on, np.ones(len(past), bool)])
    on &= _turn_deg(samples) <= float(params["depth_fit_max_turn_deg"])  # a kink has no across direction
    return samples, kidx, on


def _robust_fit(t: np.ndarray, zm: np.ndarray, sig: np.ndarray, outlier_sigma: float, gamma: float
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """``_smooth_depths`` (modified GCV ``gamma``) of the measured samples over every ``t``, refitted once
    without those (the ends too) beyond ``outlier_sigma`` of the fit; an unmeasured stretch takes the
    least bent curve through the fit (3D continuity from its measured neighbours, on past the last
    ones). Returns (depths at every ``t``, measured mask) or None (fewer than 2 measured)."""
    keep = np.isfinite(zm)
    z = zm
    for _ in range(2):
        if keep.sum() < 2:
            return None
        z = _smooth_depths(t, np.where(keep, zm, 0.0), sig, outlier_sigma, measured=keep, gamma=gamma)
        bad = keep & (np.abs(np.nan_to_num(zm) - z) > outlier_sigma * sig)
        if not bad.any():
            break
        keep &= ~bad
    return z, keep
