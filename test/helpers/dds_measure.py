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

"""Delivery and latency of full-size images between two processes over the SHM profile.

``measure()`` starts ``image_pub.py`` as a child (with ``ros_env.local_dds_env()``) and
subscribes in the calling process; test_dds.py uses it, and run as a script it prints a
Markdown table for both QoS choices (the numbers quoted in the README):

    .venv/bin/python test/helpers/dds_measure.py --qos reliable sensor --rate 10 15 30
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from spinning import drain, spin_until
from suture_perception.ros import ros_env

HERE = Path(__file__).resolve().parent


@dataclass
class Result:
    sent: int
    received: int
    corrupted: list[str]
    latencies_ms: list[float] = field(default_factory=list)
    returncode: int = 0
    stderr: str = ""

    def row(self, qos: str, rate: float) -> str:
        lat = sorted(self.latencies_ms) or [float("nan")]
        p95 = lat[int(0.95 * (len(lat) - 1))]
        return (f"| {qos} | {rate:g} Hz | {self.received}/{self.sent} | {statistics.median(lat):.1f} | "
                f"{p95:.1f} | {lat[-1]:.1f} |")


def measure(qos: str = "reliable", count: int = 50, rate: float = 10.0, width: int = 1536, height: int = 1024,
            depth: int = 5, on_running: Callable[[int], None] | None = None, reader_depth: int | None = None,
            ack_each: bool = False) -> Result:
    """Publish ``count`` bgr8 images from a child process, receive them here.

    ``depth`` is the writer's (and by default the reader's) KEEP_LAST history; ``reader_depth``
    sets the reader's own; ``ack_each`` makes the writer wait for each image's acknowledgement.

    ``on_running(pid)`` is called once, when the first image has arrived (the child's
    participant is up and matched), e.g. to inspect the child's sockets and mappings.
    """
    env = ros_env.apply()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("dds_measure_sub", context=ctx)
    expected = (bytes(range(256)) * (3 * width * height // 256 + 1))[: 3 * width * height]
    received: dict[int, float] = {}
    corrupted: list[str] = []

    def on_image(msg: Image) -> None:
        latency = time.time_ns() - (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        if (msg.width, msg.height, msg.encoding) != (width, height, "bgr8") or bytes(msg.data) != expected:
            corrupted.append(msg.header.frame_id)
        received[int(msg.header.frame_id)] = latency / 1e6

    sub_qos = (qos_profile_sensor_data if qos == "sensor" else
               QoSProfile(depth=reader_depth or depth, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST))
    sub = node.create_subscription(Image, "dds_test/image", on_image, sub_qos)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pub = subprocess.Popen(
        [sys.executable, str(HERE / "image_pub.py"), "--count", str(count), "--rate", str(rate),
         "--width", str(width), "--height", str(height), "--qos", qos, "--depth", str(depth)]
        + (["--ack-each"] if ack_each else []),
        env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the child publishes once its writer matched this reader and this reader matched it
        spin_until(executor, lambda: sub.get_publisher_count() > 0 or pub.poll() is not None,
                   "the image publisher to be matched")
        if pub.poll() is None:
            pub.stdin.write("go\n")
            pub.stdin.flush()
        if on_running is not None:  # tell the caller once the first image is in
            spin_until(executor, lambda: pub.poll() is not None or received, "the first image")
            if received:
                on_running(pub.pid)
        spin_until(executor, lambda: pub.poll() is not None, "the publisher to finish")
        drain(executor)  # it exits once this reader acknowledged every image: take what is waiting
    finally:
        if pub.poll() is None:
            pub.kill()
        out, err = pub.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    lines = out.splitlines()
    sent = json.loads(lines[-1]).get("sent", 0) if lines else 0
    return Result(sent, len(received), corrupted, list(received.values()), pub.returncode, err)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--qos", nargs="+", choices=["reliable", "sensor"], default=["reliable", "sensor"])
    ap.add_argument("--rate", nargs="+", type=float, default=[10.0, 15.0, 30.0])
    ap.add_argument("--count", type=int, default=50)
    args = ap.parse_args()
    print("| QoS | rate | delivered | median ms | p95 ms | max ms |\n|---|---|---|---|---|---|")
    for rate in args.rate:
        for qos in args.qos:
            print(measure(qos, args.count, rate).row(qos, rate), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
