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

"""The tracked grasp's depth filter (``ros.track_depth``): the Kalman steps, the end of the curve moved along its
rays, the prior choosing only between depths the grasp patch supports, and the operator feeding the filter with
each frame's measured depth, not the published one."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from suture_perception.geometry.pose import Pose
from suture_perception.params import load_params
from suture_perception.pipeline.results import DetectionResult, LeftDetection
from suture_perception.ros.operator import Click, Operator
from suture_perception.ros.operator_job import detect_job
from suture_perception.ros.track_depth import DepthTrack, filtered_grasp, fuse, predict, redepth_end, start
from suture_perception.stereo import verify_grasp
from suture_perception.stereo.reconstruction import Reconstruction, orientations

F = 800.0  # px, the fake camera's focal length


class Calib:
    """A pinhole pair: ``project`` is all ``redepth_end`` asks of a calibration."""

    def project(self, X):
        X = np.atleast_2d(np.asarray(X, float))
        uv = F * X[:, :2] / X[:, 2:3] + 320.0
        return uv, uv - [F * 0.005 / 1.0, 0.0]


@dataclass
class Thread:
    band: object = None


def thread(z_grasp: float = 0.2, length: float = 0.02, n: int = 41) -> DetectionResult:
    """A straight thread along x at depth 0.2 m whose depth goes linearly to ``z_grasp`` at the grasp."""
    x = np.linspace(0.0, length, n)
    pts = np.column_stack([x, np.zeros(n), 0.2 + (z_grasp - 0.2) * x / length])
    quats = orientations(pts, np.gradient(pts, axis=0))
    uv = Calib().project(pts)[0]
    left = LeftDetection(tip=uv[0], grasp=uv[-1], keypoints=uv[::4], keypoints_extra=np.zeros((0, 2)),
                         contour=np.zeros((0, 2)), tip_index=0, roi=(0, 0, 1, 1), thread_width=3.0)
    arc = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    tip_pose, grasp_pose = Pose(pts[0], quats[0]), Pose(pts[-1], quats[-1])
    rec = Reconstruction(points=pts, raw_points=pts[::4], keypoints_3d=pts[::4], length=arc, tip_pose=tip_pose,
                         grasp_pose=grasp_pose, path_orientations=quats, reprojection_error=0.1,
                         point_errors=np.full(len(pts[::4]), 0.1))
    return DetectionResult(left=left, tip_right=uv[0], grasp_right=uv[-1], keypoints_right=uv[::4] - [4, 0],
                           points=pts, length=arc, tip_pose=tip_pose, grasp_pose=grasp_pose, reprojection_error=0.1,
                           right_thread=Thread(), reconstruction=rec)


def test_predict_moves_on_at_the_velocity_and_fuse_weighs_or_restarts():
    q = 5e-4
    fresh = start(0.2, 1e-3, q)
    assert fresh == DepthTrack(0.2, 0.0, ((1e-6, 0.0), (0.0, q * q)))
    pred = predict(DepthTrack(0.2, -3e-4, fresh.cov), 2, q)  # 2 frames at -0.3 mm per frame
    assert pred.z == pytest.approx(0.2 - 6e-4) and pred.v == -3e-4
    assert pred.var == pytest.approx(1e-6 + 4 * q * q + q * q * 8 / 3)  # grown by the velocity's doubt and more
    post, agreed = fuse(pred, pred.z + 1e-3, 1e-3, 3.0, q)  # 1 mm off, within 3 sigmas: between
    k = pred.var / (pred.var + 1e-6)
    assert agreed and post.z == pytest.approx(pred.z + k * 1e-3) and post.var == pytest.approx((1 - k) * pred.var)
    assert post.v > pred.v  # the measurement beyond the prediction raises the velocity too
    restart, agreed = fuse(pred, 0.21, 1e-3, 3.0, q)  # 10 mm off (a drop): the measurement alone
    assert not agreed and restart == start(0.21, 1e-3, q)
    # a steady motion is followed without lag once its velocity is learnt
    state = start(0.2, 1e-3, q)
    for k in range(1, 30):
        state, agreed = fuse(predict(state, 1, q), 0.2 - 3e-4 * k, 1e-3, 3.0, q)
        assert agreed
    assert state.z == pytest.approx(0.2 - 3e-4 * 29, abs=1e-4) and state.v == pytest.approx(-3e-4, abs=5e-5)


def test_redepth_end_moves_the_grasp_along_its_ray_and_fades_out():
    res = thread()
    got = redepth_end(res, 0.203, 0.005, Calib(), "towards_camera")
    assert got.points[-1][2] == pytest.approx(0.203) and got.grasp_pose.position[2] == pytest.approx(0.203)
    # every point stays on its ray: the left image of the curve is the same
    np.testing.assert_allclose(Calib().project(got.points)[0], Calib().project(res.points)[0], atol=1e-9)
    # more than 5 mm of arc before the grasp nothing moved; the pose, the 3D key points and the length follow
    far = res.points[:, 0] < 0.02 - 0.0051
    np.testing.assert_array_equal(got.points[far], res.points[far])
    np.testing.assert_array_equal(got.reconstruction.path_orientations[far], res.reconstruction.path_orientations[far])
    assert not np.allclose(got.grasp_pose.orientation, res.grasp_pose.orientation)
    assert got.reconstruction.keypoints_3d[-1][2] == pytest.approx(0.203)
    assert got.length == pytest.approx(float(np.sum(np.linalg.norm(np.diff(got.points, axis=0), axis=1))))
    assert got.length > res.length and got.reconstruction.length == got.length
    assert redepth_end(res, 0.2, 0.005, Calib(), "towards_camera") is res


@pytest.fixture
def supported(monkeypatch):
    """The depths the grasp patch supports, set by the test (``grasp_patch_depths`` needs real images)."""
    depths = {"z": np.zeros(0)}
    monkeypatch.setattr(verify_grasp, "grasp_patch_depths", lambda *a, **k: depths["z"])
    monkeypatch.setattr(verify_grasp, "grasp_sine", lambda *a, **k: 1.0)
    return depths


def test_the_prior_only_chooses_between_depths_the_images_support(supported):
    params = load_params().replace(node__track_depth_noise_m=1e-3, node__track_depth_gate=3.0,
                                   node__track_depth_motion_m=5e-4)
    res, pred = thread(z_grasp=0.2015), DepthTrack(0.2, 0.0, ((0.25e-6, 0.0), (0.0, 0.25e-6)))
    post, _ = fuse(pred, 0.2015, 1e-3, 3.0)
    fresh = start(0.2015, 1e-3, 5e-4)
    # the patch matches from 199 to 203 mm: the grasp takes the filtered depth (between prior and measurement)
    supported["z"] = np.arange(0.199, 0.2031, 1e-4)
    got, state = filtered_grasp(res, (None, None), Calib(), params, pred)
    assert state == post and got.points[-1][2] == pytest.approx(post.z, abs=1e-4) and got.points[-1][2] < 0.2015
    # the patch matches only at 206-207 mm: no supported depth near the filtered one, the result stays as
    # reconstructed and the filter restarts from the measurement
    supported["z"] = np.array([0.206, 0.207])
    got, state = filtered_grasp(res, (None, None), Calib(), params, pred)
    assert got is res and state == fresh
    # a measurement far from the prediction (a drop) restarts the filter and moves nothing
    supported["z"] = np.arange(0.19, 0.23, 1e-4)
    far = thread(z_grasp=0.21)
    got, state = filtered_grasp(far, (None, None), Calib(), params, pred)
    assert got is far and state == start(0.21, 1e-3, 5e-4)
    # the first tracked frame has no prediction: a start at its depth
    got, state = filtered_grasp(res, (None, None), Calib(), params, None)
    assert got is res and state == fresh


def test_the_operator_feeds_the_filter_with_each_frame_measured_depth(supported):
    params = load_params().replace(node__tracking=True, node__track_depth_noise_m=1e-3,
                                   node__track_depth_motion_m=5e-4, node__track_grasp_lead_px=0.0)
    op = Operator(params)
    frames = [Frame(k * 66_666_667 + 1, k / 15) for k in range(4)]
    op.add_click(Click(330.0, 320.0, frames[0].stamp_ns, 0.0))
    op.add_click(Click(400.0, 320.0, frames[0].stamp_ns, 0.0))
    job, _ = op.target_job(0.0, frames[:1], frames[0].stamp_ns)
    measured = [0.2, 0.2, 0.2016, 0.1994]  # the clicked frame, then three tracked ones
    supported["z"] = np.arange(0.195, 0.205, 1e-4)
    depths = iter(measured)

    def detector(left, tip, grasp, p, right=None, calib=None, prior=None):
        return thread(z_grasp=next(depths))

    op.succeeded(job, detect_job(op, job, detector, params))
    assert op.track.depth is None  # a clicked frame starts no filter
    state = None
    for k, z in zip((1, 2, 3), measured[1:]):
        job = op.track_job(frames[k])
        got = detect_job(op, job, detector, params)
        op.succeeded(job, got)
        state = start(z, 1e-3, 5e-4) if state is None else fuse(predict(state, 1, 5e-4), z, 1e-3, 3.0, 5e-4)[0]
        # the filter runs on the measured depths (fed the published ones it would drift less each frame)
        assert op.track.depth.z == pytest.approx(state.z, rel=1e-9) and op.track.depth.v == pytest.approx(state.v)
        assert op.track.depth.var == pytest.approx(state.var)
        assert got.points[-1][2] == pytest.approx(state.z, abs=1e-4)  # the published grasp: the filtered depth
    assert abs(got.points[-1][2] - 0.1994) > 4e-4  # the last frame's 2.2 mm jump is damped


@dataclass
class Frame:
    stamp_ns: int
    arrival: float
    left: np.ndarray = field(default_factory=lambda: np.zeros((480, 640)))
    right: object = None
    calib: object = field(default_factory=Calib)


def test_a_filtered_result_is_checked_with_the_patch_matches_it_was_chosen_in(supported, monkeypatch):
    from suture_perception.stereo import verify as verify_mod

    seen = []

    class Verdict:
        def __init__(self, failed):
            self.failed = failed

        def reason(self):
            return "low confidence: " + ", ".join(self.failed)

    def fake_verify(result, left, right, calib, params, *a, **k):
        seen.append(params.verify.patch_noise)
        return Verdict([] if params.verify.patch_noise >= 0.01 else ["grasp_patch"])

    monkeypatch.setattr(verify_mod, "verify", fake_verify)
    supported["z"] = np.arange(0.195, 0.205, 1e-4)
    for noise, published in ((1e-3, True), (0.0, False)):  # the filter on / off
        params = load_params().replace(node__tracking=True, node__track_depth_noise_m=noise,
                                       node__track_depth_margin=0.01, node__track_grasp_lead_px=0.0)
        op, seen[:] = Operator(params), []
        op.add_click(Click(330.0, 320.0, 1, 0.0))
        op.add_click(Click(400.0, 320.0, 1, 0.0))
        job, _ = op.target_job(0.0, [Frame(1, 0.0)], 1)

        def detector(left, tip, grasp, p, right=None, calib=None, prior=None):
            return replace(thread(), verdict=Verdict(["grasp_patch"] if prior is not None else []))

        op.succeeded(job, detect_job(op, job, detector, params))
        job = op.track_job(Frame(66_666_668, 1 / 15))
        if published:
            assert detect_job(op, job, detector, params).verdict.failed == [] and seen == [0.01]
        else:  # without the filter the grasp patch's best alone is a match (the hidden-stretch retry's check too)
            with pytest.raises(verify_mod.LowConfidenceError):
                detect_job(op, job, detector, params)
            assert 0.01 not in seen


def test_an_unmeasured_grasp_is_not_fused_the_prediction_holds_at_rest(supported):
    """A grasp whose last key point interval IPdIC and the depth fit left unmeasured (``depth_filled``) has an
    interpolated depth, no evidence: the filter keeps its prediction (its velocity set to rest) and the grasp takes
    the supported depth nearest it; a measured grasp is fused as before."""
    from suture_perception.ros.track_depth import unmeasured_grasp

    params = load_params().replace(node__track_depth_noise_m=1e-3, node__track_depth_gate=3.0,
                                   node__track_depth_motion_m=5e-4)
    pred = DepthTrack(0.2, -3e-4, ((0.25e-6, 0.0), (0.0, 0.25e-6)))
    supported["z"] = np.arange(0.199, 0.2031, 1e-4)
    res = thread(z_grasp=0.2015)
    res.depth_filled = np.array([False] * (len(res.left.keypoints) - 2) + [True, True])
    assert unmeasured_grasp(res)
    got, state = filtered_grasp(res, (None, None), Calib(), params, pred)
    assert state.z == pred.z and state.v == 0.0 and state.cov == pred.cov
    assert got.points[-1][2] == pytest.approx(0.2, abs=1e-4)
    res.depth_filled[-2] = False  # the grasp's interval has a measured end: fused
    assert not unmeasured_grasp(res)
    got, state = filtered_grasp(res, (None, None), Calib(), params, pred)
    assert state == fuse(pred, 0.2015, 1e-3, 3.0)[0]
