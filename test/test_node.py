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

"""suture_perception node: parameters, click protocol, stamps, tracking, bad input, reset.

The node runs in this process with a scripted detector (the real ``detect`` is exercised
end to end in test_node_bag.py); the subprocess tests at the end check SIGINT shutdown and
that 1,000 malformed messages leave the node's RSS flat.
"""
from __future__ import annotations

import array
import math
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from suture_perception.ros import ros_env

ENV = ros_env.apply()  # before rclpy initialises anything: localhost, private domain, SHM profile

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Point, PointStamped, PoseStamped  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter as RosParameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from suture_perception.geometry.calibration import StereoCalibration  # noqa: E402
from suture_perception.pipeline.results import DetectionResult, LeftDetection  # noqa: E402
from suture_perception.errors import NotFoundError  # noqa: E402
from suture_perception.ros.node import SuturePerceptionNode  # noqa: E402
from suture_perception.params import SCHEMA  # noqa: E402
from suture_perception.geometry.pose import Pose
from suture_perception.stereo.reconstruction import Reconstruction, orientations  # noqa: E402
from suture_perception.ros.conversions import model_to_camera_info, ns_to_stamp, stamp_to_ns  # noqa: E402
from spinning import Spinner, spin_until  # noqa: E402
from waiting import DEADLINE_S, wait_until  # noqa: E402

W, H = 320, 240
FRAME = "left_camera_optical_frame"
T0 = 1_700_000_000_000_000_000
PERIOD = 66_666_667  # 15 Hz
REPO = Path(__file__).resolve().parent.parent
INPUTS = ("left/image_raw", "right/image_raw", "left/camera_info", "right/camera_info")
DEPTH = 100  # every image and CameraInfo of a test's burst fits into writer and reader history
RELIABLE_DEEP = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def reliable_input_overrides() -> list[RosParameter]:
    """QoS overrides (read-only ROS parameters) that make the node's image and CameraInfo
    subscriptions reliable and deep: every message a test publishes is taken in. The default
    sensor-data QoS may drop messages on a loaded machine, and no test here is about that."""
    return [RosParameter(f"qos_overrides./{topic}.subscription.{policy}", value=value)
            for topic in INPUTS for policy, value in (("reliability", "reliable"), ("depth", DEPTH))]


def small_rig() -> StereoCalibration:
    K = np.array([[400.0, 0, 160], [0, 400.0, 120], [0, 0, 1]])
    return StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3),
                                             [-0.03, 0.0, 0.0], (W, H))


class ScriptedDetector:
    """Stands in for ``detect``: records its calls; a straight 3D thread whose length and
    grasp follow ``self.length`` / ``self.grasp_offset``; ``self.fail`` raises NotFoundError."""

    def __init__(self):
        self.calls = []
        self.fail = False
        self.length = 0.02
        self.grasp_offset = np.zeros(2)
        self.hold = threading.Event()  # cleared: a call blocks inside the detector until set
        self.hold.set()

    def __call__(self, left, tip_click, grasp_click, params, right=None, calib=None, prior=None):
        self.calls.append(dict(stamp=int(left[0, 0]), tip=np.asarray(tip_click, float),
                               grasp=np.asarray(grasp_click, float), prior=prior, params=params,
                               calib=calib, right=right))
        self.hold.wait(DEADLINE_S)
        if self.fail == "bug":
            raise ZeroDivisionError("scripted bug")
        if self.fail:
            raise NotFoundError("scripted failure")
        tip3 = np.array([0.0, 0.0, 0.2])
        pts = tip3 + np.linspace(0.0, self.length, 11)[:, None] * np.array([1.0, 0.0, 0.0])
        quats = orientations(pts, np.tile([1.0, 0.0, 0.0], (len(pts), 1)))
        grasp = np.asarray(grasp_click, float) + self.grasp_offset
        left_det = LeftDetection(tip=np.asarray(tip_click, float), grasp=grasp,
                                 keypoints=np.array([tip_click, grasp], float),
                                 keypoints_extra=np.zeros((0, 2)), contour=np.zeros((0, 2)), tip_index=0,
                                 roi=(0, 0, 1, 1), thread_width=3.0)
        tip_pose, grasp_pose = Pose(pts[0], quats[0]), Pose(pts[-1], quats[-1])
        rec = Reconstruction(points=pts, raw_points=pts[[0, -1]], keypoints_3d=pts[[0, -1]], length=self.length,
                             tip_pose=tip_pose, grasp_pose=grasp_pose, path_orientations=quats,
                             reprojection_error=0.1, point_errors=np.full(2, 0.1))
        return DetectionResult(left=left_det, tip_right=np.zeros(2), grasp_right=np.zeros(2),
                               keypoints_right=np.zeros((2, 2)), points=pts, length=self.length,
                               tip_pose=tip_pose, grasp_pose=grasp_pose, reprojection_error=0.1,
                               reconstruction=rec)


def image_msg(stamp_ns: int, frame_id: str = FRAME, encoding="mono8", width=W, height=H, value=None):
    """mono8 image whose first pixel encodes the frame index (so the detector sees which pair it got)."""
    img = np.full((height, width), 0, np.uint8)
    img[0, 0] = value if value is not None else ((stamp_ns - T0) // PERIOD) % 256
    msg = Image(height=height, width=width, encoding=encoding, step=width)
    msg.header.frame_id, msg.header.stamp = frame_id, ns_to_stamp(stamp_ns)
    msg.data = array.array("B", img.tobytes())
    return msg


class Harness:
    """The node under test plus a client node, spun by a background executor.

    Inputs are reliable (``reliable_input_overrides``) and a lone tip click waits
    ``DEADLINE_S`` for its grasp click, so no test depends on how fast a loaded machine
    delivers; the harness is ready once every input and output is matched and the node has
    reported its state on /diagnostics."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.detector = ScriptedDetector()
        # the scripted detector's grasp is where its grasp click is (a real one is cut back to the tracked
        # arc length): tracking seeds it at the tracked grasp, not past it
        overrides = [RosParameter("node.diagnostics_period", value=0.2),
                     RosParameter("node.click_timeout", value=DEADLINE_S),
                     RosParameter("node.track_grasp_lead_px", value=0.0)] + reliable_input_overrides()
        self.node = SuturePerceptionNode(detector=self.detector, context=self.ctx,
                                         parameter_overrides=overrides)
        self.client = rclpy.create_node("test_client", context=self.ctx)
        self.got = {"path": [], "tip": [], "grasp": [], "markers": [], "diag": []}
        c = self.client
        c.create_subscription(PathMsg, "/suture_perception/thread_path", self.got["path"].append, 10)
        c.create_subscription(PoseStamped, "/suture_perception/tip_pose", self.got["tip"].append, 10)
        c.create_subscription(PoseStamped, "/suture_perception/grasp_pose", self.got["grasp"].append, 10)
        c.create_subscription(MarkerArray, "/suture_perception/markers", self.got["markers"].append, 10)
        c.create_subscription(DiagnosticArray, "/diagnostics", self.got["diag"].append, 50)
        self.pub = {
            "left": c.create_publisher(Image, "left/image_raw", RELIABLE_DEEP),
            "right": c.create_publisher(Image, "right/image_raw", RELIABLE_DEEP),
            "left_info": c.create_publisher(CameraInfo, "left/camera_info", RELIABLE_DEEP),
            "right_info": c.create_publisher(CameraInfo, "right/camera_info", RELIABLE_DEEP),
            "clicks": c.create_publisher(PointStamped, "clicks", QoSProfile(depth=10)),
        }
        # one thread: a callback runs inside spin_once, so Spinner.paused really has none in flight
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(c)
        self.spinner = Spinner(self.executor)
        self.rig = small_rig()
        n = self.node
        outputs = (n._path_pub, n._tip_pub, n._grasp_pub, n._marker_pub, n._diag_pub)
        try:
            self.wait(lambda: all(p.get_subscription_count() > 0 for p in (*self.pub.values(), *outputs))
                      and self.got["diag"], "matched inputs and outputs and the node's first diagnostics")
        except BaseException:
            self.close()
            raise

    def send_infos(self):
        """Publish both CameraInfos and wait until the node has them (they are not part of the image sync)."""
        self.pub["left_info"].publish(model_to_camera_info(self.rig.left, FRAME))
        self.pub["right_info"].publish(model_to_camera_info(self.rig.right, "right"))
        self.wait(lambda: all(m is not None for m in self.node._info_models), "camera infos")

    def close(self):
        self.detector.hold.set()  # a detector call still blocked returns, the worker can stop
        self.spinner.close()  # the spin loop is out before the nodes and the context go
        self.node.destroy_node()
        self.client.destroy_node()
        self.ctx.try_shutdown()

    def wait(self, cond, what):
        wait_until(cond, what, poll=self.spinner.check)

    def worker_idle(self) -> bool:
        """The worker has taken in every pair and click that arrived and runs no detection."""
        with self.node._lock:
            return not self.node._wake and not self.node._busy

    def send_pair(self, index: int, info=True, left=None, right=None):
        stamp = T0 + index * PERIOD
        if info:
            self.pub["left_info"].publish(model_to_camera_info(self.rig.left, FRAME, ns_to_stamp(stamp)))
            self.pub["right_info"].publish(model_to_camera_info(self.rig.right, "right", ns_to_stamp(stamp)))
        self.pub["left"].publish(left or image_msg(stamp))
        self.pub["right"].publish(right or image_msg(stamp, "right"))
        return stamp

    def send_pairs(self, indices, **kw):
        """Publish pairs and wait until the node has synchronised every one of them (and, as
        far as its pair buffer holds them, buffered them)."""
        if kw.get("info", True):
            self.send_infos()
        before = self.node._counts["pairs"]
        indices = list(indices)
        for i in indices:
            self.send_pair(i, **kw)
        stamps = {T0 + i * PERIOD for i in indices[-self.node._recent.maxlen:]}

        def synchronised():
            return (self.node._counts["pairs"] >= before + len(indices)
                    and stamps <= {f.stamp_ns for f in list(self.node._recent)})
        self.wait(synchronised, f"{len(indices)} pairs to be synchronised")

    def click(self, u, v, stamp_ns=0, frame_id=FRAME):
        msg = PointStamped()
        msg.header.frame_id, msg.header.stamp = frame_id, ns_to_stamp(stamp_ns)
        msg.point.x, msg.point.y = float(u), float(v)
        self.pub["clicks"].publish(msg)

    def diag_values(self):
        msg = self.got["diag"][-1].status[0]
        return msg, {kv.key: kv.value for kv in msg.values}

    def wait_diag(self, text):
        def seen():
            return any(text in s.message or text in {kv.key: kv.value for kv in s.values}.get("last_error", "")
                       for d in list(self.got["diag"]) for s in d.status)
        self.wait(seen, f"diagnostics mentioning {text!r}")

    def set_params(self, **values):
        cli = self.client.create_client(SetParameters, "/suture_perception/set_parameters")
        assert cli.wait_for_service(timeout_sec=DEADLINE_S)
        params = []
        for name, value in values.items():
            name = name.replace("__", ".")
            if isinstance(value, bool):
                pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
            elif isinstance(value, int):
                pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
            elif isinstance(value, float):
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
            else:
                pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
            params.append(Parameter(name=name, value=pv))
        future = cli.call_async(SetParameters.Request(parameters=params))
        self.wait(future.done, "set_parameters")
        with self.spinner.paused():
            self.client.destroy_client(cli)
        return future.result().results


@pytest.fixture
def harness():
    h = Harness()
    try:
        yield h
    finally:
        h.close()


# ------------------------------------------------------------------ node
def test_parameters_declared_validated_and_applied(harness):
    node = harness.node
    for section, names in SCHEMA.items():
        for name, spec in names.items():
            key = f"{section}.{name}"
            assert node.has_parameter(key), key
            desc = node.describe_parameter(key)
            assert desc.description.startswith(spec.description[:20]), key
            if spec.type is int and spec.lo is not None:
                assert desc.integer_range[0].from_value == spec.lo, key
            if spec.type is float and spec.lo is not None:
                assert desc.floating_point_range[0].to_value == spec.hi, key
    res = harness.set_params(node__lost_after=0)
    assert not res[0].successful and res[0].reason
    harness.wait_diag("parameter rejected: parameter node.lost_after=0 outside [1, 1000]")
    res = harness.set_params(node__mouse_click_topic=5)  # wrong type
    assert not res[0].successful and node._params.node.mouse_click_topic == ""
    res = harness.set_params(binarize__polarity="purple")  # not one of the choices
    assert not res[0].successful and node._params.binarize.polarity == "dark"
    res = harness.set_params(node__sync_slop=0.05, ccic__eta_1=9)
    assert all(r.successful for r in res)
    assert node._params.node.sync_slop == 0.05 and node._sync.slop == pytest.approx(0.05)
    assert node._params.ccic.eta_1 == 9
    res = harness.set_params(node__left_camera_info_url="http://example.com/left.yaml")
    assert res[0].successful  # accepted as a string; the URL itself is reported as unusable
    harness.wait_diag("only file:// URLs are supported")


def test_click_pair_uses_the_pair_nearest_the_click_stamp(harness):
    stamps = [T0 + i * PERIOD for i in range(6)]
    harness.send_pairs(range(6))
    harness.click(100, 80, stamps[2])
    harness.click(200, 150, stamps[2] + 1000)
    harness.wait(lambda: harness.got["path"] and harness.got["grasp"] and harness.got["markers"], "outputs")
    call = harness.detector.calls[-1]
    assert call["stamp"] == 2 and call["prior"] is None
    np.testing.assert_allclose(call["tip"], [100, 80])
    np.testing.assert_allclose(call["grasp"], [200, 150])
    assert call["params"].ccic.eta_1 == harness.node._params.ccic.eta_1
    assert isinstance(call["calib"], StereoCalibration)
    path = harness.got["path"][-1]
    assert path.header.frame_id == FRAME and stamp_to_ns(path.header.stamp) == stamps[2]
    assert len(path.poses) == 11 and all(stamp_to_ns(p.header.stamp) == stamps[2] for p in path.poses)
    assert path.poses[-1].pose.position.x == pytest.approx(0.02)
    q = path.poses[0].pose.orientation
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-9)
    grasp = harness.got["grasp"][-1]
    assert stamp_to_ns(grasp.header.stamp) == stamps[2] and grasp.pose.position.x == pytest.approx(0.02)
    assert harness.got["markers"][-1].markers[3].text == "20.0 mm"
    # an unstamped click pair (stamp 0) goes to the newest pair
    harness.click(100, 80)
    harness.click(200, 150)
    harness.wait(lambda: len(harness.got["path"]) >= 2, "second path")
    assert harness.detector.calls[-1]["stamp"] == 5
    harness.wait(lambda: harness.diag_values()[1]["state"] == "detected", "state detected")


def test_debug_image_only_while_subscribed(harness):
    h = harness
    h.send_pairs([0, 1])
    h.click(100, 80, T0)
    h.click(200, 150, T0)
    h.wait(lambda: h.got["path"], "first path")
    assert h.node._counts["debug_images"] == 0
    images = []
    h.client.create_subscription(Image, "/suture_perception/debug_image", images.append, 10)
    h.wait(lambda: h.node._debug_pub.get_subscription_count() > 0, "debug subscriber")
    h.click(100, 80, T0 + PERIOD)
    h.click(200, 150, T0 + PERIOD)
    h.wait(lambda: images, "debug image")
    img = images[0]
    assert (img.width, img.height, img.encoding) == (2 * W, H, "bgr8")  # left | right side by side
    assert img.header.frame_id == FRAME and stamp_to_ns(img.header.stamp) == T0 + PERIOD
    assert h.node._counts["debug_images"] == 1


def test_lone_tip_click_times_out(harness):
    # the harness's click_timeout (DEADLINE_S) keeps the lone tip until the test sees it; a
    # shorter timeout then expires it; a long one again lets the next pair complete however
    # slowly the machine delivers its two clicks
    harness.send_pairs([0])
    harness.click(10, 10)
    harness.wait(lambda: harness.node.operator.pairer.tip is not None, "the lone tip click")
    assert harness.set_params(node__click_timeout=0.1)[0].successful
    harness.wait(lambda: harness.node.operator.pairer.tip is None, "the tip click to expire")
    assert harness.set_params(node__click_timeout=DEADLINE_S)[0].successful
    harness.click(100, 80)
    harness.click(200, 150)
    harness.wait(lambda: harness.detector.calls, "detection")
    np.testing.assert_allclose(harness.detector.calls[0]["tip"], [100, 80])


def test_tracking_follows_then_reports_lost(harness):
    assert all(r.successful for r in harness.set_params(node__tracking=True, node__lost_after=2))
    harness.send_pairs([0])
    harness.click(100, 80, T0)
    harness.click(200, 150, T0)
    harness.wait(lambda: len(harness.got["path"]) == 1, "first path")
    for i in (1, 2):
        harness.send_pair(i)
        harness.wait(lambda: len(harness.got["path"]) == 1 + i, f"tracked path {i}")
    call = harness.detector.calls[-1]
    assert call["prior"] is not None and call["stamp"] == 2
    np.testing.assert_allclose(call["tip"], call["prior"].left.tip)
    assert stamp_to_ns(harness.got["path"][-1].header.stamp) == T0 + 2 * PERIOD
    # a jump of the grasp point is a failure, not a wrong Path
    harness.detector.grasp_offset = np.array([500.0, 0.0])
    harness.send_pair(3)
    harness.wait_diag("grasp point jumped")
    harness.detector.grasp_offset = np.zeros(2)
    harness.detector.fail = True
    harness.send_pair(4)
    harness.wait_diag("lost: 2 consecutive frames failed")
    assert len(harness.got["path"]) == 3
    n_calls = len(harness.detector.calls)
    harness.send_pairs([5, 6])
    harness.wait(harness.worker_idle, "the worker to take in pairs 5 and 6")
    assert len(harness.detector.calls) == n_calls  # lost: waits for new clicks
    harness.wait(lambda: harness.got["markers"][-1].markers[0].action == 3, "markers deleted")
    # a new click pair takes over
    harness.detector.fail = False
    harness.click(50, 50, T0 + 6 * PERIOD)
    harness.click(60, 70, T0 + 6 * PERIOD)
    harness.wait(lambda: len(harness.got["path"]) == 4, "path after new clicks")
    assert harness.detector.calls[-1]["prior"] is None


def test_bad_inputs_are_reported_and_the_node_keeps_running(harness):
    h = harness
    h.send_infos()
    stamp = T0 + 7 * PERIOD
    bad = image_msg(stamp, encoding="yuv422")
    h.pub["left"].publish(bad)
    h.wait_diag("unsupported image encoding 'yuv422'")
    short = image_msg(stamp)
    short.data = short.data[:-10]
    h.pub["left"].publish(short)
    h.wait_diag("expected step * height")
    h.pub["left"].publish(Image(encoding="mono8", header=short.header))
    h.wait_diag("empty image")
    h.send_pair(8, left=image_msg(T0 + 8 * PERIOD), right=image_msg(T0 + 8 * PERIOD, "right", width=W - 2))
    h.wait_diag("left and right images differ in size")
    h.send_pair(9, left=image_msg(T0 + 9 * PERIOD, width=W // 2), right=image_msg(T0 + 9 * PERIOD, "r", width=W // 2))
    h.wait_diag("does not match camera_info")
    info = model_to_camera_info(h.rig.left, FRAME)
    info.k = [0.0] * 9
    h.pub["left_info"].publish(info)
    h.wait_diag("left/camera_info: CameraInfo message is uncalibrated")
    h.send_pairs([10])
    h.click(float("nan"), 3)
    h.wait_diag("is not finite")
    h.click(W + 5, 3)
    h.wait_diag("outside the 320x240 left image")
    h.click(5, 5, frame_id="some_other_frame")
    h.wait_diag("is not the left image frame")
    assert h.node._counts["rejected_messages"] >= 8
    _, values = h.diag_values()
    assert h.diag_values()[0].level == b"\x02"
    # background click: the detector finds nothing -> WARN, state failed, no Path
    h.detector.fail = True
    h.click(5, 5, T0 + 10 * PERIOD)
    h.click(9, 9, T0 + 10 * PERIOD)
    h.wait_diag("detection failed (not found): scripted failure")
    assert h.got["path"] == []
    # a detector bug (any exception) fails the detection, not the node
    h.detector.fail = "bug"
    h.click(5, 5, T0 + 10 * PERIOD)
    h.click(9, 9, T0 + 10 * PERIOD)
    h.wait_diag("detection failed (internal error): scripted bug")
    # still alive: good input gives a Path
    h.detector.fail = False
    h.click(100, 80, T0 + 10 * PERIOD)
    h.click(200, 150, T0 + 10 * PERIOD)
    h.wait(lambda: h.got["path"], "path after bad input")
    h.wait(lambda: h.diag_values()[0].level == b"\x00", "diagnostics back to OK")


def test_missing_camera_info_and_url_fallback(tmp_path):
    h = Harness()
    try:
        for i in range(3):
            h.send_pair(i, info=False)
        # all three reported: a later count would replace the URL error below before it is published
        h.wait_diag("nothing received on left/camera_info and left_camera_info_url is empty (3 pairs dropped)")
        assert h.node._counts["pairs"] == 0
        corrupt = tmp_path / "corrupt.yaml"
        corrupt.write_text("image_width: [1, 2\n  camera_matrix: {")
        assert h.set_params(node__left_camera_info_url=f"file://{corrupt}")[0].successful
        h.wait_diag(f"left_camera_info_url: camera calibration {corrupt} is not valid YAML")  # the node goes on
        rig = small_rig()
        rig.left.to_yaml(tmp_path / "l.yaml")
        rig.right.to_yaml(tmp_path / "r.yaml")
        res = h.set_params(node__left_camera_info_url=f"file://{tmp_path / 'l.yaml'}",
                           node__right_camera_info_url=str(tmp_path / "r.yaml"))
        assert all(r.successful for r in res)
        h.send_pairs([3], info=False)
        h.click(100, 80)
        h.click(200, 150)
        h.wait(lambda: h.got["path"], "path with URL calibration")
        np.testing.assert_allclose(h.detector.calls[-1]["calib"].T, rig.T)
    finally:
        h.close()


def test_reset_and_mouse_clicks(harness):
    h = harness
    h.send_pairs([0])
    h.click(100, 80)  # a lone tip ...
    h.wait(lambda: h.node.operator.pairer.tip is not None, "the lone tip click")
    cli = h.client.create_client(Trigger, "/suture_perception/reset")
    assert cli.wait_for_service(timeout_sec=DEADLINE_S)
    future = cli.call_async(Trigger.Request())
    h.wait(future.done, "reset")
    assert future.result().success
    assert h.node._recent.maxlen and not h.node._recent  # buffered pairs are dropped too
    h.send_pairs([1])
    assert h.set_params(node__mouse_click_topic="left/image_raw_mouse_left")[0].successful
    mouse = h.client.create_publisher(Point, "left/image_raw_mouse_left", 10)
    h.wait(lambda: mouse.get_subscription_count() > 0, "mouse subscription")
    mouse.publish(Point(x=30.0, y=40.0))  # ... is forgotten: this is the tip
    mouse.publish(Point(x=60.0, y=70.0))
    h.wait(lambda: h.detector.calls, "detection from mouse clicks")
    np.testing.assert_allclose(h.detector.calls[0]["tip"], [30, 40])
    np.testing.assert_allclose(h.detector.calls[0]["grasp"], [60, 70])


def test_worker_never_blocks_the_callbacks(harness):
    """While a detection runs, pairs keep being received; the work queue stays bounded (drop
    oldest) and tracking goes on with the newest pair, never with a backlog."""
    h = harness
    queue = h.node._params.node.work_queue_size
    h.detector.hold.clear()  # the first detection blocks until the test releases it
    assert h.set_params(node__tracking=True)[0].successful
    h.send_pairs([0])
    h.click(100, 80)
    h.click(200, 150)
    h.wait(lambda: h.detector.calls, "first detection")
    h.send_pairs(range(1, 31))  # all 30 are taken in while the worker is inside the detector
    assert len(h.node._frames) == queue and h.node._counts["frames_dropped"] == 30 - queue
    h.detector.hold.set()
    h.wait(lambda: len(h.got["path"]) == 2, "the tracked path")
    h.wait(h.worker_idle, "the worker to be idle")
    assert [c["stamp"] for c in h.detector.calls] == [0, 30]  # the backlog was dropped, not queued up
    assert h.node._counts["frames_superseded"] == queue - 1


# ------------------------------------------------------------------ subprocess
def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_process_survives_1000_malformed_messages_and_sigint(tmp_path):
    log = open(tmp_path / "node.log", "w")
    # QoS overrides (read-only ROS parameters): a reliable, deep image queue so none of the
    # malformed messages is lost on the way and every one of them is really rejected by the node
    qos = ["qos_overrides./left/image_raw.subscription.reliability:=reliable",
           "qos_overrides./left/image_raw.subscription.depth:=1000",
           "qos_overrides./clicks.subscription.depth:=1000"]
    proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.node", "--ros-args"]
                            + [a for q in qos for a in ("-p", q)], env=ENV, stdout=log,
                            stderr=subprocess.STDOUT, cwd=REPO)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("malformed_publisher", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        got = []
        node.create_subscription(DiagnosticArray, "/diagnostics", got.append, 50)
        pub = node.create_publisher(Image, "left/image_raw", QoSProfile(depth=1000))
        clicks = node.create_publisher(PointStamped, "clicks", QoSProfile(depth=1000))

        def alive():
            assert proc.poll() is None, (tmp_path / "node.log").read_text()
        # ready: both inputs matched (reliable: nothing sent after this is lost) and the node's state seen
        spin_until(executor, lambda: pub.get_subscription_count() and clicks.get_subscription_count() and got,
                   "the node's subscriptions and first diagnostics", poll=alive)

        def blast(n):
            for i in range(n):
                msg = image_msg(T0 + i, width=64, height=48)
                kind = i % 4
                if kind == 0:
                    msg.encoding = "nonsense"
                elif kind == 1:
                    msg.data = msg.data[:-1]
                elif kind == 2:
                    msg.step = 3
                else:
                    bad = PointStamped()
                    bad.point.x = float("nan")
                    clicks.publish(bad)
                    continue
                pub.publish(msg)
                if i % 50 == 0:
                    executor.spin_once(timeout_sec=0.0)

        def rejected():
            return max((int(kv.value) for d in got for s in d.status for kv in s.values
                        if kv.key == "rejected_messages"), default=0)

        def settle(count):
            spin_until(executor, lambda: rejected() >= count, f"{count} rejected messages", poll=alive)

        blast(1000)  # warm-up: DDS history and allocator pools, logging, diagnostics
        settle(1000)
        rss_before = _rss_kib(proc.pid)
        blast(1000)
        settle(2000)
        rss_after = _rss_kib(proc.pid)
        assert proc.poll() is None
        print(f"RSS before {rss_before} KiB, after 1000 malformed messages {rss_after} KiB; "
              f"node rejected {rejected()} messages")
        assert rejected() == 2000  # warm-up + 1000, every one rejected
        assert rss_after - rss_before < 1024, (rss_before, rss_after)  # < 1 MiB growth
        assert any(s.level == b"\x02" for d in got for s in d.status)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=DEADLINE_S)
        log.flush()
        text = (tmp_path / "node.log").read_text()
        assert code == 0, text[-3000:]
        assert "unsupported image encoding 'nonsense'" in text and "is not finite" in text
        assert "Traceback" not in text
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        log.close()


def test_out_of_range_startup_parameter_exits_2_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "suture_perception.ros.node", "--ros-args", "-p",
                           "node.sync_slop:=5.0"],
                          env=ENV, cwd=REPO, capture_output=True, text=True, timeout=DEADLINE_S)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "node.sync_slop" in lines[0] and "out of range" in lines[0], proc.stderr
