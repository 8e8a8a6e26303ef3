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

"""ROS 2 node ``suture_perception``: clicks + synchronised stereo images -> 3D suture thread.

Data flow (issue #5):

* ``left/image_raw`` and ``right/image_raw`` are decoded in their subscription callbacks
  (``ros_conversions.image_to_numpy``) and paired by an approximate-time synchroniser
  (``sync.make_synchronizer``; ``node.sync_slop``, ``node.sync_queue_size``). A complete pair
  gets the newest calibration (``left/camera_info`` + ``right/camera_info``, or the
  ``node.*_camera_info_url`` YAML files when no CameraInfo has arrived) and goes into a
  small buffer of recent pairs and into a drop-oldest work queue. Callbacks never run
  detection, so the executor never blocks.
* ``clicks`` (``geometry_msgs/PointStamped``, pixels of the left image): the first click is
  the thread's cut tip, the second the grasp point (Section II-B and III-A of the paper); a
  lone tip click expires after ``node.click_timeout`` (by the clock, or by a later stamp of a
  click or a left image). A complete pair is processed on the buffered image pair nearest the
  click's stamp if within ``node.click_stamp_tolerance``, never on a farther (stale) one: it
  waits, and expires with a log line and a WARN once the left images are past its stamp by
  the tolerance or after ``node.click_timeout``. An unstamped pair takes the newest pair that
  had arrived by it. ``node.mouse_click_topic`` adds an unstamped ``geometry_msgs/Point``
  click topic (rqt_image_view's ``<image topic>_mouse_left``).
* One worker thread calls ``detect.detect`` (CCIC, IPdIC, reconstruction) and publishes
  ``~/thread_path``, ``~/tip_pose``, ``~/grasp_pose``, ``~/markers`` and, while somebody
  subscribes, ``~/debug_image``; all carry the left image's frame_id and stamp. With
  ``node.tracking`` it keeps detecting on every new pair (the paper's sudden-drop handling of
  Fig. 9), seeded with the tip and grasp predicted from the previous result, in a search region
  that grows with the expected motion (``node.track_drop_px``), the grasp kept at the clicked
  arc length from the tip; a frame whose grasp lands more than ``node.track_max_jump_px`` (plus its
  predicted travel) from where it was predicted or whose length
  changes by more than ``node.track_max_length_change`` counts as a failure, and after
  ``node.lost_after`` consecutive failures the node reports ``lost`` (no Path is published for a
  failed frame). The click protocol and tracking are ``operator.Operator`` (pure, no rclpy).
* Every stereo result checks itself (``verify.py``): one below ``verify.min_confidence``
  publishes no Path and no pose; it logs one line, sets /diagnostics WARN with the failed
  checks and publishes the debug overlay with them drawn; in tracking it counts as a failed frame.
* ``~/result`` (std_msgs/String, JSON of ``verify.status_document``; reliable, transient local,
  depth 1, so a late subscriber gets the last one): the verdict of every processed frame - stamp,
  ok, confidence, failed checks, length, grasp pose or the error.
* ``/diagnostics``: state, last error, latency (pair arrival -> published Path), rates,
  queue sizes, image ages; a WARN while one camera's images have stopped for
  ``node.stream_timeout`` and the other's arrive; ``~/reset`` (std_srvs/Trigger) drops clicks,
  tracking, buffered pairs and the synchroniser's queues.
* Hostile input: images with a blank frame_id or stamped more than ``node.max_future_stamp``
  ahead of the clock are bad input like undecodable ones (one log line, ERROR on
  /diagnostics); every executor callback is guarded, so an unexpected exception is logged once
  with its traceback, reported as ERROR and the node goes on.

Every entry of ``params.SCHEMA`` is a ROS parameter with a dotted name (``ccic.eta_1``),
defaults from ``config/params.yaml``, validated by ``params.coerce`` when set and applied
to the next detection without restart.

The class is put together by concern: ``node_inputs.NodeInputs`` (the executor's input callbacks, the
calibration), ``node_worker.NodeWorker`` (the worker thread: detection and publishing),
``node_params.NodeParameters`` (declaring, validating, applying parameters) and ``node_report.NodeReporting``
(status, /diagnostics, guarded callbacks); this module creates the state, the subscriptions and publishers.
"""
from __future__ import annotations

import collections
import os
import sys
import threading
import time
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..geometry.calibration import StereoCalibration
from ..geometry.camera import CameraModel
from ..params import NODE_NAME
from ..pipeline.results import DetectionResult
from . import heap
from .conversions import delete_markers
from .node_inputs import LEFT, RIGHT, Frame, NodeInputs
from .node_params import NodeParameters
from .node_report import NodeReporting, RateMeter
from .node_worker import NodeWorker
from .operator import Click, Operator
from .sync import make_synchronizer


class SuturePerceptionNode(NodeInputs, NodeWorker, NodeParameters, NodeReporting, Node):
    """See the module docstring. ``detector`` is injectable for tests of the plumbing."""

    def __init__(self, detector: Callable[..., DetectionResult] | None = None, **node_kwargs: Any):
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None  # destroy_node may run after a failed start
        super().__init__(NODE_NAME, **node_kwargs)
        if detector is None:
            from ..pipeline.detect import detect as detector
        self._detector = detector
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._params = self._declare_parameters()
        p = self._params.node
        heap.set_mmap_threshold(p.malloc_mmap_threshold)  # before the subscriptions' buffers
        self._init_state(p)
        self._init_statistics()

        self._load_urls()
        self._sync = make_synchronizer(2, p.sync_queue_size, p.sync_slop, self._on_pair)
        self._create_subscriptions(p)
        self._create_publishers(p)
        self.create_service(Trigger, "~/reset", self._on_reset_guarded)
        self._diag_timer = self.create_timer(p.diagnostics_period,
                                             self._guarded("diagnostics", self._publish_diagnostics))
        self._add_parameter_callbacks()
        self._worker = threading.Thread(target=self._work, name="suture_perception_worker", daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"ready: {len(self._params.flat())} parameters, synchroniser "
            f"{type(self._sync).__name__}, tracking={'on' if p.tracking else 'off'}")

    # ------------------------------------------------------------ set-up (in __init__'s order)
    def _init_state(self, p) -> None:
        """The frame, click, operator and calibration state (``p``: the node section of the parameters)."""
        # state shared between the executor thread and the worker (guarded by _lock)
        self._frames: collections.deque[Frame] = collections.deque(maxlen=p.work_queue_size)
        self._recent: collections.deque[Frame] = collections.deque(maxlen=p.pair_buffer_size)
        self._clicks: collections.deque[Click] = collections.deque(maxlen=16)
        self.operator = Operator(self._params)  # clicks, tracking, lost (guarded by _lock)
        self._busy = False  # the worker is running a detection
        self._wake = False  # a pair or a click arrived since the worker last looked
        # calibration: newest CameraInfo per side, the URL fallback, the cached rig
        self._info_models: list[CameraModel | None] = [None, None]
        self._info_keys: list[bytes | None] = [None, None]
        self._info_errors: list[str | None] = [None, None]  # why the newest CameraInfo was refused
        self._url_models: list[CameraModel | None] = [None, None]
        self._calib_models: tuple | None = None  # (left model, right model, translation unit) of self._calib
        self._unit_logged: str | None = None  # the last translation-unit log line
        self._calib: StereoCalibration | None = None
        self._to_optical: np.ndarray | None = None  # node.input_rectified: see rectified.RectifiedRig
        self._prepared_calib: StereoCalibration | None = None
        self._left_frame_id: str | None = None
        self._left_size: tuple[int, int] | None = None  # (width, height)

    def _init_statistics(self) -> None:
        """Counters, rates and stream health for /diagnostics."""
        # statistics for /diagnostics
        self._level, self._message, self._last_error = "ok", "waiting for clicks", ""
        self._counts = collections.Counter()
        self._latencies: collections.deque[float] = collections.deque(maxlen=200)
        self._detect_times: collections.deque[float] = collections.deque(maxlen=200)
        self._in_rate, self._out_rate = RateMeter(), RateMeter()
        self._last_length: float | None = None
        self._last_length_range = None  # length_range.LengthRange of the last published result
        self._last_diag_pub = 0.0
        self._last_log: tuple[str, float] = ("", 0.0)
        self._report_lock = threading.RLock()
        self._uncalibrated_seen = 0
        self._uncalibrated: tuple | None = None  # newest pair that had no calibration yet
        self._calib_error: tuple | None = None  # (models, error message) of the last rig that failed
        # stream health: monotonic arrival and stamp of each side's last valid image
        self._started = time.monotonic()
        self._last_image: list[float | None] = [None, None]
        self._last_stamp: list[int | None] = [None, None]
        self._stopped_side: int | None = None  # the side whose images stopped (a WARN), if any
        self._tracebacks: dict[tuple, int] = {}  # unexpected exceptions seen (logged once each)
        self._notes: list[tuple[str, str]] = []  # (level, message) noted by the worker under the lock

    def _create_subscriptions(self, p) -> None:
        """Images (``image_transport``), both camera infos, the clicks and the optional mouse-click topic."""
        qos_opts = QoSOverridingOptions.with_default_policies
        guard = self._guarded
        self._subscribe_images(p.image_transport, qos_opts)
        self.create_subscription(CameraInfo, "left/camera_info",
                                 guard("left/camera_info", lambda m: self._on_info(LEFT, m)),
                                 qos_profile_sensor_data, qos_overriding_options=qos_opts())
        self.create_subscription(CameraInfo, "right/camera_info",
                                 guard("right/camera_info", lambda m: self._on_info(RIGHT, m)),
                                 qos_profile_sensor_data, qos_overriding_options=qos_opts())
        reliable = QoSProfile(depth=10)
        self.create_subscription(PointStamped, "clicks", guard("clicks", self._on_click), reliable,
                                 qos_overriding_options=qos_opts())
        self._mouse_sub = None
        self._subscribe_mouse(p.mouse_click_topic)

    def _create_publishers(self, p) -> None:
        """The outputs (``output_durability``), the debug image, /diagnostics and the latched ``~/result``."""
        qos_opts = QoSOverridingOptions.with_default_policies
        reliable = QoSProfile(depth=10)
        durability = (DurabilityPolicy.TRANSIENT_LOCAL if p.output_durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)
        output = QoSProfile(depth=10, durability=durability)
        self._path_pub = self.create_publisher(PathMsg, "~/thread_path", output,
                                               qos_overriding_options=qos_opts())
        self._tip_pub = self.create_publisher(PoseStamped, "~/tip_pose", output,
                                              qos_overriding_options=qos_opts())
        self._grasp_pub = self.create_publisher(PoseStamped, "~/grasp_pose", output,
                                                qos_overriding_options=qos_opts())
        self._marker_pub = self.create_publisher(MarkerArray, "~/markers", output,
                                                 qos_overriding_options=qos_opts())
        self._debug_pub = self.create_publisher(Image, "~/debug_image", reliable,
                                                qos_overriding_options=qos_opts())
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._result_pub = self.create_publisher(String, "~/result", latched)

    def _add_parameter_callbacks(self) -> None:
        """Pre-set (report), on-set (validate) and post-set (apply) parameter callbacks."""
        guard = self._guarded
        self.add_pre_set_parameters_callback(guard("parameters", self._report_parameters, lambda a: a[0]))
        refused = SetParametersResult(successful=False, reason="internal error while validating (see /diagnostics)")
        self.add_on_set_parameters_callback(guard("parameters", self._validate_parameters, lambda a: refused))
        self.add_post_set_parameters_callback(guard("parameters", self._apply_parameters))

    def _on_reset(self, request, response):
        with self._lock:
            self.operator.reset()
            self._clicks.clear()
            self._recent.clear()
            self._frames.clear()
        self._sync.clear()  # images waiting for a partner, whatever their stamps
        self._report("ok", "reset: waiting for clicks", log=True)
        header = Header(frame_id=self._left_frame_id or "")
        self._marker_pub.publish(delete_markers(header))
        response.success, response.message = True, "reset: clicks, tracking and image queues cleared"
        return response

    def _on_reset_guarded(self, request, response):
        try:
            return self._on_reset(request, response)
        except Exception as exc:  # noqa: BLE001 - the service answers, the executor lives
            self._internal_error("~/reset", exc)
            response.success, response.message = False, f"internal error: {exc!r}"
            return response

    # ------------------------------------------------------------ shutdown
    def destroy_node(self):
        self._stop.set()
        if self._worker is not None:
            with self._cond:
                self._cond.notify_all()
            self._worker.join(timeout=5.0)
        return super().destroy_node()


def spin_guarded(executor, node: SuturePerceptionNode) -> None:
    """``executor.spin()`` that goes on after an exception the executor raises outside the node's
    (guarded) callbacks: rclpy failing to convert a taken message to Python ("Unable to convert
    call argument '0' to Python object", seen in the fuzz run) ended the process. The message is
    consumed; the exception is an ``_internal_error`` (logged once, ERROR on /diagnostics). An
    exception raised while the context is being shut down (SIGINT arriving during a wait: the wait
    set's handles go away under it) ends the spin like a shutdown, not the process with a traceback."""
    while executor.context.ok():
        try:
            executor.spin_once(timeout_sec=1.0)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # noqa: BLE001 - the node outlives a message it cannot take
            if not executor.context.ok():
                return  # shutting down
            node._internal_error("executor", exc)


def main(args: list[str] | None = None) -> int:
    """``suture_perception_node`` entry point (``ros2 run suture_perception suture_perception_node``).

    Exit code 0 after SIGINT/SIGTERM, 2 when the node cannot start (bad parameter override,
    unreadable parameter file): one line on stderr. The DDS settings are the user's, as given in
    the environment (``ROS_DOMAIN_ID``, default 0; ``RMW_IMPLEMENTATION``, discovery range, static
    peers, discovery server, vendor profiles): nothing here changes them. Tests, the demo and the
    benchmarks start the node with ``ros_env.local_dds_env()`` to keep their traffic on this host.
    """
    if os.environ.get("ROS_DOMAIN_ID", "").strip() and not os.environ["ROS_DOMAIN_ID"].strip().isdigit():
        print(f"{NODE_NAME}: error: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']!r} is not an integer",
              file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args)
    except Exception as exc:  # noqa: BLE001 - an unloadable RMW, a bad --ros-args, ...
        print(f"{NODE_NAME}: error: {str(exc).splitlines()[0] if str(exc) else repr(exc)}", file=sys.stderr)
        return 2
    try:
        node = SuturePerceptionNode()
    except Exception as exc:  # noqa: BLE001 - InputError, rclpy's parameter exceptions, ...
        print(f"{NODE_NAME}: error: {str(exc).splitlines()[0] if str(exc) else repr(exc)}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        spin_guarded(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
