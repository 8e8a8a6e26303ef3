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

"""Key points (Sec. III-A): Algorithms 3 and 4, stop criteria, self-intersecting thread (Fig. 14)."""
from __future__ import annotations

import numpy as np
import pytest

from left_scene import arc, centreline_distance, loop, outline, render
from suture_perception.left import centreline, gaps, grasp as grasp_mod, keypoints as K
from suture_perception.geometry import rings as rings_mod
from suture_perception.geometry.polyline import arc_length
from suture_perception.errors import NotFoundError
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def straight(n=800):
    t = np.linspace(0, 1, n)
    return np.stack([100 + 400 * t, 200 + 150 * t], 1)


def _normal_at(curve, i):
    tan = curve[i + 5] - curve[i - 5]
    tan /= np.linalg.norm(tan)
    return np.array([-tan[1], tan[0]]), tan


def test_line_crossings_of_a_square():
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    rings = rings_mod.Rings([sq])
    cs = sorted(rings_mod.line_crossings(rings, np.array([5.0, 5.0]), np.array([1.0, 0.0]), -20, 20), key=lambda c: c.t)
    assert [round(c.t, 6) for c in cs] == [-5.0, 5.0]
    assert cs[1].index == pytest.approx(1.5)       # half way along the side from vertex 1 to 2


@pytest.mark.parametrize("shape", ["straight", "curved"])
@pytest.mark.parametrize("side", [1, -1])
def test_out_of_edge_refinement_lands_on_the_centreline(params, shape, side):
    curve = straight() if shape == "straight" else arc()
    ring = outline(curve, 4.0)
    i = len(curve) // 2
    n, tan = _normal_at(curve, i)
    click = curve[i] + side * 35.0 * n + 4.0 * tan
    g = grasp_mod.out_of_edge_refinement(click, rings_mod.Rings([ring]), 4.0, params.keypoints, params.ipdic)
    assert centreline_distance(g.point, curve)[0] < 0.5
    assert abs(np.dot(g.normal, tan)) < 0.1        # the refinement line crosses the thread
    assert g.i2 is not None and abs(g.i1 - g.i2) > 100  # I_1 and I_2 on the two sides


def test_grasp_click_on_the_edge_takes_the_outline_normal(params):
    """A click a fraction of a pixel outside the edge, between two outline vertices: the direction
    to the nearest one runs almost along the thread and misses the opposite edge within the pair
    bound (``max_width_ratio`` widths plus the outline offset); within ``ipdic.update_distance_px``
    (the paper's 1 px) the line is the outline normal instead (Algorithm 4's)."""
    top = np.column_stack([np.arange(0.0, 201.0), np.zeros(201)])
    ring = np.vstack([top, top[::-1] + (0.0, 4.0)])          # a straight thread 4 px wide, 1 px vertices
    click = np.array([100.5, -0.15])
    g = grasp_mod.out_of_edge_refinement(click, rings_mod.Rings([ring]), 4.0, params.keypoints, params.ipdic)
    assert g.point[1] == pytest.approx(2.0, abs=1e-6) and 99.5 <= g.point[0] <= 101.0
    assert abs(g.normal[0]) < 1e-6                             # across the thread
    far = params.replace(ipdic__update_distance_px=0.1)        # Algorithm 3's own line: no opposite edge
    with pytest.raises(NotFoundError, match="opposite"):
        grasp_mod.out_of_edge_refinement(click, rings_mod.Rings([ring]), 4.0, far.keypoints, far.ipdic)


@pytest.mark.parametrize("mode", ["paper", "tangent"])
def test_on_edge_refinement_lands_on_the_centreline(params, mode):
    p = params.replace(keypoints__on_edge_direction=mode)
    curve = arc()
    ring = outline(curve, 5.0)
    rings = rings_mod.Rings([ring])
    dists = []
    for i in range(60, len(ring) // 2 - 60, 50):
        last = curve[np.argmin(np.linalg.norm(curve - ring[i], axis=1)) - 50]   # a key point 25 px before
        res = grasp_mod.on_edge_refinement(rings, i, last, 5.0, p.keypoints)
        assert res is not None
        assert np.linalg.norm(res[2].point - ring[i]) < 6.0                   # the opposite edge
        dists.append(centreline_distance(res[0], curve)[0])
    assert max(dists) < 0.5


def test_stop_criteria_and_order(params):
    curve = straight()
    ring = outline(curve, 4.0)
    i = 500
    n, tan = _normal_at(curve, i)
    click = curve[i] + 30.0 * n
    kp = K.plan_keypoints(ring, [], curve[0], click, 4.0, params.keypoints, params.ipdic)
    pts = kp.keypoints
    assert np.allclose(pts[0], curve[0])
    assert centreline_distance(pts, curve).max() < 0.5
    # ordered from the tip, spaced by about eta_2, grasp last
    along = (pts - curve[0]) @ tan
    assert np.all(np.diff(along) > 0)
    eta = params.keypoints.eta_2
    assert np.allclose(np.diff(along[1:-1]), eta, atol=1.5)
    assert np.allclose(pts[-1], kp.grasp)
    # stop: the last planned point is >= eta_2 of arc before the grasp's crossing, the next would not be
    s = arc_length(ring)
    stop = min(s[int(kp.i1)], s[int(kp.i2)]) if not kp.reversed else None
    gap = (pts[-1] - pts[-2]) @ tan
    assert eta * 0.9 <= gap < 2 * eta + 1.5
    if stop is not None:
        assert len(pts) - 2 == int((stop - eta) // eta)  # every eta_2 step before |I_c - I_1| < eta_2
    assert len(kp.extra) == 0


def test_self_crossing_thread_gives_two_key_point_sets(params):
    from suture_perception.pipeline.detect import detect

    curve = loop()
    img = render(curve, width=3.5, seed=4)
    g = len(curve) // 2
    n, _ = _normal_at(curve, g)
    res = detect(img, curve[0] + [20.0, -25.0], curve[g] + 30.0 * n, params)
    left = res.left
    assert left.holes and left.self_crossing
    assert len(left.keypoints) >= 5 and len(left.keypoints_extra) >= 3
    d = centreline_distance(np.vstack([left.keypoints, left.keypoints_extra]), curve)
    assert np.median(d) < 0.5 and d.max() < 3.0
    assert np.linalg.norm(left.tip - curve[0]) < 2.0
    assert centreline_distance(left.grasp, curve)[0] < 1.0


def _ordered_arcs(points, curve, tol=3.0):
    """Arc position of each point on ``curve``, each the first one after the previous point's
    (so a point at a crossing maps to the pass that comes next); -1 when there is none."""
    from scipy.spatial import cKDTree

    s = arc_length(curve)
    tree, prev, out = cKDTree(curve), -1.0, []
    for q in points:
        cand = np.sort(s[tree.query_ball_point(q, tol)])
        cand = cand[cand > prev]
        out.append(cand[0] if len(cand) else -1.0)
        prev = out[-1] if len(cand) else prev
    return np.array(out)


def test_key_points_follow_the_thread_through_its_loop(params):
    """Tip -> grasp key points go round the loop (not along the outline past it), in order."""
    from suture_perception.pipeline.detect import detect

    curve = loop()
    s = arc_length(curve)
    img = render(curve, width=3.5, seed=4)
    g = int(0.85 * len(curve))  # the loop lies between the tip and the grasp
    n, _ = _normal_at(curve, g)
    res = detect(img, curve[0] + [20.0, -25.0], curve[g] + 30.0 * n, params)
    arcs = _ordered_arcs(res.left.keypoints, curve)
    assert np.all(arcs >= 0) and np.all(np.diff(arcs) > 0)
    assert arcs[0] < 3.0 and abs(arcs[-1] - s[g]) < 5.0
    eta = params.keypoints.eta_2
    assert np.diff(arcs).max() < 2 * eta + 2       # no stretch (the loop) skipped
    # the second set runs on from the grasp to the thread's other end
    extra = _ordered_arcs(np.vstack([res.left.grasp, res.left.keypoints_extra]), curve)[1:]
    assert len(extra) >= 3 and np.all(np.diff(extra) > 0) and extra[0] > s[g]
    assert extra[-1] > s[-1] - eta


def test_grasp_click_aimed_at_the_tip_has_no_foot(params):
    """Alg. 3's P_j is a foot of the click; a click whose feet are all in the tip zone is flagged."""
    curve = straight()
    ring = outline(curve, 4.0)
    n, tan = _normal_at(curve, 400)
    beside_tip = curve[0] + 10.0 * tan + 30.0 * n   # nearest to the thread 10 px from its tip
    g = grasp_mod.out_of_edge_refinement(beside_tip, rings_mod.Rings([ring]), 4.0, params.keypoints, params.ipdic)
    assert not g.foot
    beside_middle = curve[400] + 30.0 * n
    assert grasp_mod.out_of_edge_refinement(beside_middle, rings_mod.Rings([ring]), 4.0, params.keypoints,
                                            params.ipdic).foot


def _nearest_foot(click, ring, params):
    """Reference for Algorithm 3's P_j: the nearest local minimum (about 5 px of arc either side)
    of the click distance among the allowed RoI points of the whole outline, else the nearest
    allowed point; (index, is a foot, index of the nearest allowed point)."""
    kp, n = params.keypoints, len(ring)
    s = arc_length(ring)
    total = s[-1] + np.linalg.norm(ring[-1] - ring[0])
    dist = np.linalg.norm(ring - click, axis=1)
    allowed = (dist <= kp.roi_size / 2.0) & (np.minimum(s, total - s) > 2.0 * kp.eta_2)
    dist_roi = np.where(dist <= kp.roi_size / 2.0, dist, np.inf)
    h = max(int(round(5.0 * n / total)), 1)
    window = (np.arange(n)[:, None] + np.arange(-h, h + 1)) % n
    foot = allowed & (dist_roi <= dist_roi[window].min(axis=1))
    pick = foot if foot.any() else allowed
    nearest = int(np.flatnonzero(allowed)[np.argmin(dist[allowed])])
    return int(np.flatnonzero(pick)[np.argmin(dist[pick])]), bool(foot.any()), nearest


def test_out_of_edge_foot_is_the_nearest_local_minimum_of_the_roi(params):
    """Alg. 3 checks only whether the nearest allowed outline point is a foot of the click; when it
    is not (cut off by the tip zone or the RoI border), it takes the nearest foot elsewhere in the
    RoI: the same P_j as the local minima of the whole outline (here a hairpin whose two strands
    are both in reach of clicks near the tip zone)."""
    t = np.linspace(0.0, 1.0, 1500)
    curve = np.stack([200 + 150 * np.cos(np.pi * t), 300 + 40 * np.sin(np.pi * t) + 60 * t], 1)
    ring = outline(curve, 4.0)
    rings = rings_mod.Rings([ring])
    rng = np.random.default_rng(3)
    cases = set()
    for click in np.array([330.0, 320.0]) + rng.uniform(-90.0, 90.0, (300, 2)):
        try:
            g = grasp_mod.out_of_edge_refinement(click, rings, 4.0, params.keypoints, params.ipdic)
        except Exception:
            continue
        j, is_foot, nearest = _nearest_foot(click, ring, params)
        assert (int(g.i1), g.foot) == (j, is_foot)
        cases.add((is_foot, j == nearest))
    assert {(True, True), (True, False), (False, True)} <= cases  # incl. a foot other than the nearest point


def test_plan_keypoints_reuses_the_grasp_outlines_with_the_same_result(params):
    from suture_perception.pipeline import detect as D

    curve = loop()
    img = render(curve, width=3.5, seed=4)
    g = int(0.85 * len(curve))
    n, _ = _normal_at(curve, g)
    left = D.detect(img, curve[0] + [20.0, -25.0], curve[g] + 30.0 * n, params).left
    closed, holes, click = left.contour, left.holes, curve[g] + 30.0 * n
    rings = rings_mod.Rings([closed] + holes)
    grasp = grasp_mod.refine_grasp(rings, click, left.thread_width, params.keypoints, params.ipdic)
    assert grasp.rings is rings
    shared = K.plan_keypoints(closed, holes, left.tip, click, left.thread_width, params.keypoints, params.ipdic,
                              grasp=grasp)
    own = K.plan_keypoints(closed, holes, left.tip, click, left.thread_width, params.keypoints, params.ipdic)
    assert len(shared.keypoints) >= 5 and len(shared.extra) >= 3       # the traced (loop) path
    np.testing.assert_array_equal(shared.keypoints, own.keypoints)
    np.testing.assert_array_equal(shared.extra, own.extra)


@pytest.mark.parametrize("seed", [8, 15, 25])
def test_trace_recaptures_the_thread_after_a_curving_crossing(params, scene_cache, seed):
    """Synthetic crossings whose strand leaves the crossing curving (the bridge drifts off beside
    it, the recapture section is off-centre; seed 25: a shallow crossing within which the strand
    bends, which only straight predictions in half-width steps get through on the second pass):
    the tip -> grasp key points still follow the thread round its loop and through both passes of
    the crossing, in order, without a stretch skipped."""
    from suture_perception.pipeline.detect import detect

    tr = scene_cache.get("crossing", seed).truth
    curve = np.asarray(tr["centreline_left"], float)
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.arange(0.0, s[-1], 0.1)
    dense = np.stack([np.interp(at, s, curve[:, 0]), np.interp(at, s, curve[:, 1])], 1)
    res = detect(scene_cache.get("crossing", seed).left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params)
    arcs = _ordered_arcs(res.left.keypoints, dense)
    assert np.all(arcs >= 0) and np.all(np.diff(arcs) > 0)
    assert np.diff(arcs).max() < 2 * params.keypoints.eta_2 + 5


def test_within_is_the_tree_query_mask():
    """``_within`` (one query in four, the rest by the triangle inequality) gives the mask of
    ``cKDTree.query`` with ``distance_upper_bound``, also for points exactly at the radius."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    ring = outline(arc(), 4.0)
    centres = arc()[::25] + rng.normal(0.0, 1.5, (len(arc()[::25]), 2))
    tree = cKDTree(centres)
    on_circle = centres[7] + 5.0 * np.array([[0.6, 0.8], [-0.8, 0.6], [1.0, 0.0]])  # |d| = 5 exactly
    for pts in (ring, np.vstack([ring[:40], on_circle, ring[40:80]])):
        for r in (2.0, 5.0, 9.5):
            expect = np.isfinite(tree.query(pts, distance_upper_bound=r)[0])
            np.testing.assert_array_equal(centreline._within(tree, pts, r), expect)
    assert centreline._within(tree, np.zeros((0, 2)), 3.0).shape == (0,)


def test_rings_near_is_the_tree_ball_query():
    """``Rings.near`` (a scan, optionally of a candidate subset) and ``Rings.near_many`` (a scan of
    a crop round close centres, else of the runs of outline points near each centre) give the
    tree's ball query, sorted, also for points exactly at the radius."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    rings = rings_mod.Rings([outline(arc(), 4.0), loop()[::3]])
    tree = cKDTree(rings.points)
    centres = rings.points[::97] + rng.normal(0.0, 2.0, (len(rings.points[::97]), 2))
    on_circle = rings.points[11] + 5.0 * np.array([[0.6, 0.8], [-0.8, 0.6]])  # |d| = 5 exactly
    for r in (3.0, 5.0, 12.5):
        for c in np.vstack([centres, on_circle]):
            expect = np.sort(tree.query_ball_point(c, r))
            np.testing.assert_array_equal(rings.near(c, r), expect)
            np.testing.assert_array_equal(rings.near(c, r, rings.near(c, r + 4.0)), expect)
    # close together (a crop), spread out, many (runs; on the circle too)
    for cs in (on_circle, rings.points[200:230], centres, np.vstack([rings.points[::3], on_circle])):
        for r in (5.0, 9.5):
            fresh = rings_mod.Rings(list(rings))
            idx, lens = fresh.near_many(cs, r)
            expect = [np.sort(q) for q in tree.query_ball_point(cs, r)]
            np.testing.assert_array_equal(lens, [len(q) for q in expect])
            np.testing.assert_array_equal(idx, np.concatenate(expect))


def test_past_centres_loop_test_is_the_distance_to_every_held_centre():
    """``_PastCentres`` (a grid) answers as the distance to every held centre, while the tracer
    holds more centres, steps back and rewrites the later ones."""
    rng = np.random.default_rng(5)
    pts = [tuple(p) for p in np.cumsum(rng.normal(0.0, 2.0, (300, 2)), axis=0) + 50.0]
    past = centreline._PastCentres(pts, 8.0)
    n = 0
    for _ in range(600):
        n = int(np.clip(n + rng.integers(-2, 4), 0, len(pts) - 1))
        past.hold(n)
        if rng.random() < 0.2:  # the tracer rewrites a centre it no longer holds
            j = int(rng.integers(n, len(pts)))
            pts[j] = tuple(np.asarray(pts[j]) + rng.normal(0.0, 3.0, 2))
        c, r = np.asarray(pts[int(rng.integers(len(pts)))]) + rng.normal(0.0, 3.0, 2), float(rng.uniform(1.0, 12.0))
        held = np.array(pts[:n]).reshape(-1, 2) - c
        assert past.clear_of(float(c[0]), float(c[1]), r) == bool(np.all((held ** 2).sum(axis=1) > r * r))


def test_tracer_sections_are_the_nearest_line_crossings():
    """The tracer's cross-sections give the outline crossings nearest to the section centre on
    either side within reach, as ``line_crossings`` finds them."""
    rng = np.random.default_rng(7)
    ring = outline(arc(), 4.0)
    rings = rings_mod.Rings([ring])
    sections = centreline._Sections(rings, 30.0)
    for q in ring[::37] + rng.normal(0.0, 3.0, (len(ring[::37]), 2)):
        ang = rng.uniform(0, 2 * np.pi)
        n = np.array([np.cos(ang), np.sin(ang)])
        neg, pos = sections(float(q[0]), float(q[1]), float(n[0]), float(n[1]), 8.0)
        ts = np.array([c.t for c in rings_mod.line_crossings(rings, q, n, -8.0, 8.0)])
        want_neg, want_pos = ts[ts < 0].max(initial=-np.inf), ts[ts > 0].min(initial=np.inf)
        assert (neg is None) == np.isinf(want_neg) and (pos is None) == np.isinf(want_pos)
        assert neg is None or neg == pytest.approx(want_neg, abs=1e-9)
        assert pos is None or pos == pytest.approx(want_pos, abs=1e-9)


def _section_elementwise(rings, qx, qy, n0, n1, reach):
    """A tracer section evaluated element by element over every outline segment."""
    xa, xb, ya, yb = rings.segments
    c = n0 * qy - n1 * qx
    ha, hb = ya * n0 - xa * n1 - c, yb * n0 - xb * n1 - c
    hit = ha * hb <= 0
    ha, hb, xa, xb, ya, yb = (v[hit] for v in (ha, hb, xa, xb, ya, yb))
    f = np.where(ha == hb, 0.0, ha / np.where(ha == hb, 1.0, ha - hb))
    t = (xa + f * (xb - xa) - qx) * n0 + (ya + f * (yb - ya) - qy) * n1
    neg, pos = t[(t >= -reach) & (t < 0)], t[(t > 0) & (t <= reach)]
    return float(neg.max()) if len(neg) else None, float(pos.min()) if len(pos) else None


def test_tracer_sections_equal_the_elementwise_evaluation():
    """The sections' candidates (a matrix product, within its slack) miss no crossing: the result
    is, bit for bit, the element-wise evaluation's, also for lines through outline vertices
    (a distance exactly zero) and along an outline edge, and after the disc moves ahead."""
    rng = np.random.default_rng(3)
    ring = np.round(outline(arc(), 4.0) * 2.0) / 2.0  # half-pixel vertices, like upsampled contours
    rings = rings_mod.Rings([ring])
    sections = centreline._Sections(rings, 30.0)
    for i in range(0, len(ring), 23):
        edge = ring[(i + 1) % len(ring)] - ring[i]
        for n in (edge[::-1] * (1.0, -1.0), edge, rng.normal(size=2), np.array([0.0, 1.0])):
            n0, n1 = (float(v) for v in n / max(np.linalg.norm(n), 1e-12))
            for q in (ring[i], ring[i] + rng.normal(0.0, 2.0, 2)):
                qx, qy = float(q[0]), float(q[1])
                assert sections(qx, qy, n0, n1, 8.0) == _section_elementwise(rings, qx, qy, n0, n1, 8.0)


def _band_of(mask):
    from suture_perception.left.binarize import Band

    return Band(mask=mask, darkness=mask.astype(np.float32), x0=0, y0=0, scale=1, threshold=0.5)


def _outlines(mask):
    from suture_perception.left.contour import three_layer_contour, trace_contours

    return [c.astype(float) for c in trace_contours(three_layer_contour(mask, 50), 8)]


def _pieces(segments, width=4, shape=(120, 260)):
    import cv2

    mask = np.zeros(shape, np.uint8)
    for a, b in segments:
        cv2.line(mask, a, b, 1, width)
    return mask


@pytest.mark.parametrize("gap", [3, 6, 10])
def test_bridge_gaps_joins_a_thread_broken_by_a_short_gap(params, gap):
    """A 4 px thread with a 3-10 px gap (a glint): the two pieces' facing ends are joined in the mask
    and traced again as one outline running the whole thread."""
    mask = _pieces([((20, 60), (120, 61)), ((120, 61), (230, 64))])
    mask[:, 120:120 + gap] = 0
    band = _band_of(mask)
    contours = _outlines(band.mask)
    assert len(contours) == 2
    bridged, out = gaps.bridge_gaps(band, contours, params.keypoints, params.ccic, params.contour)
    assert len(out) == 1 and bridged.mask[61, 120 + gap // 2] == 1
    xs = out[0][:, 0]
    assert xs.min() < 20 and xs.max() > 229


@pytest.mark.parametrize("case", ["too_far", "side_by_side", "end_at_a_side", "off"])
def test_bridge_gaps_leaves_pieces_that_do_not_continue_each_other(params, case):
    """No bridge across more than ``bridge_widths`` widths, between parallel pieces side by side, from an
    end to the side of another piece, or with bridging off."""
    segments = {
        "too_far": [((20, 60), (108, 60)), ((132, 60), (230, 60))],       # 20 px: five widths
        "side_by_side": [((20, 40), (120, 40)), ((20, 52), (120, 52))],
        "end_at_a_side": [((20, 60), (120, 60)), ((126, 20), (126, 100))],
        "off": [((20, 60), (118, 60)), ((128, 60), (230, 60))],
    }[case]
    p = params.replace(keypoints__bridge_widths=0.0) if case == "off" else params
    band = _band_of(_pieces(segments))
    contours = _outlines(band.mask)
    bridged, out = gaps.bridge_gaps(band, contours, p.keypoints, p.ccic, p.contour)
    assert bridged is band and out is contours


def test_thread_ends_of_a_straight_piece(params):
    """Both ends of a straight piece: apex at the cap, axis out of it, width the piece's."""
    band = _band_of(_pieces([((40, 60), (200, 60))], width=5))
    (outline,) = _outlines(band.mask)
    ends = gaps.thread_ends(outline, 0, 8.0, np.radians(120.0), params.keypoints.bridge_max_ends)
    ends = sorted(ends, key=lambda e: e.apex[0])
    assert len(ends) == 2
    assert ends[0].apex[0] < 40 and ends[1].apex[0] > 200
    assert ends[0].axis[0] < -0.95 and ends[1].axis[0] > 0.95
    assert 4.0 <= ends[0].width <= 6.5


@pytest.mark.parametrize("given_axis,spurs", [(True, True), (False, True), (True, False), (False, False)])
def test_no_key_point_on_the_fibres_ahead_of_the_tip(given_axis, spurs):
    """A 9 px thread whose outline's apex is a 45 px bundle of loose fibres: the walk starts at that
    apex; with the thread's axis at the tip given, the key points on the fibres ahead of the
    centreline's end are dropped (``_behind_tip``); without it, the walk out along the fibres and back
    past the tip is a spur (``_without_spurs``); with neither, the first key point lies on them."""
    import cv2

    from suture_perception.left import ccic, ccic_tip

    params = load_params()
    m = np.zeros((300, 300), np.uint8)
    cv2.line(m, (150, 150), (150, 299), 1, 9)
    cv2.line(m, (149, 152), (147, 105), 1, 2)
    cv2.line(m, (151, 152), (151, 105), 1, 2)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    ring = max(contours, key=len)[:, 0, :].astype(float)
    closed = ccic.close_from_tip(ring, int(np.argmin(ring[:, 1])))
    tip, width, axis = ccic_tip.centreline_tip(closed, 1, params.ccic.tip_offset, params.ccic.fibre_ratio,
                                               body=(9.0, 8.0))
    cfg = params.keypoints if spurs else params.replace(keypoints__spur_turn_deg=180.0).keypoints
    kp = K.plan_keypoints(closed, [], tip, np.array([165.0, 260.0]), width, cfg, params.ipdic,
                          tip_axis=axis if given_axis else None)
    ahead = kp.keypoints[1:-1, 1] < tip[1]
    assert (not ahead.any()) == (given_axis or spurs)
    assert len(kp.keypoints) >= 4


@pytest.mark.parametrize("apex_x, dropped", [(102.5, 0), (140.0, 2)])
def test_points_ahead_of_the_tip_are_dropped_only_after_a_fibre(apex_x, dropped):
    """A thread that curls back right after its tip (the outline's apex half a width from the
    centreline's end) has walk points ahead of the tip along its axis, and keeps them; with the apex
    on a fibre 40 px out (more than 1.5 widths), the leading points ahead of the tip are dropped."""
    tip, axis, width = np.array([100.0, 50.0]), np.array([1.0, 0.0]), 5.0
    pts = [np.array([110.0, 60.0]), np.array([104.0, 48.0]), np.array([90.0, 50.0]), np.array([120.0, 70.0])]
    normals = [np.array([0.0, 1.0])] * len(pts)
    kept, kept_n = K._behind_tip(pts, normals, tip, axis, np.array([apex_x, 50.0]), width)
    assert len(kept) == len(pts) - dropped and len(kept_n) == len(kept)
    np.testing.assert_array_equal(kept[0], pts[dropped])


def test_grasp_foot_where_the_thread_is_wider_than_at_its_tip(params):
    """A shadow beside the thread widens its outline from x = 150 on to almost twice the tip's width: the
    band of 0.6-1.4 tip widths keeps only the mid-points before that, and their fit would end short of
    the click's foot; the band scaled with the median pair distance there reaches it."""
    x = np.arange(0.0, 300.0, 0.5)
    top = np.stack([x, np.full_like(x, -2.0)], 1)
    bottom = np.stack([x[::-1], np.where(x[::-1] >= 150.0, 5.5, 2.0)], 1)
    ring = np.vstack([top, bottom])
    rings = rings_mod.Rings([ring])
    click = np.array([165.0, -40.0])
    index = int(np.argmin(np.linalg.norm(top - [165.0, -2.0], axis=1)))
    foot, normal = grasp_mod.local_centreline_foot(click, rings, index, 4.0, params.keypoints)
    assert abs(foot[0] - 165.0) < 2.0
    assert -2.0 < foot[1] < 5.5 and abs(normal[1]) > 0.95


def _with_stub(img, root, direction, length, width, depth=0.8):
    """``img`` with a dark straight side branch of ``width`` from ``root`` along ``direction`` (a vessel stub
    joined to the thread)."""
    seg = root + np.linspace(0.0, length, int(4 * length))[:, None] * direction
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    near = (np.abs(xx - root[0]) < length + width + 4) & (np.abs(yy - root[1]) < length + width + 4)
    d = np.full((h, w), np.inf)
    pts = np.stack([xx[near], yy[near]], 1).astype(float)
    d[near] = centreline_distance(pts, seg)
    alpha = np.clip(width / 2 + 0.5 - d, 0, 1)
    return np.clip(img * (1 - depth * alpha[..., None]), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed, along", [(5, 8.0), (6, 10.0), (7, -9.0)])
def test_grasp_foot_ignores_a_side_branch_nearer_the_click(params, seed, along):
    """A short side branch (a vessel stub as wide as the thread) joins the thread a few pixels from the grasp
    click's foot and points at the click: the outline's nearest point to the click is the branch's end, and a
    fit of all the local mid-points (the branch's included) put the grasp on the branch; without the
    mid-points of the outline's detour round the branch the grasp is the foot on the thread."""
    from suture_perception.pipeline import detect as D

    curve = arc()
    g = int(0.7 * len(curve))
    n, tan = _normal_at(curve, g)
    img = render(curve, width=3.5, seed=seed)
    root = curve[g] + along * tan
    img = _with_stub(img, root, n, 11.0, 3.5)
    left = D.detect(img, curve[0] + [20.0, -25.0], curve[g] + 40.0 * n, params).left
    assert np.linalg.norm(left.grasp - curve[g]) < 2.5
    assert centreline_distance(left.keypoints, curve).max() < 1.5   # no key point on the branch


def test_grasp_foot_at_the_thread_end_keeps_the_end(params):
    """A grasp click beside the thread's far end: the outline turns round the end cap within the fit's window and
    its mid-points on the way back retrace those on the way out; that is no side branch, the foot stays at the
    click (a side branch's detour dropped there ended the fit several pixels short of it)."""
    x = np.arange(0.0, 300.0, 0.5)
    curve = np.stack([x, np.zeros_like(x)], 1)
    ring = outline(curve, 4.0)
    rings = rings_mod.Rings([ring])
    click = np.array([296.0, -40.0])
    g = grasp_mod.out_of_edge_refinement(click, rings, 4.0, params.keypoints, params.ipdic)
    foot, _ = grasp_mod.local_centreline_foot(click, rings, g.i1, 4.0, params.keypoints)
    assert abs(foot[0] - 296.0) < 1.5 and abs(foot[1]) < 1.0
