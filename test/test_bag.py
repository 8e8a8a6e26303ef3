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

"""rosbag2 writing (mcap, sqlite3), reading, and replay through DDS (ros.bag_write, ros.bag_read, ros.replay)."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from suture_perception.ros import ros_env
from suture_perception.ros.bag_read import bag_info, read_bag
from suture_perception.ros.bag_write import Click, StereoFrame, write_stereo_bag
from suture_perception.ros.replay import replay
from suture_perception.geometry.camera import CameraModel
from suture_perception.errors import InputError
from spinning import drain, spin_until
from waiting import DEADLINE_S

ENV = ros_env.apply()  # replay() itself keeps the environment's DDS settings: keep them on this host
HELPERS = Path(__file__).resolve().parent / "helpers"
PERIOD_NS = 66_666_667  # 15 Hz
T0 = 1_700_000_000_000_000_000
TOPICS = ["/left/image_raw", "/left/camera_info", "/right/image_raw", "/right/camera_info", "/clicks"]


def _camera(width: int, height: int, k1: float) -> CameraModel:
    f = 1.2 * width
    return CameraModel(width=width, height=height, K=[[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]],
                       D=[k1, 0.01, 0.0, 0.0, 0.0], P=[[f, 0, width / 2, -0.05 * f], [0, f, height / 2, 0],
                                                       [0, 0, 1, 0]])


def _frames(rng: np.random.Generator) -> list[StereoFrame]:
    """Four 320x240 pairs (colour left, mono right) at 15 Hz, then one full-size bgr8 pair."""
    small_l, small_r, full = _camera(320, 240, -0.1), _camera(320, 240, -0.12), _camera(1536, 1024, -0.2)
    frames = [StereoFrame(T0 + i * PERIOD_NS, rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
                          rng.integers(0, 256, (240, 320), dtype=np.uint8), small_l, small_r)
              for i in range(4)]
    frames.append(StereoFrame(T0 + 4 * PERIOD_NS, rng.integers(0, 256, (1024, 1536, 3), dtype=np.uint8),
                              rng.integers(0, 256, (1024, 1536, 3), dtype=np.uint8), full, full))
    return frames


CLICKS = [Click(T0 + 2 * PERIOD_NS + 30_000_000, T0 + PERIOD_NS, 160.25, 100.5),   # tip, on frame 1
          Click(T0 + PERIOD_NS + 10_000_000, T0 + PERIOD_NS, 200.0, 120.75)]       # given out of order


@pytest.fixture(scope="module")
def frames():
    return _frames(np.random.default_rng(7))


@pytest.fixture(scope="module")
def bags(tmp_path_factory, frames):
    root = tmp_path_factory.mktemp("bags")
    return {st: write_stereo_bag(root / st, frames, CLICKS, storage=st) for st in ("mcap", "sqlite3")}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_written_bag_content(bags, frames, storage):
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import CameraInfo, Image

    msgs = list(read_bag(bags[storage]))
    info = bag_info(bags[storage])
    assert info.message_count == len(msgs) == 4 * len(frames) + len(CLICKS)
    assert {t.name: t.msgtype for t in info.topics} == dict(zip(TOPICS, [
        "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CameraInfo", "geometry_msgs/msg/PointStamped"]))
    assert all(q.reliability.name == "RELIABLE" and q.durability.name == "VOLATILE"
               for t in info.topics for q in t.qos) and all(t.qos for t in info.topics)
    times = [m[2] for m in msgs]
    assert times == sorted(times)

    # CDR written by rosbags must deserialize with the real ROS type support
    classes = {"sensor_msgs/msg/Image": Image, "sensor_msgs/msg/CameraInfo": CameraInfo,
               "geometry_msgs/msg/PointStamped": PointStamped}
    by_topic: dict[str, list] = {t: [] for t in TOPICS}
    for topic, msgtype, record_ns, raw in msgs:
        by_topic[topic].append((record_ns, deserialize_message(raw, classes[msgtype])))
    for side in ("left", "right"):
        images, infos = by_topic[f"/{side}/image_raw"], by_topic[f"/{side}/camera_info"]
        assert len(images) == len(infos) == len(frames)
        for frame, (rec, img), (_, inf) in zip(frames, images, infos):
            src, cam = getattr(frame, side), getattr(frame, f"{side}_info")
            stamp = img.header.stamp.sec * 1_000_000_000 + img.header.stamp.nanosec
            assert rec == stamp == frame.stamp_ns
            assert inf.header.stamp == img.header.stamp
            assert img.header.frame_id == inf.header.frame_id == f"{side}_camera_optical_frame"
            assert img.encoding == ("bgr8" if src.ndim == 3 else "mono8")
            assert (img.height, img.width, img.step) == (src.shape[0], src.shape[1], src[0].size)
            assert np.array_equal(np.frombuffer(bytes(img.data), np.uint8).reshape(src.shape), src)
            assert (inf.width, inf.height, inf.distortion_model) == (cam.width, cam.height, "plumb_bob")
            np.testing.assert_allclose(np.reshape(inf.k, (3, 3)), cam.K)
            np.testing.assert_allclose(inf.d, cam.D)
            np.testing.assert_allclose(np.reshape(inf.r, (3, 3)), cam.R)
            np.testing.assert_allclose(np.reshape(inf.p, (3, 4)), cam.P)
            assert (inf.binning_x, inf.binning_y, inf.roi.width, inf.roi.height) == (0, 0, 0, 0)
    # left and right of a pair share the stamp
    assert [r for r, _ in by_topic["/left/image_raw"]] == [r for r, _ in by_topic["/right/image_raw"]]
    clicks = sorted(CLICKS, key=lambda c: c.record_ns)
    assert [r for r, _ in by_topic["/clicks"]] == [c.record_ns for c in clicks]
    for click, (_, msg) in zip(clicks, by_topic["/clicks"]):
        assert msg.header.frame_id == "left_camera_optical_frame"
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == click.frame_stamp_ns
        assert (msg.point.x, msg.point.y, msg.point.z) == (click.u, click.v, 0.0)


def test_write_rejects_bad_input(tmp_path, frames):
    cam = frames[0].left_info
    with pytest.raises(InputError, match="exists already"):
        write_stereo_bag(tmp_path, frames[:1], [])
    with pytest.raises(InputError, match="storage"):
        write_stereo_bag(tmp_path / "x", frames[:1], [], storage="rosbag1")
    bad_size = StereoFrame(T0, np.zeros((10, 10, 3), np.uint8), frames[0].right, cam, cam)
    with pytest.raises(InputError, match="10x10"):
        write_stereo_bag(tmp_path / "size", [bad_size], [])
    assert not (tmp_path / "size").exists(), "a failed write must not leave a partial bag"
    with pytest.raises(InputError, match="increasing"):
        write_stereo_bag(tmp_path / "order", [frames[1], frames[0]], [])
    with pytest.raises(InputError, match="uint8"):
        write_stereo_bag(tmp_path / "dtype", [StereoFrame(T0, frames[0].left.astype(float), frames[0].right,
                                                          cam, cam)], [])
    with pytest.raises(InputError, match="camera model"):
        write_stereo_bag(tmp_path / "cam", [StereoFrame(T0, frames[0].left, frames[0].right, None, cam)], [])


@pytest.fixture(scope="module")
def broken(tmp_path_factory, bags):
    root = tmp_path_factory.mktemp("broken")
    (root / "empty").mkdir()
    (root / "random.mcap").write_bytes(np.random.default_rng(1).bytes(4000))
    (root / "random.db3").write_bytes(np.random.default_rng(2).bytes(4000))
    out = {"nonexistent": root / "nope", "empty": root / "empty", "random_mcap": root / "random.mcap",
           "random_db3": root / "random.db3"}
    for st, ext in (("mcap", "mcap"), ("sqlite3", "db3")):
        trunc = root / f"trunc_{st}"
        trunc.mkdir()
        (trunc / "metadata.yaml").write_bytes((bags[st] / "metadata.yaml").read_bytes())
        data = next(bags[st].glob(f"*.{ext}")).read_bytes()
        (trunc / f"{st}.{ext}").write_bytes(data[: len(data) // 2])
        (trunc / "metadata.yaml").write_text((trunc / "metadata.yaml").read_text().replace(
            f"{bags[st].name}.{ext}", f"{st}.{ext}"))
        out[f"truncated_{st}"] = trunc
    return out


@pytest.mark.parametrize("case", ["nonexistent", "empty", "random_mcap", "random_db3",
                                  "truncated_mcap", "truncated_sqlite3"])
def test_read_broken_bag(broken, case):
    with pytest.raises(InputError) as info:
        for _ in read_bag(broken[case]):
            pass
    assert "\n" not in str(info.value) and str(broken[case]) in str(info.value)


def _replay_cli(*args: str, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(HELPERS / "replay_cli.py"), "replay", *args],
                            env=env or ros_env.local_dds_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("case", ["nonexistent", "truncated_mcap"])
def test_cli_broken_bag_exit_2(broken, case):
    proc = _replay_cli(str(broken[case]))
    out, err = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("suture-perception replay: error: "), err


def test_cli_bad_arguments_exit_2(bags):
    for args in (["--rate", "0"], ["--start-offset", "-1"], ["--remap", "nocolon"], ["--start-offset", "99"]):
        proc = _replay_cli(str(bags["mcap"]), *args)
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode == 2 and len(err.strip().splitlines()) == 1, (args, err)


def _padded_equal(got: bytes, want: bytes) -> bool:
    """DDS may append CDR alignment padding (zeros up to 4 bytes) to a serialized sample."""
    return got[: len(want)] == want and len(got) - len(want) < 4 and not got[len(want):].strip(b"\0")


def test_replay_through_dds_complete_and_in_order(bags):
    """A ``suture-perception replay`` child publishes the mcap bag; this process records it."""
    env = ros_env.apply()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from suture_perception.ros.replay import _message_class

    expected: dict[str, list[bytes]] = {}
    for topic, _, _, raw in read_bag(bags["sqlite3"]):  # the same content as the mcap bag
        expected.setdefault(topic, []).append(raw)
    expected["/operator/clicks"] = expected.pop("/clicks")

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_test_recorder", context=ctx)
    got: dict[str, list[bytes]] = {t: [] for t in expected}
    specs = {("/operator/clicks" if spec.name == "/clicks" else spec.name): spec
             for spec in bag_info(bags["mcap"]).topics}
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    proc = _replay_cli(str(bags["mcap"]), "--wait-for-subscribers", "1", "--wait-timeout", str(DEADLINE_S),
                       "--remap", "/clicks:=/operator/clicks", env=env)
    try:
        # Subscribe once this participant knows the replay's writers: a new reader matches the
        # writers already known, so when the replay sees its writers matched (and starts), every
        # reader takes its messages, also the best-effort one that would drop an unknown writer's.
        spin_until(executor, lambda: all(node.count_publishers(n) for n in specs) or proc.poll() is not None,
                   "the replay's publishers")
        for name, spec in specs.items():
            # images: a best-effort (sensor-data) reader must match the reliable replay writer too
            qos = (qos_profile_sensor_data if spec.name == "/left/image_raw"
                   else QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
            node.create_subscription(_message_class(spec.msgtype), name,
                                     lambda raw, n=name: got[n].append(raw), qos, raw=True)
        spin_until(executor, lambda: proc.poll() is not None, "the replay to finish")
        drain(executor)  # it ends once the reliable readers acknowledged everything
    finally:
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate(timeout=DEADLINE_S)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert proc.returncode == 0, err[-1000:]
    assert "replay: done: 22 messages" in err
    for topic, want in expected.items():
        assert len(got[topic]) == len(want), f"{topic}: {len(got[topic])}/{len(want)} arrived"
        assert all(_padded_equal(g, w) for g, w in zip(got[topic], want)), f"{topic}: content/order differs"


def test_cli_sigint_stops_looping_replay(bags):
    """``replay --loop`` runs until SIGINT, then shuts down cleanly with exit code 0."""
    env = ros_env.apply()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_test_sigint", context=ctx)
    infos: list = []
    node.create_subscription(CameraInfo, "/left/camera_info", infos.append,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    proc = _replay_cli(str(bags["mcap"]), "--loop", "--rate", "5", env=env)
    try:
        spin_until(executor, lambda: len(infos) >= 2 * 5 or proc.poll() is not None, "two passes")
        assert proc.poll() is None, "replay --loop ended by itself"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert len(infos) >= 10
    assert proc.returncode == 0, err[-1000:]
    assert "replay: interrupted:" in err and "Traceback" not in err


class SimClock:
    """Simulated time for ``replay``: a wait advances it at once by exactly the time asked, so
    the schedule is checked exactly instead of against a loaded machine's sleeps."""

    def __init__(self):
        self.t = 1000.0

    def now(self) -> float:
        return self.t

    def wait(self, stop: threading.Event, seconds: float) -> bool:
        self.t += seconds
        return stop.is_set()


def _publish_times(bag: Path, **kwargs) -> tuple[list[tuple[str, int, float]], object]:
    """Run ``replay`` in this process on a ``SimClock``; (topic, record_ns, time) of every publish."""
    log: list[tuple[str, int, float]] = []
    clock = SimClock()
    stats = replay(bag, on_published=lambda topic, ns, _: log.append((topic, ns, clock.now())), timer=clock,
                   **kwargs)
    return log, stats


def test_replay_timing_rate_offset_loop(tmp_path):
    """Recorded timing is reproduced and scaled by ``rate``; start offset and loop work."""
    cam = _camera(64, 48, 0.0)
    img = np.zeros((48, 64), np.uint8)
    frames = [StereoFrame(T0 + i * PERIOD_NS, img, img, cam, cam) for i in range(10)]  # 0.6 s
    bag = write_stereo_bag(tmp_path / "timing", frames, [], storage="sqlite3")
    span_bag = 9 * PERIOD_NS / 1e9

    log1, stats1 = _publish_times(bag, rate=1.0)
    log2, _ = _publish_times(bag, rate=2.0)
    span1, span2 = log1[-1][2] - log1[0][2], log2[-1][2] - log2[0][2]
    assert stats1.published == 40 and stats1.loops == 1 and not stats1.stopped
    assert span1 == pytest.approx(span_bag, abs=1e-9) and stats1.duration_s == pytest.approx(span_bag, abs=1e-9)
    assert span2 == pytest.approx(span_bag / 2, abs=1e-9)
    # every message of the rate-1 run went out at its recorded time
    lag = [(t - log1[0][2]) - (ns - T0) / 1e9 for _, ns, t in log1]
    assert max(map(abs, lag)) < 1e-9, lag

    log_off, _ = _publish_times(bag, start_offset=0.3)
    assert {ns for _, ns, _ in log_off} == {f.stamp_ns for f in frames if f.stamp_ns - T0 >= 0.3e9}

    stop = threading.Event()

    def stop_after(topic, ns, published):
        if published == 100:
            stop.set()

    stats = replay(bag, rate=4.0, loop=True, stop_event=stop, on_published=stop_after, timer=SimClock())
    assert stats.stopped and stats.published == 100 and stats.loops == 2


def test_replay_rejects_bad_arguments(bags, tmp_path):
    for kwargs, msg in (({"rate": 0}, "rate"), ({"rate": float("nan")}, "rate"),
                        ({"start_offset": -1.0}, "offset"), ({"start_offset": 10.0}, "beyond"),
                        ({"qos": "fast"}, "qos")):
        with pytest.raises(InputError, match=msg):
            replay(bags["mcap"], **kwargs)
    with pytest.raises(InputError, match="does not exist"):
        replay(tmp_path / "no_such_bag")


def test_namespace_and_frame_ids(tmp_path, frames):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image

    bag = write_stereo_bag(tmp_path / "ns", frames[:1], CLICKS[:1], namespace="/stereo/", left_frame_id="cam_l",
                           right_frame_id="cam_r")
    assert sorted(t.name for t in bag_info(bag).topics) == sorted(f"/stereo{t}" for t in TOPICS)
    frame_ids = {topic: deserialize_message(raw, Image).header.frame_id
                 for topic, msgtype, _, raw in read_bag(bag) if msgtype == "sensor_msgs/msg/Image"}
    assert frame_ids == {"/stereo/left/image_raw": "cam_l", "/stereo/right/image_raw": "cam_r"}
