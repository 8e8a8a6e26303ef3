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
``console_core``, the ROS node ``console_node``; this module has the entry points. DDS settings are the
user's own (no ``ros_env``), like the node's.
"""
from __future__ import annotations

import argparse
import sys
import threading

from ..errors import InputError
from ..params import CONSOLE_NODE_NAME, load_console_params


def _node_class():
    """The rclpy node class (imported on use: ``suture-perception --help`` stays rclpy-free)."""
    from .console_node import ConsoleNode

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
