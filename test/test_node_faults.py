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

"""The node under hostile input and faults (issue #20): every finding of the fuzz run as a test.

Uses test_node's in-process harness (scripted detector). Time-dependent behaviour is driven
through the stamps the test sends; the one wall-clock condition (a camera's images stopped) runs
with a small ``node.stream_timeout`` and waits on /diagnostics with one generous deadline.
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from test_node import FRAME, PERIOD, T0, harness, image_msg  # noqa: E402,F401 (sets up DDS first; the fixture)

from std_srvs.srv import Trigger  # noqa: E402

from suture_perception.ros import ros_env  # noqa: E402
from suture_perception.ros.conversions import model_to_camera_info, stamp_to_ns  # noqa: E402

LEFT, RIGHT = 0, 1


def _publish_until(h, side: str, info, what: str, accepted) -> None:
    """Publish a CameraInfo (best effort QoS) until ``accepted()``."""
    def sent():
        h.pub[f"{side}_info"].publish(info)
        time.sleep(0.02)
        return accepted()
    h.wait(sent, what)


def _diag_mentions(h, text: str) -> bool:
    return any(text in s.message for d in list(h.got["diag"]) for s in d.status)


def _reset(h) -> None:
    cli = h.client.create_client(Trigger, "/suture_perception/reset")
    assert cli.wait_for_service(timeout_sec=5.0)
    future = cli.call_async(Trigger.Request())
    h.wait(future.done, "reset")
    assert future.result().success
    with h.spinner.paused():
        h.client.destroy_client(cli)


def _detect_on(h, index: int) -> None:
    """A click pair on pair ``index`` (sent first) gives a Path from that pair."""
    h.send_pairs([index])
    before = len(h.got["path"])
    h.click(100, 80, T0 + index * PERIOD)
    h.click(200, 150, T0 + index * PERIOD)
    h.wait(lambda: len(h.got["path"]) > before, f"a Path from pair {index}")
    assert h.detector.calls[-1]["stamp"] == index % 256
    assert stamp_to_ns(h.got["path"][-1].header.stamp) == T0 + index * PERIOD


def test_an_unexpected_exception_in_a_callback_is_reported_and_the_node_goes_on(harness, monkeypatch):
    h = harness
    h.send_infos()

    def broken(side, msg):
        raise RuntimeError("injected fault")
    monkeypatch.setattr(h.node, "_on_info", broken)
    bad = model_to_camera_info(h.rig.left, FRAME)
    bad.k[0] = 401.0  # a new CameraInfo, so it is not skipped as a repeat
    h.wait(lambda: h.pub["left_info"].publish(bad) or h.node._counts["internal_errors"] >= 3,
           "three internal errors")
    h.wait_diag("internal error in left/camera_info: RuntimeError('injected fault')")
    assert any(s.level == b"\x02" for d in list(h.got["diag"]) for s in d.status
               if "internal error" in s.message)
    # logged once with its traceback (one record per place, type and message), counted every time
    left = {k: n for k, n in h.node._tracebacks.items() if k[0] == "left/camera_info"}
    assert list(left) == [("left/camera_info", "RuntimeError", "injected fault")] and sum(left.values()) >= 3
    monkeypatch.undo()
    _detect_on(h, 3)  # the executor lives: a valid case still works


def test_degenerate_calibrations_are_rejected_with_their_reason(harness):
    """The issue's crash (both P's with an all-zero third row: LinAlgError in from_models), a
    wrong-sign Tx (was 'nothing dark crosses the tip's epipolar line') and k1 = -5 (3 GB of V^C)."""
    h = harness
    h.send_infos()
    node = h.node
    zero_row = [model_to_camera_info(m, f) for m, f in ((h.rig.left, FRAME), (h.rig.right, "right"))]
    for info in zero_row:
        info.p[8:12] = [0.0, 0.0, 0.0, 0.0]
    for side, info in zip(("left", "right"), zero_row):
        _publish_until(h, side, info, f"{side} singular P refused",
                       lambda s=side: node._info_models[("left", "right").index(s)] is None)
    h.wait_diag("singular or non-rectified projection")
    h.send_infos()
    swapped = model_to_camera_info(h.rig.right, "right")
    swapped.p[3] = -swapped.p[3]
    _publish_until(h, "right", swapped, "the wrong-sign CameraInfo", lambda: node._info_models[RIGHT].P[0, 3] > 0)
    h.wait(lambda: h.send_pair(1, info=False) and False or "wrong sign" in node._last_error,
           "the wrong-sign baseline reported")
    assert node._last_error.startswith("stereo pair: calibration from left/camera_info + right/camera_info: "
                                       "stereo calibration: right camera 'right'")
    folded = model_to_camera_info(h.rig.left, FRAME)
    folded.d = [-5.0, 0.0, 0.0, 0.0, 0.0]
    _publish_until(h, "left", folded, "k1 = -5 refused", lambda: node._info_models[LEFT] is None)
    # said at once, and again with every pair dropped for want of that calibration
    h.wait(lambda: h.send_pair(3, info=False) and False or _diag_mentions(h, "its newest CameraInfo was refused: "
                                                                          "CameraInfo message: camera "), "why")
    h.wait_diag("folds the image")
    assert node._counts["internal_errors"] == 0 and h.detector.calls == []
    _detect_on(h, 2)


def test_far_future_stamps_are_refused_and_stray_ones_do_not_starve_the_synchroniser(harness):
    h = harness
    h.send_infos()
    node = h.node
    future = time.time_ns() + 10**6 * 10**9
    for k in range(10):
        h.pub["left"].publish(image_msg(future + k * PERIOD, value=0))
    h.wait_diag("ahead of the clock (node.max_future_stamp 5 s); refused")
    assert node._sync.queue_lengths() == [0, 0]
    # let them in: ten far-future left images in the synchroniser (they starved the node for good)
    assert h.set_params(node__max_future_stamp=1e9)[0].successful
    sent = [0]

    def queued():  # one at a time: a burst over best-effort QoS keeps only the reader's last few
        h.pub["left"].publish(image_msg(future + (sent[0] % 10) * PERIOD, value=0))
        sent[0] += 1
        time.sleep(0.01)
        return node._sync.queue_lengths()[0] >= 10
    h.wait(queued, "ten future images queued")
    pairs = node._counts["pairs"]
    h.send_pairs(range(20, 23))  # valid pairs still pair up
    assert node._counts["pairs"] >= pairs + 3
    _detect_on(h, 23)
    # ~/reset clears the synchroniser's queues, whatever is in them
    for k in range(3):
        h.pub["right"].publish(image_msg(T0 + (40 + k) * PERIOD, "right"))
    h.wait(lambda: node._sync.queue_lengths()[1] >= 3, "right images waiting for their partners")
    _reset(h)
    assert node._sync.queue_lengths() == [0, 0]


def test_blank_frame_ids_are_bad_input_and_outputs_keep_the_left_frame(harness):
    h = harness
    h.send_infos()
    for frame_id in (" ", "", "left\tframe"):
        h.pub["left"].publish(image_msg(T0 + 5 * PERIOD, frame_id=frame_id))
        h.wait_diag(f"left/image_raw: left image frame_id {frame_id!r} is not a frame name")
    assert h.node._counts["pairs"] == 0
    _detect_on(h, 6)
    assert {p.header.frame_id for p in h.got["path"]} == {FRAME}


def test_clicks_before_any_image_expire_by_their_stamps(harness):
    """Clicked at T0, before any image: the first pairs come 3 s later (stamps) and are not used."""
    h = harness
    h.send_infos()
    h.click(100, 80, T0)
    h.click(200, 150, T0)
    h.wait(lambda: h.node.operator.target is not None, "the click pair to wait for images")
    h.send_pairs([45])  # one pair: the left images are exactly 3.0 s past the click when it expires
    h.wait_diag("expired: no image pair within 0.5 s of its stamp, and the left images are 3.0 s past it")
    assert h.detector.calls == [] and h.node._counts["clicks_expired"] == 1
    _detect_on(h, 48)


def test_a_lone_tip_expires_by_the_next_clicks_stamp(harness):
    h = harness
    assert h.set_params(node__click_timeout=1.0)[0].successful
    h.send_pairs([30])
    h.click(10, 10, T0)                    # a tip ...
    h.click(100, 80, T0 + 30 * PERIOD)     # ... and a click 2 s later by the stamps: a new tip
    h.click(200, 150, T0 + 30 * PERIOD)
    h.wait(lambda: h.detector.calls, "detection")
    np.testing.assert_allclose(h.detector.calls[0]["tip"], [100, 80])
    np.testing.assert_allclose(h.detector.calls[0]["grasp"], [200, 150])


def test_a_stopped_camera_is_reported_and_its_stale_pairs_never_answer_a_click(harness):
    """The right images stop while the left ones go on: /diagnostics WARNs, a click on a new left
    image is not answered from the older pairs and expires once the left images are past it."""
    h = harness
    assert h.set_params(node__stream_timeout=0.3)[0].successful
    h.send_pairs(range(3))
    index = [3]

    def left_only(until):
        def step():
            h.pub["left"].publish(image_msg(T0 + index[0] * PERIOD))
            index[0] += 1
            time.sleep(0.02)
            return until()
        return step

    def stopped():
        return any("right images stopped" in s.message and s.level == b"\x01"
                   for d in list(h.got["diag"]) for s in d.status)
    h.wait(left_only(lambda: stopped() and index[0] > 20), "a WARN that the right images stopped")
    click = T0 + (index[0] - 1) * PERIOD  # on the newest left image: the newest pair is >1 s older
    h.click(100, 80, click)
    h.click(200, 150, click)
    h.wait(lambda: h.node.operator.target is not None, "the click pair to wait")
    h.wait(left_only(lambda: h.node._counts["clicks_expired"] >= 1), "the click pair to expire")
    h.wait_diag("expired: no image pair within 0.5 s of its stamp")
    assert h.detector.calls == [] and h.got["path"] == []
    _, values = h.diag_values()
    assert float(values["right_image_age_s"]) > 0.3
    # the right camera comes back: pairs again, the warning goes
    _detect_on(h, index[0] + 5)
    h.wait(lambda: "images stopped" not in h.diag_values()[0].message, "the warning to clear")


def test_stale_shared_memory_of_a_killed_process_is_removed(tmp_path):
    child = tmp_path / "participant.py"
    child.write_text("from suture_perception.ros import ros_env\nros_env.apply()\nimport rclpy, sys, time\n"
                     "from std_msgs.msg import Header\nrclpy.init()\nn = rclpy.create_node('shm_probe')\n"
                     "n.create_publisher(Header, 'shm_probe', 10)\nprint('up', flush=True)\ntime.sleep(60)\n")
    # discovery off: a peer (any process in the same domain) would map the segment, which then is
    # rightly not stale; one participant at a time for the same reason
    env = ros_env.local_dds_env() | {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}

    def participant():
        proc = subprocess.Popen([sys.executable, str(child)], stdout=subprocess.PIPE, env=env)
        assert proc.stdout.readline().strip() == b"up"
        segments = {line.split()[-1] for line in open(f"/proc/{proc.pid}/maps") if "/dev/shm/fastdds_" in line}
        assert segments
        return proc, {m for m in segments if "_port" not in m}  # ports may be shared with others

    procs = []
    try:
        killed, own = participant()
        procs.append(killed)
        killed.kill()
        killed.wait()
        assert own <= {str(p) for p in ros_env.stale_shm_segments(min_age_s=0.0)}
        assert ros_env.remove_stale_shm(min_age_s=0.0) > 60e6  # the 64 MiB segment at least
        assert not any(Path(m).exists() for m in own)
        alive, live = participant()
        procs.append(alive)
        assert not live & {str(p) for p in ros_env.stale_shm_segments(min_age_s=0.0)}
        ros_env.remove_stale_shm(min_age_s=0.0)
        assert all(Path(m).exists() for m in live)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        ros_env.remove_stale_shm(min_age_s=0.0)


def test_spin_survives_a_bad_message_and_ends_quietly_at_shutdown():
    """``spin_guarded``: an exception while the context is up is an internal error and the spin goes
    on; one raised as the context shuts down (SIGINT during a wait) ends the spin, not the process."""
    from suture_perception.ros.node import spin_guarded

    class Context:
        def __init__(self):
            self.up = True

        def ok(self):
            return self.up

    class Executor:
        def __init__(self):
            self.context, self.calls = Context(), 0

        def spin_once(self, timeout_sec):
            self.calls += 1
            if self.calls == 1:
                raise RuntimeError("Unable to convert call argument '0' to Python object")
            self.context.up = False  # SIGINT: rclpy's handler shut the context down during the wait
            raise RuntimeError("wait set handle destroyed")

    class Node:
        errors = []

        def _internal_error(self, where, exc):
            self.errors.append((where, str(exc)))

    node, executor = Node(), Executor()
    spin_guarded(executor, node)  # returns: no exception out of a shutdown
    assert executor.calls == 2 and node.errors == [("executor", "Unable to convert call argument '0' to Python object")]
