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

"""The operator console's ROS node (``suture_perception_console``): subscriptions fill a ``ConsoleModel``,
the page's clicks are published and its reset calls the perception node's ``~/reset``. Imported only when
the console starts (``console.serve``), so ``suture-perception --help`` stays rclpy-free.
"""
from __future__ import annotations

import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..errors import InputError
from ..params import CONSOLE_NODE_NAME, CONSOLE_SCHEMA, Section, coerce, load_console_params, make_section
from ..tools.console_core import is_node_status, path_summary
from ..tools.console_http import ConsoleModel
from .conversions import image_to_numpy, ns_to_stamp, stamp_to_ns
from .node_params import parameter_descriptor

TOPIC_LEFT, TOPIC_RIGHT, TOPIC_CLICKS = "left/image_raw", "right/image_raw", "clicks"
RESET_TIMEOUT_S = 3.0


class ConsoleNode(Node):
    """Subscriptions fill a ``ConsoleModel``; ``publish_clicks`` and ``reset`` serve the page."""

    def __init__(self, **kwargs):
        super().__init__(CONSOLE_NODE_NAME, **kwargs)
        self.cfg = self._declare_parameters()
        node = self.cfg.node.rstrip("/") or "/suture_perception"
        self.model = ConsoleModel(self.cfg, self.resolve_topic_name(TOPIC_LEFT))
        self._subscribe(node)
        self._clicks = self.create_publisher(PointStamped, TOPIC_CLICKS, QoSProfile(depth=10))
        self._reset_name = f"{node}/reset"
        self._reset = self.create_client(Trigger, self._reset_name)
        self._node = node
        self._last_error = ""

    # ---- set-up
    def _declare_parameters(self) -> Section:
        """The ``console.*`` parameters (defaults from ``config/params.yaml``), checked by ``params.coerce``."""
        defaults = load_console_params()
        values = {}
        for name, value in defaults.items():
            key = f"console.{name}"
            self.declare_parameter(key, value, parameter_descriptor(key, CONSOLE_SCHEMA["console"][name]))
            values[name] = self.get_parameter(key).value
        return make_section("console", {k: coerce(f"console.{k}", v, CONSOLE_SCHEMA) for k, v in values.items()},
                            CONSOLE_SCHEMA)

    def _subscribe(self, node: str) -> None:
        """The camera images and the outputs of the perception node ``node`` (its name with namespace)."""
        reliable = QoSProfile(depth=10)
        self.create_subscription(Image, TOPIC_LEFT, self._on_left, qos_profile_sensor_data)
        self.create_subscription(Image, TOPIC_RIGHT, self._on_right, qos_profile_sensor_data)
        self.create_subscription(Image, f"{node}/debug_image", self._on_debug, QoSProfile(depth=1))
        self.create_subscription(PathMsg, f"{node}/thread_path", self._on_path, reliable)
        self.create_subscription(PoseStamped, f"{node}/grasp_pose", self._on_grasp, reliable)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, f"{node}/result", self._on_result, latched)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, reliable)

    # ---- subscriptions
    def _decode(self, msg, what: str):
        try:
            return image_to_numpy(msg)
        except InputError as exc:
            self.model.event("error", f"{what}: {exc}")
            return None

    def _on_left(self, msg) -> None:
        now = time.monotonic()
        img = self._decode(msg, "left image")
        if img is not None:
            self.model.live.put(img, None, stamp_to_ns(msg.header.stamp), msg.header.frame_id, now)
            self.model.frame_arrived(now)

    def _on_right(self, msg) -> None:
        img = self._decode(msg, "right image")
        if img is not None:
            self.model.live.set_right(stamp_to_ns(msg.header.stamp), img)

    def _on_debug(self, msg) -> None:
        img = self._decode(msg, "debug image")
        if img is not None:
            self.model.debug.put(img, None, stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                 time.monotonic())

    def _on_path(self, msg) -> None:
        pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses])
        self.model.set_path(dict(path_summary(pts), stamp_ns=str(stamp_to_ns(msg.header.stamp))))

    def _on_grasp(self, msg) -> None:
        p = msg.pose.position
        self.model.set_grasp([p.x, p.y, p.z])

    def _on_result(self, msg) -> None:
        self.model.set_result(msg.data, time.monotonic())

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if is_node_status(status.name, status.hardware_id, self._node):
                values = {kv.key: kv.value for kv in status.values}
                level = status.level  # a ``byte`` field: bytes of length 1 in rclpy
                level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
                self.model.set_diagnostics(level, status.message, values, time.monotonic())

    # ---- the page's actions (HTTP threads)
    def publish_clicks(self, clicks) -> None:
        for click in clicks:
            msg = PointStamped(header=Header(frame_id=click.frame.frame_id,
                                             stamp=ns_to_stamp(click.frame.stamp_ns)))
            msg.point.x, msg.point.y = float(click.u), float(click.v)
            self._clicks.publish(msg)

    def reset(self) -> tuple[bool, str]:
        if not self._reset.service_is_ready():
            return False, f"reset: service {self._reset_name} is not available (is the node running?)"
        done = threading.Event()
        future = self._reset.call_async(Trigger.Request())
        future.add_done_callback(lambda _: done.set())
        if not done.wait(RESET_TIMEOUT_S):
            future.cancel()
            return False, f"reset: {self._reset_name} did not answer within {RESET_TIMEOUT_S:g} s"
        response = future.result()
        message = response.message if response.message.startswith("reset") else f"reset: {response.message}"
        return bool(response.success), message
