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

"""Child process for test_dds.py: publish synthetic bgr8 sensor_msgs/Image at a fixed rate.

header.stamp carries the wall-clock publish time (CLOCK_REALTIME, shared by processes
on one host) so the subscriber can compute the one-way latency; header.frame_id carries
the sequence number. Publishing starts once the writer has matched a reader and the parent
has written a line to stdin (it does when its reader has matched this writer: both sides
know each other, so even the first image cannot be dropped for want of discovery). With
``--ack-each`` every image is acknowledged before the next goes out, so a reader that falls
behind on a loaded machine slows the writer down instead of losing images from its history. Prints
one JSON line with what was sent and whether every reliable reader acknowledged it.
"""
from __future__ import annotations

import argparse
import array
import json
import select
import sys
import time

from suture_perception.ros import ros_env


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--topic", default="dds_test/image")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--width", type=int, default=1536)
    ap.add_argument("--height", type=int, default=1024)
    ap.add_argument("--qos", choices=["reliable", "sensor"], default="reliable")
    ap.add_argument("--depth", type=int, default=5)
    ap.add_argument("--ack-each", action="store_true",
                    help="reliable: wait until every reader acknowledged an image before the next (at most --rate)")
    ap.add_argument("--match-timeout", type=float, default=120.0,
                    help="s to wait for the reader and the parent's go (and, at the end, for acks)")
    args = ap.parse_args()

    ros_env.apply()
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, qos_profile_sensor_data
    from rclpy.duration import Duration
    from sensor_msgs.msg import Image

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("dds_test_image_pub", context=ctx)
    if args.qos == "sensor":
        qos = qos_profile_sensor_data
    else:
        qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
    pub = node.create_publisher(Image, args.topic, qos)

    deadline = time.monotonic() + args.match_timeout
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber matched"}), flush=True)
            return 3
        time.sleep(0.02)
    if not select.select([sys.stdin], [], [], max(0.0, deadline - time.monotonic()))[0] or not sys.stdin.readline():
        print(json.dumps({"error": "no go from the parent"}), flush=True)
        return 3

    msg = Image()
    msg.height, msg.width, msg.encoding, msg.step = args.height, args.width, "bgr8", 3 * args.width
    pattern = bytes(range(256)) * (3 * args.width * args.height // 256 + 1)
    msg.data = array.array("B", pattern[: 3 * args.width * args.height])

    period = 1.0 / args.rate
    t0 = time.monotonic()
    for i in range(args.count):
        delay = t0 + i * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg.header.frame_id = str(i)
        now = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        pub.publish(msg)
        if args.ack_each and args.qos == "reliable":  # flow control: never overwrite an unacknowledged image
            pub.wait_for_all_acked(Duration(seconds=args.match_timeout))
    # keep the writer alive until reliable samples are acknowledged (bounded)
    acked = False
    if args.qos == "reliable":
        acked = pub.wait_for_all_acked(Duration(seconds=args.match_timeout))
    else:
        time.sleep(0.5)  # best effort: no acknowledgement to wait for (README table only)
    print(json.dumps({"sent": args.count, "acked": acked, "duration_s": time.monotonic() - t0}), flush=True)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return 0


if __name__ == "__main__":
    sys.exit(main())
