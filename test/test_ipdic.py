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

"""IPdIC: affine from three pairs (Eq. 10-12), maximum virtual triangle (Eq. 13), iteration."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from suture_perception.errors import InputError, NotFoundError
from suture_perception.stereo.affine import (_affine_exact, _affine_points, affine_from_pairs, apply_affine,
                                             max_virtual_triangle, triangle_shape)
from suture_perception.stereo.depth_fill import crossing_angles


def _affine_camera(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random affine camera x = A X + t (Eq. 11)."""
    return rng.normal(size=(2, 3)) * 800.0, rng.normal(size=2) * 300.0


def test_affine_from_pairs_exact_for_points_on_the_plane():
    rng = np.random.default_rng(1)
    al, tl = _affine_camera(rng)
    ar, tr = _affine_camera(rng)
    # a 3D plane: origin + s * e1 + t * e2
    o, e1, e2 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    st = rng.uniform(-1, 1, size=(10, 2))
    X = o + st[:, :1] * e1 + st[:, 1:] * e2
    xl, xr = X @ al.T + tl, X @ ar.T + tr
    h = affine_from_pairs(xl[:3], xr[:3], 0.05)
    assert h.shape == (2, 3)
    np.testing.assert_allclose(apply_affine(h, xl), xr, atol=1e-6)


def test_affine_from_pairs_perspective_rig_is_close_for_nearby_point():
    """Corollary: with a real pinhole pair a point near the three plane points follows the affine."""
    K = np.array([[2200.0, 0, 768], [0, 2200.0, 512], [0, 0, 1]])
    ang = np.deg2rad(6.0)
    R = np.array([[np.cos(ang), 0, -np.sin(ang)], [0, 1, 0], [np.sin(ang), 0, np.cos(ang)]])
    T = np.array([-0.03, 0.0, 0.002])

    def proj(X, R_, T_):
        x = (X @ R_.T + T_) @ K.T
        return x[:, :2] / x[:, 2:]

    tri = np.array([[0.0, 0.0, 0.2], [0.004, 0.0, 0.201], [0.0, 0.004, 0.199]])
    near = np.array([[0.0015, 0.0012, 0.2]])  # near the three, on their plane to ~0.1 mm
    xl, xr = proj(tri, np.eye(3), np.zeros(3)), proj(tri, R, T)
    h = affine_from_pairs(xl, xr, 0.05)
    pred = apply_affine(h, proj(near, np.eye(3), np.zeros(3)))
    assert np.linalg.norm(pred - proj(near, R, T)) < 0.5


@pytest.mark.parametrize(
    "tri",
    [
        [[0, 0], [10, 10], [20, 20]],          # exactly collinear
        [[0, 0], [100, 0], [50, 0.4]],         # sliver: height 0.4 px over 100 px
        [[5, 5], [5, 5], [9, 1]],              # repeated point
    ],
)
def test_affine_from_pairs_rejects_collinear(tri):
    good = np.array([[0.0, 0], [10, 0], [0, 10]])
    with pytest.raises(InputError):
        affine_from_pairs(np.array(tri, float), good, 0.05)
    with pytest.raises(InputError):
        affine_from_pairs(good, np.array(tri, float), 0.05)


def test_triangle_shape_range():
    assert triangle_shape(np.array([[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])) == pytest.approx(np.sqrt(3) / 2)
    assert triangle_shape(np.array([[0, 0], [1, 1], [3, 3.0]])) == pytest.approx(0.0)


def _alpha_loops(wl, wr, vl, vr):
    """Eq. 13 written out with loops: alpha[i, j] = cross_left(i, j) * cross_right(i, j)."""
    def cross(p, q):
        return p[0] * q[1] - p[1] * q[0]

    n = len(vl)
    out = np.zeros((n, n))
    for i, j in itertools.product(range(n), range(n)):
        out[i, j] = cross(vl[i] - wl, vl[j] - wl) * cross(vr[i] - wr, vr[j] - wr)
    return out


def test_max_virtual_triangle_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(20):
        vl, vr = rng.normal(size=(9, 2)) * 50, rng.normal(size=(9, 2)) * 50
        wl, wr = rng.normal(size=2), rng.normal(size=2)
        raw = _alpha_loops(wl, wr, vl, vr)
        best, pair = -np.inf, None
        for a, b in itertools.combinations(range(9), 2):
            shapes = (triangle_shape(np.array([wl, vl[a], vl[b]])), triangle_shape(np.array([wr, vr[a], vr[b]])))
            if min(shapes) >= 0.05 and raw[a, b] > 0 and raw[a, b] > best:
                best, pair = raw[a, b], (a, b)
        if pair is None:
            with pytest.raises(InputError):
                max_virtual_triangle(wl, wr, vl, vr, 0.05)
            continue
        i, j, alpha = max_virtual_triangle(wl, wr, vl, vr, 0.05)
        assert (i, j) == pair and alpha == pytest.approx(best)


def test_max_virtual_triangle_picks_largest_and_avoids_slivers():
    w = np.array([0.0, 0.0])
    shift = np.array([-300.0, 2.0])  # right image = left shifted (a disparity)
    v_left = np.array(
        [
            [3.0, 0.0],      # 0 \  a small, well-shaped triangle with W
            [0.0, 3.0],      # 1 /
            [400.0, 0.0],    # 2 \  far points almost in the same direction: huge area
            [400.0, 9.0],    # 3 /  (0.5*400*9 = 1800 px^2) but a sliver (shape ~0.02)
            [5.0, 4.0],      # 4 small
        ]
    )
    v_right = v_left + shift
    raw = np.triu(_alpha_loops(w, w + shift, v_left, v_right), 1)
    assert set(np.unravel_index(np.argmax(raw), raw.shape)) == {2, 3}  # Eq. 13 alone picks the sliver
    i, j, alpha = max_virtual_triangle(w, w + shift, v_left, v_right, min_shape=0.05)
    assert {i, j} != {2, 3}
    # brute force over admissible pairs
    best, best_pair = -np.inf, None
    for a, b in itertools.combinations(range(5), 2):
        tl = np.array([w, v_left[a], v_left[b]])
        tr = np.array([w + shift, v_right[a], v_right[b]])
        if triangle_shape(tl) >= 0.05 and triangle_shape(tr) >= 0.05 and raw[a, b] > best:
            best, best_pair = raw[a, b], {a, b}
    assert {i, j} == best_pair and alpha == pytest.approx(best)
    assert triangle_shape(np.array([w, v_left[i], v_left[j]])) >= 0.05
    # without the collinearity guard the sliver would have won by Eq. 13 alone
    i2, j2, _ = max_virtual_triangle(w, w + shift, v_left, v_right, min_shape=0.0)
    assert {i2, j2} == {2, 3}


def test_max_virtual_triangle_all_collinear_raises():
    w = np.zeros(2)
    v = np.array([[1.0, 1.0], [2.0, 2.0], [-3.0, -3.0]])
    with pytest.raises(InputError):
        max_virtual_triangle(w, w, v, v, 0.05)


# ---------------------------------------------------------------------------------------------
# the iteration and the right tip on small self-made stereo renders (independent of synth/)

from scipy.spatial import cKDTree  # noqa: E402

from suture_perception.stereo import far_end, ipdic, rig_geometry, right_tip, tip_windows  # noqa: E402
from suture_perception.stereo.ipdic import MatchConfigs  # noqa: E402
from suture_perception.geometry.calibration import StereoCalibration  # noqa: E402
from suture_perception.pipeline.passes import detect_left  # noqa: E402
from suture_perception.params import ThreadConfigs, load_params  # noqa: E402


def _rig(z: float = 0.2, baseline: float = 0.03, f: float = 2300.0) -> StereoCalibration:
    """Two converging 1536x1024 cameras looking at (0, 0, z), slightly different lenses."""
    import cv2

    K1 = np.array([[f, 0, 770], [0, f, 510], [0, 0, 1.0]])
    K2 = np.array([[f * 1.01, 0, 760], [0, f * 1.01, 515], [0, 0, 1.0]])
    D1 = np.array([-0.04, 0.03, 2e-4, -1e-4, 0.0])
    D2 = np.array([0.03, -0.02, -1e-4, 2e-4, 0.0])
    centre = np.array([baseline, 0.0, 0.0])
    zr = np.array([-baseline, 0.0, z]) / np.hypot(baseline, z)
    xr = np.cross([0.0, 1.0, 0.0], zr)
    xr /= np.linalg.norm(xr)
    R = cv2.Rodrigues(np.array([0.002, 0.001, 0.003]))[0] @ np.vstack([xr, xr * 0 + np.cross(zr, xr), zr])
    return StereoCalibration.from_extrinsics(K1, D1, K2, D2, R, -R @ centre, (1536, 1024))


def _thread(kind: str, n: int = 4000) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    if kind == "straight":
        p0, p1 = np.array([-0.015, -0.006, 0.195]), np.array([0.02, 0.01, 0.205])
        return p0 + s[:, None] * (p1 - p0)
    th = np.pi * (0.2 + 1.2 * s)
    return np.column_stack([0.018 * np.cos(th), 0.012 * np.sin(th) + 0.002, 0.2 + 0.006 * s])


def _draw(img: np.ndarray, uv: np.ndarray, diameter_px: float = 3.2) -> np.ndarray:
    """Darken ``img`` along the polyline ``uv`` (anti-aliased, subpixel, x4 supersampled)."""
    import cv2

    h, w = img.shape[:2]
    canvas = np.zeros((h * 4, w * 4), np.uint8)
    pts = np.round(((uv + 0.5) * 4 - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(canvas, [pts], False, 255, int(round(diameter_px * 4)), cv2.LINE_AA, shift=4)
    m = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    return np.clip(img * (1.0 - 0.8 * m[..., None]), 0, 255).astype(np.uint8)


def _background(seed: int) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    g = cv2.GaussianBlur(rng.normal(0, 4, (1024, 1536)).astype(np.float32), (0, 0), 6) + 170.0
    g += rng.normal(0, 3, g.shape).astype(np.float32)
    return np.repeat(g[..., None], 3, axis=2)


def _stereo_scene(kind: str):
    calib = _rig()
    X = _thread(kind)
    uvl, uvr = calib.project(X)
    return calib, X, uvl, uvr, _draw(_background(0), uvl), _draw(_background(1), uvr)


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.mark.parametrize("kind", ["straight", "curved"])
def test_iteration_matches_key_points(kind, params):
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene(kind)
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    thread = right_tip.find_right_tip(right_img, det, calib, ThreadConfigs.of(params))
    assert np.linalg.norm(thread.tip - uvr[0]) < 2.0
    errors = {}
    for variant, plane in (("paper", "virtual"), ("epipolar", "anchor")):
        p = params.replace(ipdic__variant=variant, ipdic__triangle_plane=plane)
        m = ipdic.match_ipdic(calib, det.keypoints, thread, MatchConfigs.of(p))
        ok = np.all(np.isfinite(m.keypoints), axis=1)
        assert ok.all()
        # every right key point lies on the right thread's centreline...
        d2, _ = cKDTree(uvr).query(m.keypoints)
        assert d2.max() < 1.0
        # ...and, triangulated with its left partner, on the 3D thread
        Xk, _ = calib.triangulate(det.keypoints, m.keypoints)
        errors[variant] = cKDTree(X).query(Xk)[0]
    assert errors["epipolar"].mean() < 0.3e-3 and errors["epipolar"].max() < 1.0e-3
    # the epipolar variant is the more accurate one in 3D (the paper's drifts along the thread)
    assert errors["epipolar"].mean() < errors["paper"].mean()


def test_right_tip_ignores_distractor_on_epipolar_line(params):
    """A second, differently shaped thread whose end lies on the tip's epipolar line."""
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene("curved")
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    path = tip_windows.epipolar_path(calib, det.tip, (0.1, 0.4))
    # distractor end: on the epipolar curve, ~200 px from the true tip; it runs straight up-left
    far = path[np.argmin(np.abs(np.linalg.norm(path - uvr[0], axis=1) - 200.0))]
    s = np.linspace(0.0, 1.0, 600)[:, None]
    distractor = far + s * np.array([-260.0, -330.0])
    img = _draw(right_img, distractor)
    thread = right_tip.find_right_tip(img, det, calib, ThreadConfigs.of(params))
    assert np.linalg.norm(thread.tip - uvr[0]) < 2.0
    # the distractor was a valid candidate (tip on the epipolar line) and lost on Eq. 9
    cors = {("true" if np.linalg.norm(t - uvr[0]) < 5 else "distractor" if np.linalg.norm(t - far) < 8 else "other"): c
            for t, c in thread.scores}
    assert set(cors) >= {"true", "distractor"}
    assert cors["true"] > 0.99 and cors["distractor"] < cors["true"] - 0.05
    # with the true thread erased the distractor is found but correlates badly: rejected at 0.9
    only = _draw(_background(1), distractor)
    alone = right_tip.find_right_tip(only, det, calib, ThreadConfigs.of(params.replace(ipdic__min_correlation=-1.0)))
    assert np.linalg.norm(alone.tip - far) < 8 and alone.correlation < 0.9
    with pytest.raises(NotFoundError):
        right_tip.find_right_tip(only, det, calib, ThreadConfigs.of(params.replace(ipdic__min_correlation=0.9)))


def test_right_tip_searches_at_most_max_windows(params):
    """Texture crossing the epipolar curve gives dozens of windows: only the first
    ``ipdic.max_windows`` along it are searched."""
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene("curved")
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    path = tip_windows.epipolar_path(calib, det.tip, (0.1, 0.4))
    far = path[np.argmin(np.abs(np.linalg.norm(path - uvr[0], axis=1) - 200.0))]
    img = _draw(right_img, far + np.linspace(0.0, 1.0, 600)[:, None] * np.array([-260.0, -330.0]))
    full = right_tip.find_right_tip(img, det, calib, ThreadConfigs.of(params))
    assert np.linalg.norm(full.tip - uvr[0]) < 2.0
    # the windows in order along the curve: the distractor's tip comes before the true tip
    k = int(np.argmin([np.linalg.norm(np.asarray(c) - uvr[0]) for c in full.windows]))
    assert k >= 1 and np.linalg.norm(np.asarray(full.windows[k - 1]) - far) < 10
    few = params.replace(ipdic__max_windows=k, ipdic__min_correlation=-1.0)
    cut = right_tip.find_right_tip(img, det, calib, ThreadConfigs.of(few))
    assert cut.windows == full.windows[:k]
    assert np.linalg.norm(cut.tip - far) < 8 and len(cut.scores) < len(full.scores)


def test_window_bands_from_the_search_crop_are_the_whole_image_bands(params):
    """Every sliding window is binarised on one crop of the right image (even corner, the left band
    shifted to each window plus a margin): the bands are those of the whole image."""
    from suture_perception.left.binarize import binarize
    from suture_perception.left.darkness import ImageDarkness
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene("curved")
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    path = tip_windows.epipolar_path(calib, det.tip, (0.1, 0.4))
    far = path[np.argmin(np.abs(np.linalg.norm(path - uvr[0], axis=1) - 200.0))]
    img = _draw(right_img, far + np.linspace(0.0, 1.0, 600)[:, None] * np.array([-260.0, -330.0]))
    source = ImageDarkness(img, params.binarize)
    window = int(params.ipdic.search_window_px)
    centres = tip_windows._window_centres(path, source, float(det.band.threshold), params.ipdic.tip_epipolar_px,
                                          params.ipdic.search_step_px)
    box = tip_windows._search_crop(centres, det, window, source.shape)
    assert len(centres) >= 2 and box[0] % 2 == 0 and box[1] % 2 == 0
    assert (box[2] - box[0]) * (box[3] - box[1]) < 0.5 * img.shape[0] * img.shape[1]
    crop = source.view(box)
    for c in centres:
        band = tip_windows._window_band(source, crop, ThreadConfigs.of(params), c, window)
        whole = binarize(img, params.binarize, params.contour, params.ccic, params.keypoints, c, None, roi_size=window)
        assert band.box == whole.box and band.threshold == whole.threshold
        np.testing.assert_array_equal(band.mask, whole.mask)
        np.testing.assert_array_equal(band.darkness, whole.darkness)


def test_contour_signature_and_pearson():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    ring = np.column_stack([100 + 40 * np.cos(t), 50 + 10 * np.sin(t)])  # tip = ring[0], the (140, 50) end
    sig = right_tip.contour_signature(ring, 60.0, 16)
    assert sig.shape == (33, 2)
    np.testing.assert_allclose(sig[16], ring[0])
    # Eq. 9 is invariant to the disparity shift and a small scale change...
    assert right_tip.pearson(sig, right_tip.contour_signature(ring * 1.02 + 300, 61.2, 16)) > 0.999
    # ...and to the traversal direction (both contours are oriented by their signed area)
    reversed_ring = np.roll(ring[::-1], 1, axis=0)
    np.testing.assert_allclose(right_tip.contour_signature(reversed_ring, 60.0, 16), sig, atol=1e-9)
    # but not to rotation: the same contour turned by 90 degrees about its tip has zero correlation
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    turned = (ring - ring[0]) @ rot.T + ring[0]
    assert abs(right_tip.pearson(sig, right_tip.contour_signature(turned, 60.0, 16))) < 1e-6


def test_stereo_geometry_undistorted_pixels_of_the_virtual_points(params):
    # the closed-form pinhole pixels equal the undistorted original pixels; the right ones, which only
    # ``triangle_plane: virtual`` uses, are made on first use
    calib = _rig()
    geometry = rig_geometry.StereoGeometry.build(calib, params.ipdic)
    vp = geometry.vp
    np.testing.assert_allclose(geometry.vp_left_u, calib.left.undistort(vp.left), atol=1e-6)
    assert "vp_right_u" not in vars(geometry)
    np.testing.assert_allclose(geometry.vp_right_u, calib.right.undistort(vp.right), atol=1e-6)
    np.testing.assert_allclose(geometry.rays * vp.depth[:, None], vp.X, rtol=1e-12)


def test_stereo_geometry_around_the_key_points_matches_like_the_full_one(params):
    # a new calibration with key points gets V^C only around them (one pair per process: the CLI);
    # Update 1 finds the same neighbours, so the match is the same to the bit; where a key point's
    # neighbours could lie outside that part (near the image border here), the full set is built
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene("curved")
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    full = rig_geometry.StereoGeometry.build(calib, params.ipdic)
    thread = right_tip.find_right_tip(right_img, det, calib, ThreadConfigs.of(params), full)
    want = ipdic.match_ipdic(calib, det.keypoints, thread, MatchConfigs.of(params), full)

    fresh = _rig  # the same calibration as a new object: nothing cached for it yet
    new = fresh()
    part = rig_geometry.stereo_geometry(new, params.ipdic, det.keypoints)
    assert part.vp.box is not None and len(part.vp) < len(full.vp) / 4
    got = ipdic.match_ipdic(new, det.keypoints, thread, MatchConfigs.of(params), part)
    np.testing.assert_array_equal(got.keypoints, want.keypoints)
    np.testing.assert_array_equal(got.predicted, want.predicted)
    assert got.steps == want.steps
    assert rig_geometry.stereo_geometry(new, params.ipdic, det.keypoints) is part  # served again through the guard
    # a call without key points (the node, while idle) builds the full set, used from then on
    whole = rig_geometry.stereo_geometry(new, params.ipdic)
    assert whole.vp.box is None and len(whole.vp) == len(full.vp)
    assert rig_geometry.stereo_geometry(new, params.ipdic, det.keypoints) is whole
    # a part too tight around the key points fails the guard...
    lo, hi = det.keypoints.min(axis=0), det.keypoints.max(axis=0)
    tight = rig_geometry.StereoGeometry.build(calib, params.ipdic, (*(lo - 2.0), *(hi + 2.0)))
    assert not tight.vp.covers(det.keypoints, params.ipdic.triangle_k)
    # ...as does a key point near the right border (few virtual points there): the full set is used
    w, h = calib.left.size
    near_border = np.vstack([det.keypoints, [w - 3.0, h / 2.0]])
    box = (*(near_border.min(axis=0) - 40.0), *(near_border.max(axis=0) + 40.0))
    assert not rig_geometry.StereoGeometry.build(calib, params.ipdic, box).vp.covers(near_border, 12)
    new = fresh()
    fallback = rig_geometry.stereo_geometry(new, params.ipdic, near_border)
    assert fallback.vp.box is None and rig_geometry.stereo_geometry(new, params.ipdic) is fallback
    got = ipdic.match_ipdic(new, det.keypoints, thread, MatchConfigs.of(params), fallback)
    np.testing.assert_array_equal(got.keypoints, want.keypoints)
    # ``triangle_plane: virtual`` (3D neighbours) always takes the full set
    virtual = params.replace(ipdic__triangle_plane="virtual").ipdic
    assert rig_geometry.stereo_geometry(fresh(), virtual, det.keypoints).vp.box is None


def test_batched_affine_prediction_equals_the_affine_map():
    rng = np.random.default_rng(7)
    left3, right3, p = rng.uniform(0, 1000, (20, 3, 2)), rng.uniform(0, 1000, (20, 3, 2)), rng.uniform(0, 1000, (20, 2))
    want = np.array([apply_affine(_affine_exact(a, b), q) for a, b, q in zip(left3, right3, p)])
    got = _affine_points(tuple(left3.transpose(1, 0, 2)), tuple(right3.transpose(1, 0, 2)), p)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)


def test_batched_iteration_equals_step_by_step(params):
    # Each step depends only on the steps before it (the iteration is sequential): matching a prefix
    # of the key points must reproduce the same predictions and steps as matching all of them, even
    # though the epipolar variant evaluates later steps in batches from guessed anchors.
    calib, X, uvl, uvr, left_img, right_img = _stereo_scene("curved")
    det = detect_left(left_img, uvl[0] + [25.0, -20.0], uvl[int(0.7 * len(X))] + [10.0, 12.0], params)
    thread = right_tip.find_right_tip(right_img, det, calib, ThreadConfigs.of(params))
    p = params.replace(ipdic__interpolate_depth=False)
    full = ipdic.match_ipdic(calib, det.keypoints, thread, MatchConfigs.of(p))
    assert len(det.keypoints) >= 12 and full.steps.count(ipdic.MatchStep(ipdic.StepKind.EPIPOLAR)) >= 8
    for m in (2, 5, len(det.keypoints) // 2):
        part = ipdic.match_ipdic(calib, det.keypoints[:m], thread, MatchConfigs.of(p))
        assert part.steps == full.steps[:m]
        np.testing.assert_allclose(part.predicted, full.predicted[:m], atol=1e-9)


def test_crossing_angles_along_and_across_the_epipolar_lines():
    calib = _rig()
    e = calib.epipole_left
    x0 = np.array([700.0, 500.0])
    toward = (e[:2] / e[2] - x0) if abs(e[2]) > 1e-12 else e[:2]
    toward /= np.linalg.norm(toward)
    along = x0 + np.outer(np.arange(10) * 12.0, toward)  # on the epipolar line of x0
    across = x0 + np.outer(np.arange(10) * 12.0, [-toward[1], toward[0]])
    assert np.degrees(crossing_angles(calib, along)).max() < 0.5
    assert np.degrees(crossing_angles(calib, across)).min() > 85.0
    # the left epipole is the image of the right camera's centre: F^T-null
    assert np.linalg.norm(calib.fundamental @ e) < 1e-9 * np.linalg.norm(calib.fundamental) * np.linalg.norm(e)


def test_far_end_window_equals_whole_outline(params, monkeypatch):
    """``far_end`` gives ``centreline_tip`` only the outline near the far end: the same end as with
    the whole (long) outline, at the thread's other end."""
    t = np.linspace(0.0, 1.0, 1500)
    c = np.column_stack([200.0 + 700.0 * t, 300.0 + 120.0 * np.sin(3.0 * t)])  # centreline, tip at t = 0
    tang = np.gradient(c, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    nrm = np.column_stack([-tang[:, 1], tang[:, 0]])
    r = 3.0
    a = np.linspace(0.0, np.pi, 21)[1:-1, None]

    def cap(k: int, sign: float) -> np.ndarray:  # half circle round the end c[k], from +normal to -normal
        return c[k] + r * (np.cos(a) * nrm[k] + sign * np.sin(a) * tang[k])

    # tip apex first, then side +n to the far cap, side -n back, the rest of the tip cap
    tip_cap = cap(0, -1.0)[::-1]
    ring = np.vstack([tip_cap[9:], c + r * nrm, cap(-1, 1.0), (c - r * nrm)[::-1], tip_cap[:9]])
    scale = 2
    windowed = far_end.far_end(ring, scale, params.ccic, params.ipdic)
    monkeypatch.setattr(far_end, "_END_WINDOW_PX", np.inf)  # whole outline
    whole = far_end.far_end(ring, scale, params.ccic, params.ipdic)
    assert np.array_equal(windowed, whole)
    assert np.linalg.norm(whole - c[-1]) < r


def test_geometry_cache_keeps_a_few_calibrations_and_frees_the_others(params):
    """The geometry holds its calibration: with a weak-keyed cache that never let one go (1.2 MB per
    new calibration in a node whose CameraInfo changes, issue #20). Now an LRU of a few."""
    import gc
    import weakref

    K = np.array([[400.0, 0, 160], [0, 400.0, 120], [0, 0, 1]])
    refs = []
    for i in range(8):
        calib = StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3),
                                                  [-0.03 - 0.001 * i, 0.0, 0.0], (320, 240))
        assert rig_geometry.stereo_geometry(calib, params.ipdic).calib is calib
        refs.append(weakref.ref(calib))
        del calib
    gc.collect()
    alive = sum(r() is not None for r in refs)
    assert refs[-1]() is not None and alive <= rig_geometry._GEOMETRY_CACHE.size < len(refs)


def test_match_steps_are_typed_and_print_their_short_form():
    step = ipdic.MatchStep(ipdic.StepKind.ALG3, failed=True, snapped=True)
    assert str(step) == "alg3-failed+epipolar" and step.on_crossing
    assert str(ipdic.MatchStep(ipdic.StepKind.ALG4, dropped=True)) == "alg4+dropped"
    assert str(ipdic.MatchStep(ipdic.StepKind.EPIPOLAR, depth=True)) == "epipolar+depth"
    assert not ipdic.MatchStep(ipdic.StepKind.ALG4).on_crossing


def test_past_grasp_pairs_keep_the_longest_smooth_run(params):
    """``past_grasp.consistent_pairs``: of crossings past the grasp, one caught by texture (its depth
    several mm off its neighbours) breaks the run and is left out; fewer than three smooth ones give
    none (two points do not tell which one is wrong)."""
    from suture_perception.stereo.past_grasp import consistent_pairs

    calib = _rig()
    X = _thread("straight")[::40][:6]  # about 4 px apart, as the samples past a grasp
    X_bad = X.copy()
    X_bad[1, 2] += 0.005  # 5 mm deeper: a crossing of something else
    uvl, uvr = calib.project(X_bad)
    xl, xr = calib.left.undistort(uvl), calib.right.undistort(uvr)
    arcs = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xl, axis=0), axis=1))])
    kept, kl, kr = consistent_pairs(calib, (arcs, xl, xr), params.reconstruction)
    assert np.array_equal(kept, arcs[2:])
    assert len(consistent_pairs(calib, (arcs[:3], xl[:3], xr[:3]), params.reconstruction)[0]) == 0
    smooth_l, smooth_r = (calib.left.undistort(p) for p in calib.project(X))
    assert len(consistent_pairs(calib, (arcs, smooth_l, smooth_r), params.reconstruction)[0]) == 6
