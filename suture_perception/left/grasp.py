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

"""The grasp point: refinement of the grasp click onto the thread's centreline (on and off the edge)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scipy.ndimage import minimum_filter1d

from ..geometry.polyline import arc_length
from .ccic_tip import median
from .darkness import sample_across
from .lit_side import extent_centres
from .pale_core import bridge_pale_cores
from ..errors import NotFoundError
from ..params import IpdicConfig, KeypointsConfig
from ..geometry.rings import Crossing, Rings, _other_crossing, _perp, _segment_crossings


@dataclass
class GraspRefinement:
    point: np.ndarray          # (2,) refined grasp
    i1: float                  # outline index of P_j (on the main outline, ring 0)
    i2: float | None           # outline index of P_k when it is on the main outline
    normal: np.ndarray         # unit direction of the refinement line
    # P_j is a foot of the click (a local minimum of its distance), not just the allowed outline
    # point nearest to a click aimed at the tip
    foot: bool = True
    # the outlines it was found on (reused by ``plan_keypoints``)
    rings: "Rings | None" = field(default=None, repr=False, compare=False)


def out_of_edge_refinement(click: np.ndarray, rings: list[np.ndarray], width: float, kp: KeypointsConfig,
                           ip: IpdicConfig) -> GraspRefinement:
    """Algorithm 3 for a point off the contour (the grasp click); ``rings[0]`` is the thread's outline.
    A click within ``ipdic.update_distance_px`` of ``P_j`` (on the edge) takes the outline normal
    at ``P_j`` as its line instead (Algorithm 4's).

    Distances to the click are computed only for the outline points in the RoI (``Rings.near``);
    the arc length comes precomputed with ``Rings``. The outline is scanned once, for the points
    within reach of both the RoI and the crossings of the line through the click and ``P_j`` (which
    lies in the RoI).
    """
    if not isinstance(rings, Rings):
        rings = Rings(rings)
    main = rings[0]
    n = len(main)
    half = kp.roi_size / 2.0
    # ``width`` is the outline pairs' distance less the outline's offset into the mask (at most
    # one pixel, ``ccic_tip.centreline_tip``): the pair distance bound adds it back, which matters only
    # for a thread a few pixels wide
    max_gap = kp.max_width_ratio * width + 1.0
    # line_crossings' disc (radius max_gap + 2 round a point within ``half`` of the click) lies in it
    reach = rings.near(click, half + max_gap + 3.0)
    near, dist_near, in_roi, dist = _roi_points(rings, reach, click, half, kp.eta_2)
    # P_j is a foot of the click on the outline: a local minimum of the click distance along the
    # closed outline (about 5 px of arc either side), not a point where the allowed stretch of
    # outline is merely cut off by the tip zone or the RoI border
    j, is_foot = _foot(main, rings.closed_length, click, near, dist_near, in_roi, dist)
    pj = main[j]
    v = pj - click
    if np.linalg.norm(v) <= ip.update_distance_px:
        # a click on the edge (the paper's 1 px, as in Update 2): the direction to P_j is noise
        # there, so the line is Algorithm 4's, along the outline normal at P_j
        v = _perp(main[(j + rings.tangent_step) % n] - main[j - rings.tangent_step])
    d = v / np.linalg.norm(v)
    t_j = float(np.dot(pj - click, d))
    pk = _other_crossing(rings, click, d, t_j, max_gap, 0.5 * min(width, 2.0), reach)
    if pk is None:
        raise NotFoundError("no opposite thread edge found at the grasp click")
    i2 = pk.index if pk.ring == 0 else None
    return GraspRefinement(0.5 * (pj + pk.point), float(j), i2, d, is_foot, rings)


def _roi_points(rings: Rings, reach: np.ndarray, click: np.ndarray, half: float, eta_2: float):
    """The outline points among ``reach`` in the grasp click's RoI (``half`` its half size) and their
    distances to the click: (near, dist_near), and those farther than 2 ``eta_2`` of arc from the tip:
    (in_roi, dist); ``NotFoundError`` when there are none."""
    main = rings[0]
    n = len(main)
    # the RoI: the exact test on these candidates
    near = reach[reach < n]
    dx, dy = main[near, 0] - click[0], main[near, 1] - click[1]
    dist_near = np.sqrt(dx * dx + dy * dy)
    near, dist_near = near[dist_near <= half], dist_near[dist_near <= half]
    # the outline starts at the thread's tip: the grasp is not within 2 eta_2 of arc of it
    s, total = rings.arc, rings.closed_length
    sn = s[near]
    allowed = np.minimum(sn, total - sn) > 2.0 * eta_2
    in_roi, dist = near[allowed], dist_near[allowed]
    if not len(in_roi):
        raise NotFoundError("the thread does not pass through the RoI of the grasp click")
    return near, dist_near, in_roi, dist


def _foot(main: np.ndarray, total: float, click: np.ndarray, near, dist_near, in_roi, dist) -> tuple[int, bool]:
    """P_j: the index of the nearest foot of the ``click`` on the outline ``main`` (of length ``total``)
    in the RoI, else of the nearest allowed point; and whether it is a foot."""
    n = len(main)
    half_win = max(int(round(5.0 * n / max(total, 1.0))), 1)
    # the nearest allowed point, the answer when it is a foot (outline points outside the RoI are
    # farther from the click than it: their distance cannot break the minimum)
    j = int(in_roi[np.argmin(dist)])
    win = main[(j + np.arange(-half_win, half_win + 1)) % n] - click
    is_foot = bool(dist.min() <= np.sqrt(win[:, 0] * win[:, 0] + win[:, 1] * win[:, 1]).min())
    if not is_foot:  # the nearest foot elsewhere in the RoI, if any
        # points outside the RoI never decide a local minimum: their distance is left infinite
        dist_all = np.full(n, np.inf)
        dist_all[near] = dist_near
        foot = dist <= minimum_filter1d(dist_all, 2 * half_win + 1, mode="wrap")[in_roi]
        if foot.any():
            is_foot = True
            j = int(in_roi[np.flatnonzero(foot)[np.argmin(dist[foot])]])
    return j, is_foot


def on_edge_refinement(rings: list[np.ndarray], index: int, last_keypoint: np.ndarray, width: float,
                       kp: KeypointsConfig, tangent: bool = False) -> tuple[np.ndarray, np.ndarray, Crossing] | None:
    """Algorithm 4 at outline point ``rings[0][index]``; returns (point, unit normal, opposite crossing).

    ``tangent`` forces the local-tangent line whatever ``keypoints.on_edge_direction`` says.
    """
    main = rings[0]
    pi = main[index]
    if kp.on_edge_direction == "paper" and not tangent:
        along = pi - last_keypoint
    else:
        step = rings.tangent_step if isinstance(rings, Rings) else 2
        along = main[(index + step) % len(main)] - main[index - step]
    if np.linalg.norm(along) < 1e-9:
        return None
    n = _perp(along / np.linalg.norm(along))
    pj = _other_crossing(rings, pi, n, 0.0, kp.max_width_ratio * width, 0.5 * min(width, 2.0))
    if pj is None:
        return None
    return 0.5 * (pi + pj.point), n, pj


def on_edge_batch(rings: Rings, indices: np.ndarray, width: float, kp: KeypointsConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Algorithm 4 ("tangent" line) at many outline points at once.

    Returns mid-points (M, 2), unit normals (M, 2), pair distances (M,) and a validity mask (M,)
    (False where no opposite crossing lies within ``max_width_ratio`` widths).
    """
    main = rings[0]
    n = len(main)
    idx = np.asarray(indices, dtype=np.int64) % n
    m = len(idx)
    p = main[idx]
    along = main[(idx + rings.tangent_step) % n] - main[idx - rings.tangent_step]
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
    nrm = np.stack([-along[:, 1], along[:, 0]], 1)
    max_gap, min_gap = kp.max_width_ratio * width, 0.5 * min(width, 2.0)
    mids, gaps, ok = p.copy(), np.zeros(m), np.zeros(m, bool)
    if m == 0:
        return mids, nrm, gaps, ok
    seg, lens = rings.near_many(p, max_gap + 2.0)
    if lens.sum() == 0:
        return mids, nrm, gaps, ok
    line = np.repeat(np.arange(m), lens)
    ends = rings.segments.take(seg, 1)  # rows x_a, x_b, y_a, y_b
    # every candidate segment against its line: gathers of 1-D columns (several times faster
    # than of (M, 2) rows); a crossing point only for the crossing segments
    px, py, nx, ny = (np.ascontiguousarray(v)[line] for v in (p[:, 0], p[:, 1], nrm[:, 0], nrm[:, 1]))
    ha = nx * (ends[2] - py) - ny * (ends[0] - px)
    hb = nx * (ends[3] - py) - ny * (ends[1] - px)
    hit, f = _segment_crossings(ha, hb)
    line = line[hit]
    pl, dl = p[line], nrm[line]
    a, b = ends[0:4:2, hit].T, ends[1:4:2, hit].T
    x = a + f[:, None] * (b - a)
    t = np.abs(np.einsum("ij,ij->i", x - pl, dl))
    good = (t >= min_gap) & (t <= max_gap)
    if not good.any():
        return mids, nrm, gaps, ok
    line, t, x = line[good], t[good], x[good]
    order = np.lexsort((t, line))
    first = order[np.concatenate([[True], np.diff(line[order]) != 0])]
    sel = line[first]
    ok[sel] = True
    gaps[sel] = t[first]
    mids[sel] = 0.5 * (p[sel] + x[first])
    return mids, nrm, gaps, ok


def profile_centres(points: np.ndarray, normals: np.ndarray, darkness: np.ndarray, origin: np.ndarray,
                    width: float, threshold: float, pale_core: float = 0.0,
                    lit: KeypointsConfig | None = None) -> np.ndarray:
    """Move points along their normals to the darkness centroid across the thread (vectorised).
    ``pale_core`` > 0 (``ipdic.pale_core_widths``): a pale-cored thread's two dark edges count as one
    run (``pale_core.bridge_pale_cores``), searched up to that many widths away. ``lit``: a thread
    lit on one side centred between its edges (``lit_side.extent_centres``)."""
    if len(points) == 0:
        return points
    if pale_core > 0.0:
        return _pale_profile_centres(points, normals, darkness, origin, width, threshold, pale_core)
    taus = np.linspace(-1.25 * width, 1.25 * width, 21)
    prof = sample_across(darkness, origin, points, normals, taus)
    w = np.maximum(prof - 0.5 * threshold, 0.0).astype(np.float64)
    run = _central_run(w > 0)  # only the run of positive weight containing the current centre
    shift = _centroid(np.where(run, w, 0.0), taus)
    if lit is not None:
        shift = extent_centres(prof.astype(np.float64), taus, shift, width, threshold, lit)
    shift = np.clip(shift, -0.5 * width, 0.5 * width)
    return points + shift[:, None] * normals


def _pale_profile_centres(points, normals, darkness, origin, width, threshold, pale_core):
    """``profile_centres`` with pale cores bridged: the same samples (an eighth of a width apart) out to
    ``pale_core`` widths; beyond 1.25 widths, and past half a width of shift, only for a joined run."""
    half = int(np.ceil(max(1.25, pale_core) / 0.125))
    taus = np.arange(-half, half + 1) * (0.125 * width)
    w = np.maximum(sample_across(darkness, origin, points, normals, taus) - 0.5 * threshold, 0.0).astype(np.float64)
    pos, joined = bridge_pale_cores(w > 0, 0.125 * width, width, pale_core, w)
    pos &= (np.abs(taus) <= 1.25 * width + 1e-9)[None, :] | joined
    run = _central_run(pos)
    shift = _centroid(np.where(run & (w > 0), w, 0.0), taus)
    lim = np.where((run & joined).any(axis=1), 0.5 * pale_core * width, 0.5 * width)
    return points + np.clip(shift, -lim, lim)[:, None] * normals


def _central_run(pos: np.ndarray) -> np.ndarray:
    """Per row of ``pos`` (N, M bool, M odd): the run of True samples through the middle sample."""
    mid = pos.shape[1] // 2
    left = np.cumprod(pos[:, mid::-1], axis=1)[:, ::-1]
    right = np.cumprod(pos[:, mid:], axis=1)
    return np.concatenate([left[:, :-1], right], axis=1).astype(bool)


def _centroid(w: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Per row of the weights ``w``: the weighted mean of ``taus``; 0 where a row has no weight."""
    tot = w.sum(axis=1)
    return np.where(tot > 0, (w * taus).sum(axis=1) / np.maximum(tot, 1e-12), 0.0)


def local_centreline_foot(click: np.ndarray, rings: list[np.ndarray], index: float, width: float,
                          kp: KeypointsConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """Foot of ``click`` on the thread's centreline near outline index ``index`` (robust Alg. 3).

    Alg. 4 mid-points every 2 px of arc within ``eta_2`` of ``index`` whose pair distance is
    0.6-1.4 widths (so a bump of clutter or shadow on the outline does not count) are fitted by a
    quadratic along their principal axis, refitted twice without points off the fit (``_foot_on_fit``);
    returns (foot point, unit normal there), or None when fewer than 5 mid-points are valid. Where the
    thread is wider than at its tip (a shadow beside it, perspective) the band may keep the mid-points of
    only part of the window: when the foot then lies at an end of the fitted stretch (the click's foot
    beyond the mid-points kept) or none is found, a fit of the band scaled with the median pair distance
    there replaces it if its foot lies inside its own stretch (or there was none).
    """
    main = rings[0]
    s = rings.arc if isinstance(rings, Rings) else arc_length(main)
    total = s[-1]
    i0 = int(round(index)) % len(main)
    offsets = np.arange(-kp.eta_2, kp.eta_2 + 1, 2.0)
    targets = (s[i0] + offsets) % max(total, 1e-9)
    idx = np.minimum(np.searchsorted(s, targets), len(main) - 1)
    mids, _, gaps, ok = on_edge_batch(rings, idx, width, kp)
    foot = _foot_on_fit(_drop_detours(mids[ok & (gaps >= 0.6 * width) & (gaps <= 1.4 * width)], width), click, width)
    local = median(gaps[ok]) if ok.any() else width
    if (foot is None or foot[2]) and local > width:
        wider = _foot_on_fit(_drop_detours(mids[ok & (gaps >= 0.6 * local) & (gaps <= 1.4 * local)], width),
                             click, width)
        foot = wider if wider is not None and (foot is None or not wider[2]) else foot
    return None if foot is None else foot[:2]


def _drop_detours(mids: np.ndarray, width: float) -> np.ndarray:
    """The mid-points ``mids`` (in outline order, one side of the band) without a detour into a side branch:
    where the outline runs out along a branch joined to the thread (a vessel, a fibre) and back, the
    mid-points of its two edges coincide (within a sample spacing). All from the first to the last of the
    outermost such pair are dropped when the thread goes on at both sides of it, apart (a thread's end, where
    the outline turns round, retraces its mid-points up to the window's end instead). Unchanged when fewer
    than 5 would remain."""
    m = len(mids)
    if m < 9:
        return mids
    tol = min(0.5 * width, 1.5)
    d = np.linalg.norm(mids[:, None, :] - mids[None, :, :], axis=2)
    i, j = np.nonzero(np.triu(d <= tol, k=3))   # coincident, with at least two mid-points between
    if not len(i):
        return mids
    a, b = int(i.min()), int(j[i == i.min()].max())
    if a < 2 or b > m - 3 or m - (b - a + 1) < 5 or d[:a, b + 1:].min() <= 2.0 * tol:
        return mids
    return np.concatenate([mids[:a], mids[b + 1:]])


def _foot_on_fit(mids: np.ndarray, click: np.ndarray, width: float):
    """``local_centreline_foot``'s fit of the mid-points ``mids``: (foot point, unit normal, whether the foot
    is an end of the fitted stretch), or None for fewer than 5 mid-points."""
    if len(mids) < 5:
        return None
    for _ in range(3):  # refit without outliers (mid-points of a side branch, a clutter bump)
        centre = mids.mean(axis=0)
        _, _, vt = np.linalg.svd(mids - centre, full_matrices=False)
        ax, nx = vt[0], vt[1]
        t = (mids - centre) @ ax
        h = (mids - centre) @ nx
        coef = np.polyfit(t, h, 2 if np.ptp(t) > 2 * width else 1)
        res = np.abs(h - np.polyval(coef, t))
        good = res <= max(0.75, 3.0 * median(res))
        if good.all() or good.sum() < 5:
            break
        mids = mids[good]
    tt = np.linspace(t.min(), t.max(), 400)
    curve = centre + tt[:, None] * ax + np.polyval(coef, tt)[:, None] * nx
    j = int(np.argmin(np.linalg.norm(curve - click, axis=1)))
    slope = np.polyval(np.polyder(coef), tt[j])
    tangent = ax + slope * nx
    tangent /= np.linalg.norm(tangent)
    return curve[j], _perp(tangent), j in (0, len(tt) - 1)


def refine_grasp(rings: Rings, grasp_click: np.ndarray, width: float, kp: KeypointsConfig,
                 ip: IpdicConfig) -> GraspRefinement:
    """The grasp on the thread whose outline ``rings[0]`` starts at its tip: Algorithm 3, then the
    foot of the click on the local centreline fit (``local_centreline_foot``) when there is one."""
    click = np.asarray(grasp_click, float)
    grasp = out_of_edge_refinement(click, rings, width, kp, ip)
    foot = local_centreline_foot(click, rings, grasp.i1, width, kp)
    if foot is not None:
        grasp.point, grasp.normal = foot
    return grasp
