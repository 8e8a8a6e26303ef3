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

"""Operator console in the browser: ``suture-perception console`` / ``suture_perception_console``.

A ROS node (``suture_perception_console``) that serves one page on ``http://127.0.0.1:8088/``
(``console.host``, ``console.port``): the live left image (or left | right), clicks on it
published as ``geometry_msgs/PointStamped`` on ``clicks`` (stamp and frame id of the frame the
page showed, full-resolution left pixels), and the node's outputs: ``<node>/debug_image``,
``<node>/result`` (JSON, transient local), ``<node>/thread_path``, ``<node>/grasp_pose`` and its
``/diagnostics`` state. Keys on the page: ``r`` calls ``<node>/reset``, ``Esc`` drops a lone tip
click, ``space`` freezes the view. The web part is ``console_http``, the pure part
``console_core``; this module is the rclpy adapter and the entry points. DDS settings are the
user's own (no ``ros_env``), like the node's.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

from ..errors import InputError
from ..params import CONSOLE_NODE_NAME, CONSOLE_SCHEMA, load_console_params

TOPIC_LEFT, TOPIC_RIGHT, TOPIC_CLICKS = "left/image_raw", "right/image_raw", "clicks"
RESET_TIMEOUT_S = 3.0


def _node_class():
    """The rclpy node class (imported on use: ``suture-perception --help`` stays rclpy-free)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header, String
    from std_srvs.srv import Trigger

    import numpy as np

    from ..tools.console_core import is_node_status, path_summary
    from ..tools.console_http import ConsoleModel
    from .node_params import parameter_descriptor
    from .conversions import image_to_numpy, ns_to_stamp, stamp_to_ns

    class ConsoleNode(Node):
        """Subscriptions fill a ``ConsoleModel``; ``publish_clicks`` and ``reset`` serve the page."""

        def __init__(self, **kwargs):
            super().__init__(CONSOLE_NODE_NAME, **kwargs)
            defaults = load_console_params()
            values = {}
            for name, value in defaults.items():
                key = f"console.{name}"
                self.declare_parameter(key, value, parameter_descriptor(key, CONSOLE_SCHEMA["console"][name]))
                values[name] = self.get_parameter(key).value
            from ..params import Section, coerce

            self.cfg = Section("console", {k: coerce(f"console.{k}", v, CONSOLE_SCHEMA) for k, v in values.items()})
            node = self.cfg.node.rstrip("/") or "/suture_perception"
            self.model = ConsoleModel(self.cfg, self.resolve_topic_name(TOPIC_LEFT))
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
            self._clicks = self.create_publisher(PointStamped, TOPIC_CLICKS, reliable)
            self._reset_name = f"{node}/reset"
            self._reset = self.create_client(Trigger, self._reset_name)
            self._node = node
            self._last_error = ""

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

    return ConsoleNode


def serve(ros_args: list[str] | None = None) -> int:
    """Run the console node and its web server until SIGINT/SIGTERM; returns the exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ..tools.console_http import ConsoleServer

    rclpy.init(args=ros_args)
    node = server = None
    try:
        try:
            node = _node_class()()
        except Exception as exc:  # noqa: BLE001 - rclpy's parameter exceptions and the like: one line
            raise InputError(str(exc).splitlines()[0] if str(exc) else repr(exc)) from None
        server = ConsoleServer(node.model, node, node.cfg.host, node.cfg.port)
        threading.Thread(target=server.serve_forever, name="console_http", daemon=True).start()
        node.get_logger().info(f"operator console on {server.url}")
        print(f"{CONSOLE_NODE_NAME}: serving {server.url}", flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if server is not None:
            server.shutdown()
            server.server_close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    cfg = load_console_params()
    parser.add_argument("--host", default=None, help=f"address to bind (default {cfg.host}: this machine only)")
    parser.add_argument("--port", type=int, default=None, help=f"web server port (default {cfg.port}; 0: any)")
    parser.add_argument("--node", default=None, help=f"the perception node's name (default {cfg.node})")
    parser.add_argument("--namespace", default="", help="namespace of the camera and click topics")
    parser.add_argument("--ros-args", dest="extra", nargs=argparse.REMAINDER, default=[],
                        help="further ROS arguments (remappings -r left/image_raw:=..., -p console.<name>:=...)")


def run(args: argparse.Namespace) -> int:
    ros = ["--ros-args"]
    for name in ("host", "port", "node"):
        value = getattr(args, name)
        if value is not None:
            ros += ["-p", f"console.{name}:={value}"]
    if args.namespace:
        ros += ["-r", f"__ns:={args.namespace}"]
    return serve(ros + list(args.extra))


def main(args: list[str] | None = None) -> int:
    """``suture_perception_console`` (``ros2 run suture_perception suture_perception_console``)."""
    from ..tools.cli import run_reporting

    return run_reporting(CONSOLE_NODE_NAME, lambda: serve(sys.argv if args is None else args))


if __name__ == "__main__":
    sys.exit(main())
