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

"""The node's click and tracking state machine without rclpy: ``operator.Operator`` driven by stamps."""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from suture_perception.ros import operator as op_mod
from suture_perception.ros import operator_job, tracking
from suture_perception.pipeline.results import DetectionResult, LeftDetection
from suture_perception.errors import NotFoundError
from suture_perception.ros.operator import Click, ClickPairer, ImplausibleStepError, Operator, State, choose_frame
from suture_perception.ros.operator_job import detect_job, job_params
from suture_perception.ros.tracking import grasp_seed, keep_arc, track_jump
from suture_perception.params import load_params
from suture_perception.geometry.pose import Pose
from suture_perception.stereo.reconstruction import Reconstruction, orientations
from suture_perception.stereo.verify import LowConfidenceError

S = 1_000_000_000  # ns per s
PERIOD = S // 15


@dataclass
class Frame:
    stamp_ns: int
    arrival: float
    left: np.ndarray = None
    right: np.ndarray = None
    calib: object = None


def frame(k: int, arrival: float | None = None) -> Frame:
    return Frame(k * PERIOD, k / 15 if arrival is None else arrival, np.zeros((480, 640), np.uint8))


def result(tip, grasp, length=0.02, n=21) -> DetectionResult:
    """A straight thread: 3D along x from the tip, ``length`` m; 2D key points from ``tip`` to ``grasp``."""
    pts = np.array([0.0, 0.0, 0.2]) + np.linspace(0.0, length, n)[:, None] * np.array([1.0, 0.0, 0.0])
    quats = orientations(pts, np.tile([1.0, 0.0, 0.0], (n, 1)))
    kp = np.linspace(tip, grasp, n)
    left = LeftDetection(tip=np.asarray(tip, float), grasp=np.asarray(grasp, float), keypoints=kp,
                         keypoints_extra=np.zeros((0, 2)), contour=np.zeros((0, 2)), tip_index=0, roi=(0, 0, 1, 1),
                         thread_width=3.0)
    tip_pose, grasp_pose = Pose(pts[0], quats[0]), Pose(pts[-1], quats[-1])
    rec = Reconstruction(points=pts, raw_points=pts, keypoints_3d=pts, length=length, tip_pose=tip_pose,
                         grasp_pose=grasp_pose, path_orientations=quats, reprojection_error=0.1,
                         point_errors=np.full(n, 0.1))
    return DetectionResult(left=left, tip_right=np.zeros(2), grasp_right=np.zeros(2), keypoints_right=kp + [-20, 0],
                           points=pts, length=length, tip_pose=tip_pose, grasp_pose=grasp_pose,
                           reprojection_error=0.1, reconstruction=rec)


def tracking_operator(**node) -> Operator:
    params = load_params().replace(node__tracking=True, **{f"node__{k}": v for k, v in node.items()})
    return Operator(params)


def clicked(op: Operator, at: Frame, tip=(100.0, 100.0), grasp=(300.0, 100.0)):
    """Click tip and grasp stamped with ``at`` and return the job the operator makes of them."""
    op.add_click(Click(*tip, at.stamp_ns, at.arrival))
    op.add_click(Click(*grasp, at.stamp_ns, at.arrival))
    job, notes = op.target_job(at.arrival, [at], at.stamp_ns)
    assert job is not None and job.frame is at and not notes
    return job


@pytest.mark.parametrize("module", [op_mod, tracking, operator_job])
def test_no_rclpy_in_the_operator(module):
    tree = ast.parse(Path(module.__file__).read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names}
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any(m.startswith("rclpy") for m in names | modules)


def test_click_pairer_and_timeout():
    p = ClickPairer(timeout=1.0)
    assert p.add(Click(1, 1, None, 0.0)) is None
    tip, grasp = p.add(Click(2, 2, None, 0.5))
    assert (tip.u, grasp.u) == (1, 2)
    assert p.add(Click(3, 3, None, 1.0)) is None
    assert p.add(Click(4, 4, None, 2.5)) is None  # 1.5 s later: old tip dropped, this is the new tip
    assert p.tip.u == 4
    assert p.expire(4.0) and p.tip is None


def test_choose_frame_rules():
    frames = [type("F", (), {"stamp_ns": s})() for s in (100, 300, 200)]
    assert choose_frame(frames, 190, 1.0, 0.0).stamp_ns == 200
    assert choose_frame(frames, None, 1.0, 0.0).stamp_ns == 300
    assert choose_frame([], 5, 1.0, 5.0) is None
    # the clicked pair is newer than everything buffered: wait for it, up to the tolerance
    assert choose_frame(frames, 400, 1.0, 0.2) is None
    assert choose_frame(frames, 400, 1.0, 1.5).stamp_ns == 300
    late = 300 + 2_000_000_000  # beyond the tolerance after waiting: no pair (never a stale one)
    assert choose_frame(frames, late, 0.5, 1.0) is None
    old = [type("F", (), {"stamp_ns": s})() for s in (5_000_000_000, 6_000_000_000)]
    assert choose_frame(old, 100, 0.5, 0.0) is None  # click far older than every pair: none


def test_track_jump_gates():
    a = result((10, 10), (100, 100))
    assert track_jump(a, result((20, 10), (110, 100)), 50, 0.2) is None
    assert "grasp point jumped" in track_jump(a, result((10, 10), (300, 100)), 50, 0.2)
    assert "length changed 50%" in track_jump(a, result((10, 10), (100, 100), length=0.03), 50, 0.2)
    # the grasp is gated against where it was expected to be (its predicted motion), not where it was
    assert track_jump(a, result((200, 10), (290, 100)), 50, 0.2, expected_grasp=np.array([290.0, 100.0])) is None
    # the same 3D length along a thread that is half as long in the image: a wrong stretch
    assert "image length changed 50%" in track_jump(a, result((55, 55), (100, 100)), 50, 0.2)


def test_states_of_the_click_protocol_by_stamps():
    op = Operator(load_params())
    assert op.state is State.WAITING_FOR_TIP
    notes = op.add_click(Click(10, 10, 5 * S, 0.0))
    op.update_idle_state()
    assert op.state is State.WAITING_FOR_GRASP and "waiting for the grasp click" in notes[-1].text
    # a left image stamped past the tip by the click timeout expires it, whatever the clock says
    assert op.expire_tip(0.0, 5 * S + int(op.params.node.click_timeout * S) + 1)[0].level == "warn"
    op.update_idle_state()
    assert op.pairer.tip is None and op.state is State.WAITING_FOR_TIP
    # a click pair stamped before every left image by more than the tolerance expires with a report
    op.add_click(Click(10, 10, S, 0.0))
    op.add_click(Click(20, 20, S, 0.0))
    op.update_idle_state()
    assert op.state is State.WAITING_FOR_IMAGES
    job, notes = op.target_job(0.1, [frame(60)], 4 * S)
    assert job is None and op.target is None and notes[0].report and "3.0 s past it" in notes[0].text
    assert op.state is State.WAITING_FOR_TIP


def test_clicked_detection_without_tracking():
    op = Operator(load_params())
    f = frame(3)
    job = clicked(op, f)
    assert op.state is State.DETECTING and job.prior is None and job.roi_sizes is None
    assert not op.wants_frames
    assert op.succeeded(job, result(job.tip, job.grasp))
    assert op.state is State.DETECTED and op.track is None
    job = clicked(op, frame(4))
    assert "click tip and grasp again" in op.failed(job, job.frame.stamp_ns, "not found", NotFoundError("x"))
    assert op.state is State.FAILED


def test_tracking_predicts_the_seeds_and_scales_the_search_region():
    op = tracking_operator()
    p = op.params
    job = clicked(op, frame(0))
    assert op.wants_frames  # a detection that may start tracking runs: new pairs are queued
    assert op.succeeded(job, result((100, 100), (300, 100)))
    assert op.state is State.TRACKING and op.track.grasp_arc == pytest.approx(0.02)
    job = op.track_job(frame(1))
    np.testing.assert_allclose(job.tip, [100, 100])  # no velocity yet
    assert job.roi_sizes == (p.ccic.roi_size, max(p.ccic.retry_roi_size, int(2 * p.node.track_drop_px)))
    assert op.succeeded(job, op.accept(job, result((106, 100), (306, 100))))  # 6 px per frame to the right
    assert op.track_job(frame(1)) is None  # not newer than the last frame tried
    job = op.track_job(frame(2))
    np.testing.assert_allclose(job.tip, [112, 100], atol=1e-6)
    lead = p.node.track_grasp_lead_px  # the grasp seed lies past the tracked point along the thread (+x)
    np.testing.assert_allclose(job.grasp, [312 + lead, 100], atol=1e-6)
    np.testing.assert_allclose(job.expected_grasp, [312, 100], atol=1e-6)
    assert job.grasp_travel == pytest.approx(6.0)
    assert job.prior is op.track.result and job.roi_sizes[0] == p.ccic.roi_size + 12
    # two frames later (one failed): the travel and with it the region grow
    op.failed(job, job.frame.stamp_ns, "not found", NotFoundError("x"))
    job = op.track_job(frame(3))
    np.testing.assert_allclose(job.tip, [118, 100], atol=1e-6)
    assert job.roi_sizes[0] == p.ccic.roi_size + 24
    assert job_params(job, p).ccic.roi_size == job.roi_sizes[0]


def test_a_drop_is_not_a_velocity_and_failures_end_in_lost():
    op = tracking_operator(lost_after=2)
    job = clicked(op, frame(0))
    op.succeeded(job, result((100, 100), (300, 100)))
    job = op.track_job(frame(1))
    dropped = (146.8, 228.6)  # the tip fell 137 px, the thread (200 px) turned about the held grasp
    op.succeeded(job, op.accept(job, result(dropped, (300, 100))))
    np.testing.assert_allclose(op.track.tip_velocity, [0, 0])
    job = op.track_job(frame(2))
    np.testing.assert_allclose(job.tip, dropped)
    jumped = result(dropped, (500, 100))
    with pytest.raises(ImplausibleStepError, match="grasp point jumped") as refused:
        op.accept(job, jumped)
    assert isinstance(refused.value, NotFoundError) and refused.value.result is jumped  # kept for inspection
    assert "tracking frame failed (1/2" in op.failed(job, job.frame.stamp_ns, "not found", NotFoundError("x"))
    assert op.state is State.TRACKING
    job = op.track_job(frame(3))
    assert op.failed(job, job.frame.stamp_ns, "not found", NotFoundError("y")).startswith("lost: 2 consecutive")
    assert op.state is State.LOST and op.track is None and not op.wants_frames
    assert op.track_job(frame(4)) is None  # lost: waits for clicks


def test_a_new_click_pair_or_a_reset_makes_a_running_job_stale():
    op = tracking_operator()
    job = clicked(op, frame(0))
    op.reset()
    assert not op.succeeded(job, result((100, 100), (300, 100)))
    assert op.failed(job, 0, "not found", NotFoundError("x")) is None
    assert op.state is State.WAITING_FOR_TIP and op.track is None


def test_the_grasp_stays_the_same_point_by_arc_length():
    op = tracking_operator()
    job = clicked(op, frame(0))
    op.succeeded(job, result((100, 100), (300, 100), length=0.02))
    # the next detection reached further along the thread (25 mm): cut back to the clicked 20 mm
    job = op.track_job(frame(1))
    got = keep_arc(result((100, 100), (350, 100), length=0.025), op.tracked_arc(job))
    assert got.length == pytest.approx(0.02)
    np.testing.assert_allclose(got.points[-1], [0.02, 0.0, 0.2], atol=1e-9)
    np.testing.assert_allclose(got.grasp_pose.position, got.points[-1])
    np.testing.assert_allclose(got.left.grasp, [300, 100], atol=1e-6)  # 2D grasp at the same arc
    assert len(got.reconstruction.path_orientations) == len(got.points)
    # one that fell 2 mm short is kept, and the next grasp seed goes on along the thread by 2 mm
    short = result((100, 100), (280, 100), length=0.018)
    assert keep_arc(short, 0.02) is short
    np.testing.assert_allclose(grasp_seed(short, 0.02), [300, 100], atol=1e-6)


def test_a_curve_through_other_samples_than_the_key_points_is_cut_at_its_image():
    """A curve reconstructed through the depth fit's dense samples (its 3D nodes pair with no key point): the cut
    2D grasp is the cut point's image in the calibration, not the uncut grasp 50 px further on."""
    class Calib:  # 10 px per mm along x at 0.2 m, the thread's pixels of ``result``
        def project(self, X):
            X = np.atleast_2d(np.asarray(X, float))
            uv = np.column_stack([100.0 + 1e4 * X[:, 0], np.full(len(X), 100.0)])
            return uv, uv - [20.0, 0.0]

    res = result((100, 100), (350, 100), length=0.025, n=26)
    res.reconstruction = tracking.replace(res.reconstruction, keypoints_3d=res.points[::2])
    assert keep_arc(res, 0.02).left.grasp[0] == pytest.approx(350)  # without a calibration: as detected
    got = keep_arc(res, 0.02, calib=Calib())
    np.testing.assert_allclose(got.left.grasp, [300, 100], atol=1e-6)
    np.testing.assert_allclose(got.grasp_right, [280, 100], atol=1e-6)


def _noisy_depth(res: DetectionResult, amplitude: float, seed: int = 0) -> DetectionResult:
    """``res`` with its 3D points moved along their rays by +-``amplitude`` (m, stereo depth noise):
    the image is the same, the raw 3D arc longer."""
    pts = np.asarray(res.points, float)
    rho = np.linalg.norm(pts, axis=1)
    noisy = pts * ((rho + np.random.default_rng(seed).uniform(-amplitude, amplitude, len(pts))) / rho)[:, None]
    length = float(np.sum(np.linalg.norm(np.diff(noisy, axis=0), axis=1)))
    rec = tracking.replace(res.reconstruction, points=noisy, keypoints_3d=noisy, length=length)
    return tracking.replace(res, points=noisy, length=length, reconstruction=rec)


def test_the_arc_is_measured_with_the_depth_noise_smoothed_out():
    # 25 mm of straight thread 1 mm between samples, its depth +-0.4 mm off (a thread along the epipolar
    # lines): the raw arc is ~7 % longer, a cut at its 20 mm lands over 1 mm short of the tracked point
    noisy = _noisy_depth(result((100, 100), (350, 100), length=0.025, n=26), 4e-4)
    assert noisy.length > 0.0265
    raw, smooth = keep_arc(noisy, 0.02), keep_arc(noisy, 0.02, smooth_m=0.004)
    assert raw.points[-1][0] < 0.019
    assert abs(smooth.points[-1][0] - 0.02) < 5e-4
    assert abs(smooth.left.grasp[0] - 300) < 5  # the 2D grasp moves with it (10 px per mm)
    path_length = float(np.sum(np.linalg.norm(np.diff(smooth.points, axis=0), axis=1)))
    assert smooth.length == pytest.approx(path_length) and smooth.reconstruction.length == smooth.length
    assert len(smooth.reconstruction.path_orientations) == len(smooth.points)
    # the clicked frame's arc is measured the same way, so its grasp is where it was clicked
    op = tracking_operator(track_arc_smooth_m=0.004)
    job = clicked(op, frame(0))
    click = _noisy_depth(result((100, 100), (300, 100), length=0.02, n=21), 4e-4, seed=1)  # 20 mm clicked
    op.succeeded(job, click)
    assert click.length > 0.021 and op.tracked_arc(op.track_job(frame(1))) == pytest.approx(0.02, abs=3e-4)
    # a smooth depth profile (a thread lifted 3 mm in the middle) keeps its arc within 1.5 %
    clean = result((100, 100), (350, 100), length=0.025, n=51)
    x = np.asarray(clean.points, float)[:, 0]
    lifted = clean.points - np.outer(3e-3 * np.sin(np.pi * x / 0.025), [0.0, 0.0, 1.0])
    arc = float(np.sum(np.linalg.norm(np.diff(lifted, axis=0), axis=1)))
    smoothed = tracking.depth_smoothed(lifted, 0.004)
    assert abs(float(np.sum(np.linalg.norm(np.diff(smoothed, axis=0), axis=1))) - arc) < 0.015 * arc
    np.testing.assert_allclose(tracking.depth_smoothed(lifted, 0.0), lifted)


class Pinhole:
    """``project`` of a rectified pair 800 px focal, 5 mm baseline: all ``tracking.along_rays`` asks."""

    def project(self, X):
        X = np.atleast_2d(np.asarray(X, float))
        uv = 800.0 * X[:, :2] / X[:, 2:3] + 320.0
        return uv, uv - [4.0 / X[0, 2] * 1e-3, 0.0]


def test_the_path_length_is_filtered_over_frames_its_ends_and_image_kept():
    # 25 mm of thread lifted 3 mm in the middle (a relief every frame sees) with +-0.4 mm of depth noise
    clean = result((100, 100), (350, 100), length=0.025, n=51)
    x = np.asarray(clean.points, float)[:, 0]
    pts = clean.points - np.outer(3e-3 * np.sin(np.pi * x / 0.025), [0.0, 0.0, 1.0])
    true_arc = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    lifted = tracking.replace(clean, points=pts, length=true_arc,
                              reconstruction=tracking.replace(clean.reconstruction, points=pts, length=true_arc))
    noisy = _noisy_depth(lifted, 4e-4)
    assert noisy.length > 1.05 * true_arc
    got = tracking.length_filtered(noisy, true_arc, 0.004, Pinhole(), "towards_camera")
    assert got.length == pytest.approx(true_arc, rel=1e-3)
    path_length = float(np.sum(np.linalg.norm(np.diff(got.points, axis=0), axis=1)))
    assert got.reconstruction.length == got.length == pytest.approx(path_length)
    np.testing.assert_allclose(got.points[[0, -1]], noisy.points[[0, -1]], atol=1e-12)  # tip and grasp stay
    np.testing.assert_allclose(got.grasp_pose.position, noisy.points[-1], atol=1e-12)
    uv = lambda r: Pinhole().project(r.points)[0]  # noqa: E731
    np.testing.assert_allclose(uv(got), uv(noisy), atol=1e-6)  # every point stays on its ray
    # the relief stays: a target below the smoothed curve's arc stops there, one above the Path's changes nothing
    floor = tracking.length_filtered(noisy, 0.5 * true_arc, 0.004, Pinhole(), "towards_camera")
    assert floor.length > 0.98 * true_arc
    assert tracking.length_filtered(noisy, 1.2 * true_arc, 0.004, Pinhole(), "towards_camera") is noisy
    assert tracking.length_filtered(noisy, true_arc, 0.0, Pinhole(), "towards_camera") is noisy


def test_the_tracked_length_is_the_median_of_the_measured_arcs():
    op = tracking_operator(track_length_frames=3)
    job = clicked(op, frame(0))
    op.succeeded(job, result((100, 100), (300, 100), length=0.020))
    assert op.tracked_length(job, 0.03) is None  # a clicked job: its own arc
    for k, (measured, published) in enumerate(((0.0212, 0.0205), (0.0201, 0.0201)), start=1):
        job = op.track_job(frame(k))
        op.accept(job, result((100, 100), (300, 100), length=published), measured=measured)
        op.succeeded(job, result((100, 100), (300, 100), length=published))
    assert op.track.lengths == (0.020, 0.0212, 0.0201)  # what was measured, not what was published
    job = op.track_job(frame(3))
    assert op.tracked_length(job, 0.026) == pytest.approx(0.0212)  # the last 2 and this frame's
    # the length gate compares this frame's measured arc with the median of the recent ones (20.1 mm)
    with pytest.raises(ImplausibleStepError, match="length changed 10%"):
        op.accept(job, result((100, 100), (300, 100), length=0.0201), measured=0.0222)
    assert op.accept(job, same := result((100, 100), (300, 100), length=0.0235), measured=0.0215) is same


def test_detect_job_cuts_at_the_tracked_arc_and_refuses_a_failed_self_check():
    op = tracking_operator()
    calls = []

    def detector(left, tip, grasp, params, right=None, calib=None, prior=None):
        calls.append((np.asarray(tip, float), np.asarray(grasp, float), params.ccic.roi_size, prior))
        # tracked: the seed is 20 px past the grasp of a 200 px, 20 mm thread: 22 mm to cut back
        return result(tip, grasp, length=0.02 if prior is None else 0.022)

    job = clicked(op, frame(0))
    op.succeeded(job, detect_job(op, job, detector, op.params))
    job = op.track_job(frame(1))
    got = detect_job(op, job, detector, op.params)
    assert got.length == pytest.approx(0.02) and calls[-1][3] is op.track.result
    assert calls[-1][2] == job.roi_sizes[0]  # the job's search region reaches the detector

    class Failed:
        failed = True

        @staticmethod
        def reason():
            return "low confidence 0.10: scripted"

    def rejecting(left, tip, grasp, params, right=None, calib=None, prior=None):
        out = result(tip, np.asarray(grasp) - [20, 0], length=0.02)  # at the tracked arc: nothing to cut
        out.verdict = Failed()
        return out

    with pytest.raises(LowConfidenceError, match="scripted"):
        detect_job(op, op.track_job(frame(2)), rejecting, op.params)


def test_curve_deviation_follows_the_ends_and_sees_a_changed_shape():
    before = result((100.0, 100.0), (300.0, 100.0))
    moved = result((100.0, 100.0), (300.0, 100.0))
    moved.points = before.points + [0.3e-3, -0.2e-3, 0.1e-3]  # slid as a whole
    assert tracking.curve_deviation(moved, before) == pytest.approx(0.0, abs=1e-12)
    bent = result((100.0, 100.0), (300.0, 100.0))
    bump = np.sin(np.linspace(0.0, np.pi, len(bent.points)))  # 2 mm out of line in the middle, ends kept
    bent.points = before.points + np.outer(bump, [0.0, 2e-3, 0.0])
    assert tracking.curve_deviation(bent, before) == pytest.approx(2e-3, rel=0.02)


class _Verdict:
    def __init__(self, failed: bool):
        self.failed = ["left_on_thread"] if failed else []

    def reason(self):
        return "low confidence 0.20: left_on_thread 0.93"


def test_a_hidden_stretch_is_bridged_only_where_the_curve_keeps_to_the_previous_frame(monkeypatch):
    op = tracking_operator(track_hidden_widths=12.0, track_prior_tolerance_m=1e-3)
    bridges, checked = [], []

    def detector(left, tip, grasp, params, right=None, calib=None, prior=None):
        bridges.append(params.keypoints.bridge_widths)
        out = result(tip, np.asarray(grasp) - [20, 0], length=0.02)  # at the tracked arc: nothing to cut
        out.points = out.points + np.outer(np.sin(np.linspace(0.0, np.pi, len(out.points))), [0.0, detector.bend, 0])
        out.verdict = _Verdict(failed=True)  # an instrument hides a stretch: the on-thread shares fail
        return out

    def verify(result, left, right, calib, params, grasp_click=None, bridge_widths=None):
        checked.append(bridge_widths)
        return _Verdict(failed=bridge_widths is None)

    monkeypatch.setattr("suture_perception.stereo.verify.verify", verify)
    detector.bend = 0.0
    job = clicked(op, frame(0))
    op.succeeded(job, result((100.0, 100.0), (300.0, 100.0)))
    got = detect_job(op, op.track_job(frame(1)), detector, op.params)  # the shape of the previous frame
    assert bridges == [op.params.keypoints.bridge_widths, 12.0] and checked == [12.0] and not got.verdict.failed
    detector.bend, bridges[:], checked[:] = 2e-3, [], []  # 2 mm off the previous curve: not vouched for
    with pytest.raises(LowConfidenceError, match="left_on_thread"):
        detect_job(op, op.track_job(frame(2)), detector, op.params)
    assert bridges == [op.params.keypoints.bridge_widths, 12.0] and checked == []
