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

"""The node publishes only what its self-check stands behind: a bag whose right image makes a wrong
match (the thread moved along the epipolar line past a glint) gives no grasp pose and no Path, a WARN
on /diagnostics naming the failed checks, and a ``~/result`` verdict that a subscriber started after
the detection still receives (transient local)."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace

import pytest
from test_node_bag import PERIOD, RATE, T0, NodeProcess, write_bag

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from suture_perception.geometry.calibration import StereoCalibration  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import generate_scene  # noqa: E402
from suture_perception.stereo.verify import status_document  # noqa: E402
from wrong_match import shifted_past_glint  # noqa: E402


def _rejected_scene():
    scene = generate_scene("1x", 1)
    return replace(scene, right=shifted_past_glint(scene))


@pytest.mark.integration
def test_rejected_result_publishes_no_pose_and_a_latched_verdict(tmp_path):
    scene = _rejected_scene()
    calib = StereoCalibration.from_models(scene.calib.left, scene.calib.right)  # what CameraInfo gives
    offline = detect(scene.left, scene.truth["clicks"]["tip"], scene.truth["clicks"]["grasp"], load_params(),
                     right=scene.right, calib=calib)
    assert offline.verdict.failed  # the premise: the check rejects this pair
    bag, _ = write_bag(tmp_path / "rejected_bag", [scene], repeat=int(2 * RATE))
    node = NodeProcess(tmp_path, "node.pair_buffer_size:=30")
    try:
        node.replay(bag)

        def warned():
            return [s for d in list(node.diags) for s in d.status
                    if s.level == DiagnosticStatus.WARN and "low confidence" in s.message]

        node.wait(warned, "a low-confidence WARN on /diagnostics")
        # a controller started after the detection still gets the verdict
        got = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        with node.spinner.paused():
            node.client.create_subscription(String, "/suture_perception/result", got.append, latched)
        node.wait(lambda: got, "the latched ~/result")
        doc = json.loads(got[-1].data)
        assert doc["ok"] is False and doc["failed_checks"]
        assert doc["stamp"] == status_document(T0 + PERIOD, "")["stamp"]  # the clicked frame's stamp
        assert doc["confidence"] < load_params().verify.min_confidence
        assert doc["error"].startswith("low confidence") and doc["grasp"] is not None
        message = warned()[-1].message
        assert all(name in message for name in doc["failed_checks"]), message
        assert node.grasps == [] and node.paths == []  # nothing for a controller to act on
    finally:
        node.close()
        shutil.rmtree(bag, ignore_errors=True)


class _FailingVerdicts:
    """Wraps test_node's scripted detector: from ``fail_from`` calls on, its results carry a verdict
    whose ``right_on_thread`` check failed."""

    def __init__(self, inner, fail_from: int):
        self.inner, self.fail_from, self.calls = inner, fail_from, 0

    def __getattr__(self, name):  # the harness's controls of the scripted detector (``hold``, ...)
        return getattr(self.inner, name)

    def __call__(self, *args, **kwargs):
        from suture_perception.stereo.verify import check_levels, judge

        res = self.inner(*args, **kwargs)
        self.calls += 1
        cfg = args[3].verify
        values = {name: level for name, (_, level) in check_levels(cfg).items()}
        if self.calls >= self.fail_from:
            values["right_on_thread"] = check_levels(cfg)["right_on_thread"][0]
        res.verdict = judge(values, cfg)
        return res


@pytest.mark.integration
def test_tracking_counts_a_frame_that_fails_verification_as_lost():
    import test_node

    h = test_node.Harness()
    try:
        h.detector = h.node._detector = _FailingVerdicts(h.detector, fail_from=3)
        assert all(r.successful for r in h.set_params(node__tracking=True, node__lost_after=2))
        h.send_pairs([0])
        h.click(100, 80, test_node.T0)
        h.click(200, 150, test_node.T0)
        h.wait(lambda: len(h.got["path"]) == 1, "first path")
        h.send_pair(1)
        h.wait(lambda: len(h.got["path"]) == 2, "tracked path")
        h.send_pair(2)  # the third detection fails its self-check
        h.wait_diag("tracking frame failed (1/2, not found): low confidence")
        h.send_pair(3)
        h.wait_diag("lost: 2 consecutive frames failed, last: low confidence")
        assert len(h.got["path"]) == 2 and len(h.got["grasp"]) == 2
    finally:
        h.close()
