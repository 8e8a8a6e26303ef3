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

"""Replay of bags recorded elsewhere: topics of types not installed here, topic filters, /clock."""
from __future__ import annotations

from pathlib import Path

import pytest

from suture_perception.ros import ros_env
from suture_perception.ros.replay import _Clock, replay
from suture_perception.errors import InputError

ENV = ros_env.apply()
T0 = 1_700_000_000_000_000_000


def _recorded_bag(path: Path) -> Path:
    """A bag laid out as ``ros2 bag record`` does (metadata version 9, mcap) with a ``/tf_static``
    topic of a type this installation lacks (tf2_msgs) beside two std_msgs topics."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    String, Header = ts.types["std_msgs/msg/String"], ts.types["std_msgs/msg/Header"]
    TF, TS = ts.types["tf2_msgs/msg/TFMessage"], ts.types["geometry_msgs/msg/TransformStamped"]
    Time, Tr = ts.types["builtin_interfaces/msg/Time"], ts.types["geometry_msgs/msg/Transform"]
    V3, Q = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    tf = TF(transforms=[TS(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="world"),
                           child_frame_id="left_camera_optical_frame",
                           transform=Tr(translation=V3(x=0.0, y=0.0, z=0.1), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        c_tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_a = writer.add_connection("/a", "std_msgs/msg/String", typestore=ts)
        c_b = writer.add_connection("/b", "std_msgs/msg/String", typestore=ts)
        writer.write(c_tf, T0, bytes(ts.serialize_cdr(tf, "tf2_msgs/msg/TFMessage")))
        for i in range(3):
            for conn in (c_a, c_b):
                writer.write(conn, T0 + (i + 1) * 10_000_000,
                             bytes(ts.serialize_cdr(String(data=f"{conn.topic} {i}"), "std_msgs/msg/String")))
    return path


def _played(bag: Path, **kwargs) -> list[str]:
    topics: list[str] = []
    replay(bag, on_published=lambda topic, ns, n: topics.append(topic), **kwargs)
    return topics


def test_unknown_types_are_skipped_with_one_warning(tmp_path, capsys):
    pytest.importorskip("rosbags")
    try:
        import tf2_msgs  # noqa: F401
        pytest.skip("tf2_msgs is installed here: the type is not unknown")
    except ImportError:
        pass
    topics = _played(_recorded_bag(tmp_path / "rec"))
    assert sorted(topics) == ["/a"] * 3 + ["/b"] * 3
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "/tf_static" in warnings[0] and "tf2_msgs/msg/TFMessage" in warnings[0]


def test_topics_and_exclude_select_what_plays(tmp_path):
    bag = _recorded_bag(tmp_path / "rec")
    assert _played(bag, topics=["/a"]) == ["/a"] * 3
    assert _played(bag, topics=["a", "/b"], exclude=["/b"]) == ["/a"] * 3
    assert _played(bag, exclude=["/a"]) == ["/b"] * 3
    with pytest.raises(InputError, match="no topic"):
        _played(bag, topics=["/tf_static"], exclude=[])
    with pytest.raises(InputError, match="clock"):
        _played(bag, clock_hz=-1.0)


class _FakeNode:
    def __init__(self):
        self.published = []

    def create_publisher(self, cls, topic, depth):
        node = self

        class Pub:
            def publish(self, msg):
                node.published.append((topic, msg.clock.sec, msg.clock.nanosec))
        return Pub()


def test_clock_carries_the_bag_time_at_most_at_its_rate():
    pytest.importorskip("rosgraph_msgs")
    node = _FakeNode()
    clock = _Clock(node, hz=10.0)  # one tick per 100 ms of bag time at most
    for ms in (0, 20, 99, 100, 150, 260):
        clock.tick(T0 + ms * 1_000_000)
    sec, ns = divmod(T0, 1_000_000_000)
    assert node.published == [("/clock", sec, ns), ("/clock", sec, ns + 100_000_000),
                              ("/clock", sec, ns + 260_000_000)]
