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

"""Tests of suture_perception.stereo.reconstruction (triangulated pairs -> curve, length, poses)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from suture_perception.errors import InputError, NotFoundError
from suture_perception.params import load_params
from suture_perception.stereo.reconstruction import ReconstructionError, reconstruct
from suture_perception.stereo.depth_fill import crossing_angles

from test_calibration import make_rig

CENTRE = np.array([0.0, 0.0, 0.22])


@pytest.fixture(scope="module")
def rig():
    return make_rig()


@pytest.fixture(scope="module")
def params():
    return load_params().reconstruction


def _with(params, **changes):
    return load_params().replace(**{f"reconstruction__{k}": v for k, v in changes.items()}).reconstruction


def circle(n=66, frac=0.97, tilt_deg=30.0):
    """Arc of a 132 mm circle (radius 21 mm), tilted about x; length R * angle."""
    r = 0.132 / (2 * np.pi)
    th = np.linspace(0.0, 2 * np.pi * frac, n)
    tilt = np.deg2rad(tilt_deg)
    X = np.column_stack([r * np.cos(th), r * np.sin(th) * np.cos(tilt), r * np.sin(th) * np.sin(tilt)]) + CENTRE
    return X, r * th[-1]


def helix(n=40, radius=0.008, pitch=0.01, turns=2.0, axis_tilt=1.0):
    th = np.linspace(0.0, 2 * np.pi * turns, n)
    h = pitch * th / (2 * np.pi)
    c, s = np.cos(axis_tilt), np.sin(axis_tilt)
    X = np.column_stack([radius * np.cos(th), radius * np.sin(th) * c + h * s,
                         radius * np.sin(th) * s - h * c]) + CENTRE
    return X, th[-1] * np.hypot(radius, pitch / (2 * np.pi))


def line(n=12):
    a, b = np.array([-0.015, 0.0, 0.20]), np.array([0.02, 0.005, 0.23])  # 35 mm, tilted in depth
    return np.linspace(a, b, n), float(np.linalg.norm(b - a))


@pytest.mark.parametrize("shape", ["circle", "helix", "line", "line2"])
@pytest.mark.parametrize("smoothing", ["depth_spline", "none"])
def test_length_of_known_curves(rig, params, shape, smoothing):
    X, L = {"circle": circle, "helix": helix, "line": line, "line2": lambda: line(2)}[shape]()
    ul, ur = rig.project(X)
    rec = reconstruct(rig, ul, ur, _with(params, smoothing=smoothing))
    assert abs(rec.length - L) / L < 1e-3
    assert rec.reprojection_error < 1e-6
    assert np.abs(rec.raw_points - X).max() < 1e-6
    tol = 1e-6 if smoothing == "none" else 5e-5  # depth smoothing may move the ends slightly
    assert np.linalg.norm(rec.points[0] - X[0]) < tol and np.linalg.norm(rec.points[-1] - X[-1]) < tol
    step = np.linalg.norm(np.diff(rec.points, axis=0), axis=1)
    assert np.abs(step - params.sample_spacing_m).max() < 0.1 * params.sample_spacing_m
    assert rec.path_orientations.shape == (len(rec.points), 4)


def test_depth_smoothing_reduces_noise_lengthening(rig, params):
    """Right key points with 0.3 px noise: the raw polyline is ~2 % too long, the depth
    smoothing brings the 132 mm circle back within 0.5 %."""
    X, L = circle()
    ul, ur = rig.project(X)
    raw_err, smooth_err = [], []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        urn = ur + rng.normal(0.0, 0.3, ur.shape)
        uln = ul + rng.normal(0.0, 0.15, ul.shape)
        raw_err.append(reconstruct(rig, uln, urn, _with(params, smoothing="none")).length / L - 1)
        smooth_err.append(reconstruct(rig, uln, urn, params).length / L - 1)
    assert np.mean(raw_err) > 0.01
    assert abs(np.mean(smooth_err)) < 0.005


def test_outlier_depth_is_refitted(rig, params):
    X, L = line(15)
    ul, ur = rig.project(X)
    ur[7, 0] += 4.5  # one mismatched right key point along the epipolar direction (over 6 sigmas)
    rec = reconstruct(rig, ul, ur, params)
    assert abs(rec.length - L) / L < 0.003
    assert np.linalg.norm(rec.keypoints_3d[7] - X[7]) < 1e-4
    plain = reconstruct(rig, ul, ur, _with(params, smoothing="none"))
    assert abs(plain.length - L) / L > 0.01


def test_lifted_key_point_the_right_image_confirms_is_kept(rig, params):
    """A stretch lifted 2 mm towards the camera and sampled once at its top looks like a depth
    outlier to its neighbours; when the depth they give it would put its right image off the
    right thread (``on_right_thread``), it is kept, and a mismatch the right image cannot refute is still refitted.
    The thread crosses the epipolar lines steeply (a depth change moves its right image across the thread)."""
    X, _ = line(15)
    X = X[:, [1, 0, 2]]  # the same line turned across the epipolar lines
    X[7, 2] -= 0.002
    ul, ur = rig.project(X)
    true_length = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())

    def on_thread(uv):  # the right thread: the true right key points and 1.5 px round them
        return np.min(np.linalg.norm(np.asarray(uv)[:, None] - ur[None], axis=2), axis=1) <= 1.5
    flattened = reconstruct(rig, ul, ur, params)
    flat_error = np.linalg.norm(flattened.keypoints_3d[7] - X[7])
    assert flat_error > 1.5e-3  # taken for an outlier without the right image: its neighbours' depth
    kept = reconstruct(rig, ul, ur, params, on_thread)  # kept (the smoothing still pulls a lone spike)
    assert np.linalg.norm(kept.keypoints_3d[7] - X[7]) < 0.5 * flat_error
    assert flattened.length < kept.length < true_length * 1.01  # the lift lengthens the thread
    X, L = line(15)
    X = X[:, [1, 0, 2]]
    ul, ur = rig.project(X)
    bad = ur.copy()
    bad[7, 0] += 2.5  # a mismatch: the neighbours' depth puts it back on the thread
    rec = reconstruct(rig, ul, bad, params, on_thread)
    assert np.linalg.norm(rec.keypoints_3d[7] - X[7]) < 1e-4


def test_doubtful_depth_fades_continuously():
    """One depth of a smooth profile moved in small steps from a clear measurement to a clear mismatch (2 to 8
    sigmas of its neighbours' prediction): its weight falls from 1 to 0 with no step over a tenth (a hard outlier
    test drops it at once), and the smoothed depth there moves from the measurement to the neighbours' curve."""
    from suture_perception.stereo.depth_weights import _depth_weights
    from suture_perception.stereo.reconstruction import _smooth_depths

    t = np.linspace(0.0, 1.0, 15)
    base = 0.2 + 0.01 * t ** 2
    sigma = np.full(15, 1e-4)
    weights, fitted = [], []
    for k in np.linspace(2.0, 8.0, 121):
        depth = base.copy()
        depth[7] += k * 1.2 * sigma[7]  # the prediction's sigma: its own and half of each neighbour's
        weights.append(_depth_weights(t, depth, sigma, 4.0)[7])
        fitted.append(_smooth_depths(t, depth, sigma, 4.0)[7] - base[7])
    weights, fitted = np.array(weights), np.array(fitted)
    assert weights[0] == 1.0 and weights[-1] == 0.0
    assert np.abs(np.diff(weights)).max() < 0.1
    assert abs(fitted[-1]) < 0.2 * sigma[7] < fitted[0]


def test_poses(rig, params):
    X, _ = circle(40, 0.6)
    ul, ur = rig.project(X)
    rec = reconstruct(rig, ul, ur, params)
    for q, p in [(rec.tip_pose.orientation, rec.tip_pose.position),
                 (rec.grasp_pose.orientation, rec.grasp_pose.position)]:
        assert abs(np.linalg.norm(q) - 1) < 1e-9
    R = Rotation.from_quat(rec.path_orientations).as_matrix()  # (N, 3, 3), columns = axes
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-9
    assert np.allclose(np.linalg.det(R), 1.0)
    x, z = R[:, :, 0], R[:, :, 2]
    # x along the tangent, pointing from tip towards grasp
    chord = np.gradient(rec.points, axis=0)
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", x, chord).min() > 0.999
    # z towards the camera: the most camera-facing direction orthogonal to x
    view = -rec.points / np.linalg.norm(rec.points, axis=1, keepdims=True)
    expect = view - np.einsum("ij,ij->i", view, x)[:, None] * x
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", z, expect).min() > 1 - 1e-9
    assert np.allclose(rec.tip_pose.position, X[0], atol=1e-6)
    assert np.allclose(rec.grasp_pose.position, X[-1], atol=1e-6)
    assert np.allclose(rec.tip_pose.orientation, rec.path_orientations[0])
    js = rec.grasp_pose.to_json()
    assert len(js["position"]) == 3 and len(js["orientation"]) == 4


def test_pose_z_into_scene_is_the_approach_axis(rig, params):
    """``pose_z: into_scene``: the same x, z along the viewing ray (away from the camera), right-handed."""
    X, _ = circle(40, 0.6)
    ul, ur = rig.project(X)
    towards = reconstruct(rig, ul, ur, params)
    into = reconstruct(rig, ul, ur, _with(params, pose_z="into_scene"))
    Rt = Rotation.from_quat(towards.path_orientations).as_matrix()
    Ri = Rotation.from_quat(into.path_orientations).as_matrix()
    assert np.allclose(np.linalg.det(Ri), 1.0)
    assert np.allclose(Ri[:, :, 0], Rt[:, :, 0], atol=1e-9)
    assert np.allclose(Ri[:, :, 1:], -Rt[:, :, 1:], atol=1e-9)
    ray = into.points / np.linalg.norm(into.points, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", Ri[:, :, 2], ray).min() > 0.5  # pointing into the scene
    assert np.allclose(Rotation.from_quat(into.grasp_pose.orientation).as_matrix(), Ri[-1])


def test_tangent_along_viewing_ray_still_orthonormal(rig, params):
    """A thread pointing straight at the camera: z falls back to a valid orthogonal axis."""
    d = CENTRE / np.linalg.norm(CENTRE)
    X = CENTRE + np.outer(np.linspace(0, 0.01, 2), d) + [[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0]]
    from suture_perception.stereo.reconstruction import orientations

    q = orientations(X, np.tile(d, (2, 1)))
    R = Rotation.from_quat(q).as_matrix()
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-9
    assert np.allclose(R[:, :, 0], d)


def test_duplicates_merged(rig, params):
    X, L = line(8)
    ul, ur = rig.project(X)
    ul2 = np.insert(ul, [3, 3, 8], ul[[3, 3, 7]] + 0.01, axis=0)
    ur2 = np.insert(ur, [3, 3, 8], ur[[3, 3, 7]] + 0.01, axis=0)
    rec = reconstruct(rig, ul2, ur2, params)
    assert len(rec.raw_points) == 8
    assert abs(rec.length - L) / L < 1e-3


def test_bad_inputs(rig, params):
    X, _ = line(5)
    ul, ur = rig.project(X)
    bad = ul.copy()
    bad[2, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        reconstruct(rig, bad, ur, params)
    with pytest.raises(InputError, match="shape"):
        reconstruct(rig, ul, ur[:-1], params)
    with pytest.raises(InputError, match="at least 2"):
        reconstruct(rig, ul[:1], ur[:1], params)
    with pytest.raises(InputError, match="coincide"):
        reconstruct(rig, np.repeat(ul[:1], 4, axis=0), np.repeat(ur[:1], 4, axis=0), params)


def test_reprojection_error_rejected(rig, params):
    X, _ = line(6)
    ul, ur = rig.project(X)
    ur_bad = ur + [0.0, 12.0]  # 12 px off the epipolar lines: the pairs do not match
    with pytest.raises(ReconstructionError, match="reprojection") as exc:
        reconstruct(rig, ul, ur_bad, params)
    assert isinstance(exc.value, NotFoundError) and "\n" not in str(exc.value)
    rec = reconstruct(rig, ul, ur_bad, _with(params, max_reprojection_error_px=20.0))
    assert 5.0 < rec.reprojection_error < 7.0


def test_quaternions_of_rotation_matrices_in_every_branch():
    """``_quaternions``: unit quaternions of the given rotations, for matrices where the trace
    leads and where each of the three diagonal elements does (half turns about x, y and z)."""
    from suture_perception.stereo.reconstruction import _quaternions

    rng = np.random.default_rng(11)
    near_half_turns = [Rotation.from_rotvec(np.pi * 0.98 * np.eye(3)[i] + rng.normal(0.0, 0.05, 3)) for i in range(3)]
    m = np.concatenate([Rotation.random(200, random_state=3).as_matrix(), np.eye(3)[None]]
                       + [r.as_matrix()[None] for r in near_half_turns])
    leading = np.argmax(np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], np.trace(m, axis1=1, axis2=2)]), axis=0)
    assert set(leading) == {0, 1, 2, 3}
    q = _quaternions(m)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert np.allclose(Rotation.from_quat(q).as_matrix(), m, atol=1e-12)


def test_mismatch_where_the_thread_crosses_the_epipolar_lines_is_refitted(rig, params):
    """A thread across the epipolar lines (vertical in the image, the baseline horizontal) with one right key
    point 1.8 px off along its epipolar line: under ``outlier_sigma`` (4) sigmas of the prediction from its
    neighbours with a constant 0.5 px error along the line (kept: the curve dips), over them with the 0.3 px
    error across a thread that crosses the lines at right angles (``across_noise_px``): refitted."""
    a, b = np.array([0.0, -0.015, 0.20]), np.array([0.003, 0.02, 0.23])
    X = np.linspace(a, b, 15)
    L = float(np.linalg.norm(b - a))
    ul, ur = rig.project(X)
    ur = ur + np.random.default_rng(3).normal(0.0, 0.1, ur.shape)
    ur[7, 0] += 1.8
    constant = reconstruct(rig, ul, ur, _with(params, across_noise_px=0.0))
    crossing = reconstruct(rig, ul, ur, params)
    assert np.linalg.norm(constant.keypoints_3d[7] - X[7]) > 3e-4
    assert np.linalg.norm(crossing.keypoints_3d[7] - X[7]) < 1e-4
    assert abs(crossing.length - L) / L < abs(constant.length - L) / L


def test_depth_error_of_a_pair_across_the_epipolar_lines(rig, params):
    """``depth_sigmas``: a pair of a thread across the epipolar lines has the depth error of ``across_noise_px``;
    one along them (the baseline's direction) that of ``disparity_noise_px``, as with ``across_noise_px`` 0."""
    from suture_perception.stereo.reconstruction import depth_sigmas

    z = np.full(5, 0.2)
    across = rig.project(np.linspace([0.0, -0.01, 0.2], [0.0, 0.01, 0.2], 5))[0]
    along = rig.project(np.linspace([-0.01, 0.0, 0.2], [0.01, 0.0, 0.2], 5))[0]
    assert params.across_noise_px < params.disparity_noise_px
    assert np.allclose(depth_sigmas(rig, across, z, params), rig.depth_error(z, params.across_noise_px), rtol=0.05)
    for pts, cfg in ((along, params), (across, _with(params, across_noise_px=0.0))):
        assert np.allclose(depth_sigmas(rig, pts, z, cfg), rig.depth_error(z, params.disparity_noise_px))


def _shifted_along_epipolar(calib, kl, kr, i, px):
    """``kr`` with its point ``i`` moved ``px`` along its epipolar line (away from the camera)."""
    z = calib.triangulate(kl[i:i + 1], kr[i:i + 1])[0][0, 2]
    ray = np.append(calib.left.undistort_normalized(kl[i:i + 1])[0], 1.0)
    q = calib.project(np.vstack([ray * z, ray * z * 1.01]))[1]
    out = kr.copy()
    out[i] += px * (q[1] - q[0]) / np.linalg.norm(q[1] - q[0])
    return out


@pytest.mark.parametrize("scenario, seed", [("1x", 2), ("tissue_40", 1)])  # threads crossing the lines at 56-81 deg
def test_mismatch_on_a_synthetic_thread_is_refitted(scene_cache, scenario, seed):
    """Generated scenes' own key point pairs (``detect``), one right key point at a time moved 1.8 px along its
    epipolar line where the thread crosses the lines at over 60 deg (under 4 sigmas of a constant 0.5 px error
    along the line, over 4 of a 0.3 px error across the thread): with ``across_noise_px`` the length stays
    closer to the unperturbed one's in most of them (the median change at most half the constant model's)."""
    from suture_perception.pipeline.detect import detect
    from suture_perception.stereo.depth_fill import crossing_angles

    scene = scene_cache(scenario, seed)
    p = load_params()
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], p, right=scene.right, calib=scene.calib)
    ok = np.all(np.isfinite(res.keypoints_right), axis=1)
    kl, kr = res.left.keypoints[ok], res.keypoints_right[ok]
    steep = np.flatnonzero(crossing_angles(scene.calib, scene.calib.left.undistort(kl)) > np.radians(60.0))
    steep = steep[(steep > 1) & (steep < len(kl) - 2)]
    assert len(steep) >= 5
    change = {}
    for noise in (0.0, 0.3):
        cfg = _with(p.reconstruction, across_noise_px=noise)
        clean = reconstruct(scene.calib, kl, kr, cfg).length
        change[noise] = [abs(reconstruct(scene.calib, kl, _shifted_along_epipolar(scene.calib, kl, kr, i, 1.8), cfg)
                             .length / clean - 1.0) for i in steep]
    assert np.median(change[0.3]) < np.median(change[0.0]) / 2.0


def test_lone_spike_near_the_epipolar_lines_is_refitted(rig, params):
    """A left key point centred 2.5 px beside the centreline of a frayed thread that runs near the epipolar
    lines: its epipolar line meets the right thread far along it, a lone depth spike. At its neighbours'
    depth its right image falls beside the (thin) right thread too, as the left point is beside the left
    one: that test cannot tell the depth there (``refute_min_sine``), and the spike is refitted."""
    X, _ = line(13)
    ul, ur = rig.project(X)
    dense = np.column_stack([np.interp(np.linspace(0, len(ur) - 1, 2000), np.arange(len(ur)), ur[:, k])
                             for k in range(2)])
    off = ul.copy()
    off[6, 1] += 2.5  # beside the left centreline, across the thread (which runs within 20 deg of the rows)
    kr = ur.copy()
    row = np.argsort(dense[:, 1])
    y = off[6, 1] - ul[6, 1] + ur[6, 1]
    kr[6] = np.interp(y, dense[row, 1], dense[row, 0]), y  # where its epipolar line (a row) meets the thread
    true = reconstruct(rig, ul, ur, params)

    def on_thread(uv):  # the right thread, 3 px wide
        return np.min(np.linalg.norm(np.asarray(uv)[:, None] - dense[None], axis=2), axis=1) <= 1.5
    sine = np.sin(crossing_angles(rig, rig.left.undistort(off)))
    assert sine[6] < params.refute_min_sine
    assert on_thread(kr[6:7])[0] and not on_thread(rig.project(np.array([[*rig.left.undistort_normalized(
        off[6:7])[0], 1.0]]) * X[6, 2])[1])[0]  # the spike on the right thread; the true depth beside it
    spike = reconstruct(rig, off, kr, _with(params, refute_min_sine=0.0), on_thread)
    fixed = reconstruct(rig, off, kr, params, on_thread)
    assert abs(spike.keypoints_3d[6, 2] - X[6, 2]) > 1e-3  # kept when every angle refutes
    assert abs(fixed.keypoints_3d[6, 2] - X[6, 2]) < 2e-4
    assert abs(fixed.length - true.length) < 0.25 * abs(spike.length - true.length)
