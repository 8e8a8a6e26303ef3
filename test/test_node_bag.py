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

"""End to end through DDS: rosbag2 recordings of synthetic scenes replayed into
``suture_perception_node`` running as its own process, outputs checked against the truth.

* static bag: 4 s at 15 pairs/s of one scene with the operator's two clicks inside -> one
  Path (length within 2%) and grasp pose (within 1 mm), left frame id, clicked frame's stamp;
* tracking bags (``node.tracking: true``): a thread that moves, then one whose tip suddenly
  drops (paper Fig. 9) -> every published Path matches that frame's truth (a frame the
  node cannot follow is reported, never published wrong).

The bags are replayed paced by the node (``NodeProcess.replay``): after each pair, and after
the grasp click, the replay waits until the node's /diagnostics show it took that in and its
worker is idle. So the node sees every pair in order whatever the machine's load, the clicks
meet their pair, and tracking follows pair by pair (the drop-oldest queue under a fast
camera is test_node.py's test_worker_never_blocks_the_callbacks).
"""
from __future__ import annotations

import collections
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from suture_perception.ros import ros_env

ENV = ros_env.apply()

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from suture_perception.ros.bag_write import Click, StereoFrame, write_stereo_bag  # noqa: E402
from suture_perception.ros.replay import replay  # noqa: E402
from suture_perception.geometry.calibration import StereoCalibration  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.ros.conversions import stamp_to_ns  # noqa: E402
from suture_perception.synth import generate_scene, generate_sequence, grasp_truth  # noqa: E402
from spinning import Spinner  # noqa: E402
from waiting import DEADLINE_S, wait_until  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
FRAME = "left_camera_optical_frame"
RATE = 15.0
PERIOD = int(round(1e9 / RATE))
T0 = 1_765_000_000_000_000_000
SEED_STATIC = 2
TRACK_PERIOD = 200_000_000  # 5 pairs/s
# The test machine is shared and loaded: with the default sensor-data (best-effort) QoS the
# node may lose images it cannot take in time. The node's QoS overrides make the image
# subscriptions reliable and deep, so every recorded pair arrives (replay publishes reliable);
# the paced replay needs its fast /diagnostics.
NODE_PARAMS = tuple(f"qos_overrides./{side}/image_raw.subscription.{policy}"
                    for side in ("left", "right")
                    for policy in ("reliability:=reliable", "depth:=30")) + ("node.diagnostics_period:=0.1",)


def write_bag(path: Path, scenes: list, repeat: int = 1, t0: int = T0,
              period: int = PERIOD) -> tuple[Path, list[int]]:
    """Each scene ``repeat`` times, one pair per ``period`` ns from stamp ``t0``; the first
    scene's clicks on frame 1. Returns the bag and, per recorded pair, its scene index."""
    frames, which = [], []
    for k, scene in enumerate(scenes):
        for _ in range(repeat):
            i = len(frames)
            frames.append(StereoFrame(t0 + i * period, scene.left, scene.right, scene.calib.left, scene.calib.right))
            which.append(k)
    clicked = t0 + period
    clicks = scenes[0].truth["clicks"]
    write_stereo_bag(path, frames, [Click(clicked + period // 3, clicked, *clicks["tip"]),
                                    Click(clicked + period // 2, clicked, *clicks["grasp"])])
    return path, which


class NodeProcess:
    """The node as a child process plus a client node (subscriptions, replay publishers)."""

    def __init__(self, tmp_path: Path, *params: str, namespace: str = ""):
        self.log_path = tmp_path / "node.log"
        self.log = open(self.log_path, "w")
        self.ns = namespace
        args = [a for p in params + NODE_PARAMS for a in ("-p", p)]
        args += ["-r", f"__ns:={namespace}"] if namespace else []
        self.proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.node", "--ros-args", *args],
                                     env=ENV, stdout=self.log, stderr=subprocess.STDOUT, cwd=REPO)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.client = rclpy.create_node("bag_test_client", context=self.ctx)
        self.paths, self.grasps, self.diags = [], [], []
        # /diagnostics last: the node's first status proves it matched the two readers before it
        # (discovery announces a participant's endpoints in order), so no Path can be lost
        self.client.create_subscription(PathMsg, f"{namespace}/suture_perception/thread_path", self.paths.append, 100)
        self.client.create_subscription(PoseStamped, f"{namespace}/suture_perception/grasp_pose", self.grasps.append,
                                        100)
        self.client.create_subscription(DiagnosticArray, "/diagnostics", self.diags.append, 100)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.client)
        self.spinner = Spinner(self.executor)
        try:
            self.wait(lambda: self.diags, "the node's first diagnostics")
        except BaseException:
            self.close()
            raise

    def status(self) -> dict[str, str]:
        """Values of the node's newest /diagnostics status."""
        return {kv.key: kv.value for kv in self.diags[-1].status[0].values}

    def counts(self) -> tuple[int, int, int]:
        """(pairs taken in or rejected, detections, detections + failures) so far.

        A pair counts when rejected too: CameraInfo is not synchronised with the images, so the
        first pair after the rig changed (the second tracking bag) may meet the old right
        camera's CameraInfo and be refused as inconsistent, once."""
        v = self.status()
        return (int(v["pairs"]) + int(v["rejected_messages"]), int(v["detections"]),
                int(v["detections"]) + int(v["failures"]))

    def idle(self, pairs: int, processed: int = 0) -> bool:
        """The node took in ``pairs`` pairs, finished ``processed`` detections, and its worker has
        nothing left (an idle status is published by the executor thread that counts pairs)."""
        v, (n_pairs, _, n_processed) = self.status(), self.counts()
        return (n_pairs >= pairs and n_processed >= processed and v["work_queue"] == "0"
                and v["worker"] == "idle")

    def replay(self, bag: Path) -> None:
        """Replay ``bag`` paced by the node: after each complete pair the replay waits until the node
        took it in and is idle, after the grasp click until that detection is done."""
        assert self.proc.poll() is None, self.log_path.read_text()
        pairs0, _, processed0 = self.counts()
        per_stamp, frames, clicks = collections.Counter(), [0], [0]

        def pace(topic: str, record_ns: int, _count: int) -> None:
            if topic.endswith("/clicks"):
                clicks[0] += 1
                if clicks[0] == 2:
                    self.wait(lambda: self.idle(pairs0 + frames[0], processed0 + 1), "the clicked detection")
                return
            per_stamp[record_ns] += 1
            if per_stamp[record_ns] == 4:  # both images and both CameraInfos of this pair
                frames[0] += 1
                self.wait(lambda: self.idle(pairs0 + frames[0]), f"the node to take in pair {frames[0]}")
        replay(bag, node=self.spinner.guarded(self.client), wait_for_subscribers=1, wait_timeout=DEADLINE_S,
               on_published=pace)

    def wait(self, cond, what: str) -> None:
        def alive() -> None:
            self.spinner.check()
            assert self.proc.poll() is None, f"node died:\n{self.log_path.read_text()}"
        wait_until(cond, what, poll=alive, detail=lambda: f"node log:\n{self.log_path.read_text()[-3000:]}")

    def wait_published(self) -> int:
        """Wait until every Path and grasp pose the node reports as published has arrived; their count."""
        def arrived() -> bool:
            detections = self.counts()[1]
            return len(self.paths) == len(self.grasps) == detections
        self.wait(arrived, "the published Paths and grasp poses")
        return len(self.paths)

    def reset(self) -> None:
        cli = self.client.create_client(Trigger, f"{self.ns}/suture_perception/reset")
        assert cli.wait_for_service(timeout_sec=DEADLINE_S)
        future = cli.call_async(Trigger.Request())
        self.wait(future.done, "reset")
        with self.spinner.paused():
            self.client.destroy_client(cli)

    def messages(self) -> list[str]:
        return [s.message for d in list(self.diags) for s in d.status]

    def close(self) -> int | None:
        code = None
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
                code = self.proc.wait(timeout=DEADLINE_S)
        except subprocess.TimeoutExpired:
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self.spinner.close()  # the spin loop is out before the node and the context go
            self.client.destroy_node()
            self.ctx.try_shutdown()
            self.log.close()
        return code


def path_points(msg) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses])


def polyline_length(pts: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def distance_to_curve(points: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Distance of each point to the dense polyline ``curve`` (its vertices; spacing <= 0.1 mm)."""
    return np.min(np.linalg.norm(points[:, None, :] - curve[None, :, :], axis=2), axis=1)


def test_static_bag_end_to_end(tmp_path):
    # The detector's accuracy over many scenes is benchmarks/bench_stereo.py's business; this
    # test checks the plumbing: the node's outputs equal an offline detect() on the same pair
    # (so nothing is lost or mixed up on the way), and, on a scene the detector resolves well,
    # the accuracy the issue asks for.
    scene = generate_scene("1x", SEED_STATIC)
    calib = StereoCalibration.from_models(scene.calib.left, scene.calib.right)  # what CameraInfo gives
    offline = detect(scene.left, scene.truth["clicks"]["tip"], scene.truth["clicks"]["grasp"], load_params(),
                     right=scene.right, calib=calib)
    bag, _ = write_bag(tmp_path / "static_bag", [scene], repeat=int(4 * RATE))
    node = NodeProcess(tmp_path)
    try:
        node.replay(bag)  # returns when the node has taken in every pair and is idle
        assert node.wait_published() == 1  # tracking off: one detection for one click pair
        path, grasp = node.paths[0], node.grasps[0]
        for msg in (path, grasp, path.poses[0], path.poses[-1]):
            assert msg.header.frame_id == FRAME
            assert stamp_to_ns(msg.header.stamp) == T0 + PERIOD  # the clicked frame, not now()
        pts = path_points(path)
        np.testing.assert_allclose(pts, offline.points, atol=1e-6)
        designated = grasp_truth(scene.truth)
        truth_len = designated["length"]
        assert abs(polyline_length(pts) - truth_len) / truth_len < 0.02, (polyline_length(pts), truth_len)
        g = grasp.pose.position
        grasp_err = np.linalg.norm(np.array([g.x, g.y, g.z]) - np.asarray(designated["point"]))
        assert grasp_err < 0.5e-3, grasp_err
        np.testing.assert_allclose(pts[-1], [g.x, g.y, g.z], atol=1e-9)  # Path ends at the grasp point
        q = grasp.pose.orientation
        assert np.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0)
        # every pose of the Path has its x axis along the curve, pointing from tip to grasp
        quats = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                           p.pose.orientation.w] for p in path.poses])
        x_axes = Rotation.from_quat(quats).apply([1.0, 0.0, 0.0])
        tangents = np.gradient(pts, axis=0)
        tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
        assert np.einsum("ij,ij->i", x_axes, tangents).min() > 0.95
    finally:
        code = node.close()
        shutil.rmtree(bag, ignore_errors=True)  # 0.5 GB of images
    assert code == 0, node.log_path.read_text()[-3000:]  # SIGINT: clean shutdown


def test_tracking_bags_moving_and_dropping_thread(tmp_path):
    moving = generate_sequence("1x", 1, 6, "move")
    dropping = generate_sequence("1x", 2, 6, "drop")
    node = NodeProcess(tmp_path, "node.tracking:=true", "node.lost_after:=3")
    try:
        for run, (name, scenes) in enumerate((("move", moving), ("drop", dropping))):
            node.reset()
            first, diag0, (_, _, done0) = len(node.paths), len(node.diags), node.counts()
            t0 = T0 + run * 10**10
            # stamps 0.2 s apart (a 5 Hz camera); the paced replay hands the node one pair at a time
            bag, which = write_bag(tmp_path / f"{name}_bag", scenes, repeat=3, t0=t0, period=TRACK_PERIOD)
            node.replay(bag)  # pair by pair: returns when the node has done the last one
            node.wait_published()
            got = node.paths[first:]
            stamps = [stamp_to_ns(p.header.stamp) for p in got]
            assert stamps == sorted(set(stamps)), f"{name}: Paths out of order or repeated"
            # paced: the clicked pair and each one after it was detected or reported (unless lost)
            lost = any(s.message.startswith("lost") for d in node.diags[diag0:] for s in d.status)
            assert lost or node.counts()[2] - done0 == len(which) - 1, f"{name}: {node.counts()}, {done0}"
            assert len(got) >= 3, f"{name}: only {len(got)} Paths; diagnostics: {node.messages()[-5:]}"
            for path, stamp in zip(got, stamps):
                truth = scenes[which[(stamp - t0) // TRACK_PERIOD]].truth
                pts = path_points(path)
                centreline = np.asarray(truth["centreline"])
                dist = distance_to_curve(pts, centreline)
                assert dist.max() < 1.5e-3, f"{name}: wrong Path at {stamp}: {dist.max() * 1e3:.2f} mm off"
                tip_err = np.linalg.norm(pts[0] - np.asarray(truth["tip"]))
                assert tip_err < 1.5e-3, f"{name}: tip {tip_err * 1e3:.2f} mm off at {stamp}"
            assert not any("internal error" in m for m in node.messages())
            print(f"{name}: {len(got)} Paths for {len(which)} pairs of {len(scenes)} scenes; "
                  f"scenes followed: {sorted({which[(st - t0) // TRACK_PERIOD] for st in stamps})}")
            if name == "drop":  # after the sudden drop: followed (Paths checked above) or reported
                tips = np.array([sc.truth["tip_left"] for sc in scenes])
                drop = 1 + int(np.argmax(np.linalg.norm(np.diff(tips, axis=0), axis=1)))
                after = [st for st in stamps if which[(st - t0) // TRACK_PERIOD] >= drop]
                reported = [m for m in node.messages() if "tracking frame failed" in m or m.startswith("lost")]
                assert after or reported, f"drop at scene {drop}: neither followed nor reported"
    finally:
        code = node.close()
        for name in ("move", "drop"):
            shutil.rmtree(tmp_path / f"{name}_bag", ignore_errors=True)
    assert code == 0, node.log_path.read_text()[-3000:]  # SIGINT: clean shutdown


def test_recorded_style_bag_compressed_rectified_in_a_namespace(tmp_path):
    """A bag as a robot records it: image_transport's compressed (PNG) rectified images under
    /stereo, a latched /tf_static of a type not installed here, zstd mcap chunks. The node runs in
    namespace /stereo with node.image_transport compressed and node.input_rectified: the Path is
    the truth's, in the left optical frame."""
    from test_rectified import _rectified_point, _rectify

    scene = generate_scene("1x", 1)  # both clicks stay inside the rectified image
    cams = (scene.calib.left, scene.calib.right)
    left, right = _rectify(scene.left, cams[0]), _rectify(scene.right, cams[1])
    frames = [StereoFrame(T0 + i * PERIOD, left, right, *cams) for i in range(8)]
    clicked = T0 + PERIOD
    tip, grasp = (_rectified_point(scene.truth["clicks"][k], cams[0]) for k in ("tip", "grasp"))
    bag = write_stereo_bag(tmp_path / "recorded", frames, [Click(clicked + PERIOD // 3, clicked, *tip),
                                                           Click(clicked + PERIOD // 2, clicked, *grasp)],
                           namespace="stereo", image_format="png", static_tf=True, compress=True)
    reliable = tuple(f"qos_overrides./stereo/{side}/image_raw/compressed.subscription.{policy}"
                     for side in ("left", "right") for policy in ("reliability:=reliable", "depth:=30"))
    node = NodeProcess(tmp_path, "node.image_transport:=compressed", "node.input_rectified:=true", *reliable,
                       namespace="/stereo")
    try:
        node.replay(bag)
        assert node.wait_published() == 1
        path, grasp_msg = node.paths[0], node.grasps[0]
        assert path.header.frame_id == FRAME and stamp_to_ns(path.header.stamp) == clicked
        pts = path_points(path)
        designated = grasp_truth(scene.truth)
        assert abs(polyline_length(pts) - designated["length"]) / designated["length"] < 0.02
        g = grasp_msg.pose.position
        assert np.linalg.norm(np.array([g.x, g.y, g.z]) - np.asarray(designated["point"])) < 1e-3
    finally:
        code = node.close()
    assert code == 0, node.log_path.read_text()[-3000:]
