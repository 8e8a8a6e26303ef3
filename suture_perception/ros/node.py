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
"""
from __future__ import annotations

import collections
import json
import math
import os
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable
from urllib.parse import unquote, urlparse

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..stereo import rig_geometry
from ..geometry.camera import CameraModel
from ..geometry.calibration import StereoCalibration
from ..geometry.calibration_files import describe_translation_unit
from ..pipeline.results import DetectionResult
from ..errors import InputError, NotFoundError
from ..tools.overlay import stereo_overlay
from .operator import Click, Job, Operator, State, detect_job
from ..params import NODE_NAME, Params, SCHEMA, Spec, coerce, load_params
from ..geometry.rectified import rectified_calibration
from .conversions import (camera_info_to_model, compressed_to_numpy, delete_markers, image_to_numpy, ns_to_stamp,
                          numpy_to_image, path_msg, pose_stamped, stamp_to_ns, thread_markers)
from . import heap
from .sync import make_synchronizer
from ..stereo.verify import LowConfidenceError, status_document

LEFT, RIGHT = 0, 1
SIDES = ("left", "right")


# ---------------------------------------------------------------------------- plain data
@dataclass
class Frame:
    """One synchronised stereo pair, decoded, with the calibration valid for it."""

    stamp_ns: int
    frame_id: str
    left: np.ndarray
    right: np.ndarray
    calib: StereoCalibration
    arrival: float  # time.monotonic() when the pair became complete
    to_optical: np.ndarray | None = None  # rectified input: rotation of the 3D results to the optical frame


def check_frame_id(frame_id: str, what: str) -> str:
    """``frame_id`` if it names a frame; InputError for an empty one or one with whitespace or
    control characters (outputs carry the left image's frame_id)."""
    if not frame_id or any(c.isspace() or not c.isprintable() for c in frame_id):
        raise InputError(f"{what} frame_id {frame_id!r} is not a frame name (empty, whitespace or "
                         "control characters)")
    return frame_id


def load_camera_url(url: str) -> CameraModel:
    """``file:///path/left.yaml`` (or a plain path) -> ``CameraModel``; InputError otherwise."""
    parsed = urlparse(url)
    if parsed.scheme not in ("", "file"):
        raise InputError(f"camera_info_url {url!r}: only file:// URLs are supported")
    path = Path(unquote(parsed.path if parsed.scheme else url)).expanduser()
    return CameraModel.from_yaml(path)


class RateMeter:
    """Events per second over a sliding window."""

    def __init__(self, window_s: float = 5.0):
        self.window = window_s
        self.times: collections.deque[float] = collections.deque(maxlen=2000)

    def tick(self, now: float) -> None:
        self.times.append(now)

    def rate(self, now: float) -> float:
        while self.times and now - self.times[0] > self.window:
            self.times.popleft()
        if len(self.times) < 2:
            return 0.0
        span = max(now - self.times[0], 1e-6)
        return (len(self.times) - 1) / span if span < self.window else len(self.times) / self.window


# ---------------------------------------------------------------------------- parameters
#: parameters that shape subscriptions and publishers: set at start-up only (read-only afterwards)
STARTUP_ONLY = frozenset({"node.image_transport", "node.output_durability"})


def parameter_descriptor(key: str, spec: Spec):
    """ROS ParameterDescriptor of one ``SCHEMA`` entry (description, range, choices)."""
    text = spec.description
    if spec.choices:
        text += f" One of: {', '.join(spec.choices)}."
    desc = ParameterDescriptor(name=key, description=text, read_only=key in STARTUP_ONLY)
    if spec.lo is not None and spec.hi is not None:
        if spec.type is int:
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
        elif spec.type is float:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(spec.hi), step=0.0)]
    return desc


def _same_rig(a: tuple | None, b: tuple) -> bool:
    """Two (left model, right model, translation unit) keys name the same rig: the same model objects."""
    return a is not None and a[0] is b[0] and a[1] is b[1] and a[2] == b[2]


# ---------------------------------------------------------------------------- the node
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


class SuturePerceptionNode(Node):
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

    # ------------------------------------------------------------ parameters
    def _declare_parameters(self) -> Params:
        defaults = load_params().flat()
        for key, value in defaults.items():
            sec, _, name = key.partition(".")
            self.declare_parameter(key, value, parameter_descriptor(key, SCHEMA[sec][name]))
        current = {key: self.get_parameter(key).value for key in defaults}
        try:
            return Params({k: coerce(k, v) for k, v in current.items()})
        except InputError as exc:
            raise InputError(f"invalid parameter override: {exc}") from None

    @staticmethod
    def _parameter_problems(parameters) -> list[str]:
        """``params.coerce`` messages for the invalid ones among ``parameters`` (ours only)."""
        reasons = []
        for param in parameters:
            sec, _, name = param.name.partition(".")
            if name and name in SCHEMA.get(sec, {}):
                try:
                    coerce(param.name, param.value)
                except InputError as exc:
                    reasons.append(str(exc))
        return reasons

    def _report_parameters(self, parameters):
        """Pre-set hook: log and report bad values, including those rclpy's descriptor range
        check rejects before the on-set callback runs; the list is passed on unchanged."""
        reasons = self._parameter_problems(parameters)
        if reasons:
            self._report("error", f"parameter rejected: {'; '.join(reasons)}", log=True)
        return parameters

    def _validate_parameters(self, parameters) -> SetParametersResult:
        reasons = self._parameter_problems(parameters)
        if reasons:
            return SetParametersResult(successful=False, reason="; ".join(reasons))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        changes = {}
        for param in parameters:
            sec, _, name = param.name.partition(".")
            if name and name in SCHEMA.get(sec, {}):
                changes[f"{sec}__{name}"] = coerce(param.name, param.value)
        if not changes:
            return
        self._params = params = self._params.replace(**changes)
        p = params.node
        self._sync.slop = p.sync_slop
        self._sync.queue_size = p.sync_queue_size
        with self._lock:
            self.operator.configure(params)
            if self._frames.maxlen != p.work_queue_size:
                self._frames = collections.deque(self._frames, maxlen=p.work_queue_size)
            if self._recent.maxlen != p.pair_buffer_size:
                self._recent = collections.deque(self._recent, maxlen=p.pair_buffer_size)
        if {"node__left_camera_info_url", "node__right_camera_info_url"} & changes.keys():
            self._load_urls()
        if "node__input_rectified" in changes:
            self._calib_models = None  # the rig is rebuilt for the next pair
        if "node__mouse_click_topic" in changes:
            self._subscribe_mouse(p.mouse_click_topic)
        if "node__diagnostics_period" in changes:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(p.diagnostics_period,
                                                 self._guarded("diagnostics", self._publish_diagnostics))
        self.get_logger().info(f"parameters applied: {', '.join(k.replace('__', '.') for k in changes)}")

    def _load_urls(self) -> None:
        p = self._params.node
        for side, url in enumerate((p.left_camera_info_url, p.right_camera_info_url)):
            self._url_models[side] = None
            if not url:
                continue
            try:
                self._url_models[side] = load_camera_url(url)
            except InputError as exc:
                self._report("error", f"{SIDES[side]}_camera_info_url: {exc}", log=True)

    def _subscribe_mouse(self, topic: str) -> None:
        if self._mouse_sub is not None:
            self.destroy_subscription(self._mouse_sub)
            self._mouse_sub = None
        if topic:
            self._mouse_sub = self.create_subscription(
                Point, topic, self._guarded(topic, self._on_mouse_click), QoSProfile(depth=10))

    # ------------------------------------------------------------ reporting
    def _report(self, level: str, message: str, log: bool = False) -> None:
        """Record a status for /diagnostics (published at once, at most 10 times a second) and
        optionally log it (identical consecutive lines at most once a second)."""
        with self._report_lock:
            self._record(level, message, log)

    def _record(self, level: str, message: str, log: bool) -> None:
        now = time.monotonic()
        self._level, self._message = level, message
        if level != "ok":
            self._last_error = message
            self._counts[f"{level}s"] += 1
        if log:
            last_text, last_time = self._last_log
            if message != last_text or now - last_time > 1.0:
                self._last_log = (message, now)
                logger = self.get_logger()  # one call site per severity (rclpy requires it)
                if level == "error":
                    logger.error(message)
                elif level == "warn":
                    logger.warning(message)
                else:
                    logger.info(message)
        if now - self._last_diag_pub > 0.1:
            self._publish_diagnostics_locked()

    def _guarded(self, where: str, callback: Callable, fallback: Callable[[tuple], Any] | None = None) -> Callable:
        """``callback`` for the executor: an unexpected exception is ``_internal_error`` and the
        callback returns ``fallback(args)`` (None without one) instead of killing the executor."""
        def run(*args):
            try:
                return callback(*args)
            except Exception as exc:  # noqa: BLE001 - a callback must never take the executor down
                self._internal_error(where, exc)
                return fallback(args) if fallback is not None else None
        return run

    def _internal_error(self, where: str, exc: Exception, report: bool = True) -> None:
        """An unexpected exception: its traceback logged the first time (per place, type and message),
        ERROR on /diagnostics every time (``report``); the node goes on."""
        key = (where, type(exc).__name__, str(exc)[:200])
        with self._report_lock:
            seen = self._tracebacks.get(key, 0)
            if seen == 0 and len(self._tracebacks) < 1000:  # a bounded record of what was logged
                self.get_logger().error(f"internal error in {where}: {exc!r} (logged once; the node goes on)\n"
                                        f"{traceback.format_exc()}")
            if seen or len(self._tracebacks) < 1000:
                self._tracebacks[key] = seen + 1
            self._counts["internal_errors"] += 1
            if not report:
                return
            try:
                self._record("error", f"internal error in {where}: {exc!r}", log=False)
            except Exception:  # noqa: BLE001 - publishing the status failed too: the log line stands
                pass

    def _bad_input(self, source: str, exc: Exception) -> None:
        with self._report_lock:
            self._counts["rejected_messages"] += 1
            self._record("error", f"{source}: {exc}", log=True)

    def _publish_diagnostics(self) -> None:
        with self._report_lock:
            self._publish_diagnostics_locked()

    def _publish_diagnostics_locked(self) -> None:
        now = time.monotonic()
        self._last_diag_pub = now
        self._check_calibration_sources()
        lat = np.asarray(self._latencies, dtype=float)
        with self._lock:
            state, work, buffered, busy = self.operator.state.value, len(self._frames), len(self._recent), self._busy
        level, message = self._level, self._message
        stopped = self._stopped_stream(now)
        if stopped:  # a warning while it lasts, over whatever was reported last
            level, message = ("warn" if level == "ok" else level), f"{stopped}; {message}"
        ages = [now - (t if t is not None else self._started) for t in self._last_image]
        values = {
            "state": state,
            "worker": "busy" if busy else "idle",  # idle with work_queue 0: every pair taken in is done
            "last_error": self._last_error,
            "latency_ms_last": f"{lat[-1] * 1e3:.1f}" if lat.size else "",
            "latency_ms_median": f"{np.median(lat) * 1e3:.1f}" if lat.size else "",
            "detect_ms_median": f"{np.median(self._detect_times) * 1e3:.1f}" if lat.size else "",
            "input_pair_rate_hz": f"{self._in_rate.rate(now):.2f}",
            "output_rate_hz": f"{self._out_rate.rate(now):.2f}",
            "work_queue": str(work),
            "pair_buffer": str(buffered),
            "sync_queues": ",".join(map(str, self._sync.queue_lengths())),
            "thread_length_m": f"{self._last_length:.5f}" if self._last_length is not None else "",
            "left_image_age_s": f"{ages[LEFT]:.2f}",
            "right_image_age_s": f"{ages[RIGHT]:.2f}",
        }
        for key in ("images_left", "images_right", "pairs", "frames_dropped", "frames_superseded", "detections",
                    "failures", "rejected_messages", "errors", "warns", "debug_images", "clicks_expired",
                    "internal_errors"):
            values[key] = str(self._counts[key])
        status = DiagnosticStatus(level=_LEVELS[level], name=f"{self.get_name()}: pipeline",
                                  message=message, hardware_id=self.get_fully_qualified_name(),
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _stopped_stream(self, now: float) -> str | None:
        """The text "right images stopped 3.0 s ago" while one camera's images (valid ones) have not come for
        ``node.stream_timeout`` and the other's still arrive (both quiet is a stream at rest); the
        start and the end of it are logged once (caller holds the report lock)."""
        timeout = self._params.node.stream_timeout
        ages = [now - (t if t is not None else self._started) for t in self._last_image]
        quiet = [a > timeout for a in ages]
        side = (LEFT if quiet[LEFT] else RIGHT) if quiet[LEFT] != quiet[RIGHT] else None
        text = None
        if side is not None:
            never = self._last_image[side] is None
            text = (f"no {SIDES[side]} images for {ages[side]:.1f} s" if never
                    else f"{SIDES[side]} images stopped {ages[side]:.1f} s ago")
            text += f" ({SIDES[1 - side]} images arrive): no stereo pairs"
        if side != self._stopped_side:
            if side is not None:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(f"{SIDES[self._stopped_side]} images flow again")
            self._stopped_side = side
        return text

    def _check_calibration_sources(self) -> None:
        """Pairs dropped for want of calibration since the last check: report it (and log)."""
        dropped = self._counts["pairs_without_calibration"]
        if dropped == self._uncalibrated_seen:
            return
        self._uncalibrated_seen = dropped
        for side in (LEFT, RIGHT):
            if self._info_models[side] is None and self._url_models[side] is None:
                refused = self._info_errors[side]
                why = (f"its newest CameraInfo was refused: {refused}" if refused else
                       f"nothing received on {SIDES[side]}/camera_info")
                self._record("error", f"no calibration for the {SIDES[side]} camera: {why} and "
                                      f"{SIDES[side]}_camera_info_url is empty ({dropped} pairs dropped)", log=True)
                return

    # ------------------------------------------------------------ input callbacks
    def _on_info(self, side: int, msg) -> None:
        key = b"".join([str((msg.width, msg.height, msg.distortion_model)).encode(),
                        np.asarray(msg.d, float).tobytes(), np.asarray(msg.k, float).tobytes(),
                        np.asarray(msg.r, float).tobytes(), np.asarray(msg.p, float).tobytes()])
        if key == self._info_keys[side]:
            return
        try:
            model = camera_info_to_model(msg)
        except InputError as exc:
            self._info_keys[side], self._info_models[side], self._info_errors[side] = None, None, str(exc)
            self._bad_input(f"{SIDES[side]}/camera_info", exc)
            return
        self._info_keys[side], self._info_models[side], self._info_errors[side] = key, model, None
        pending, self._uncalibrated = self._uncalibrated, None
        if pending is not None:  # the pair that arrived just before its CameraInfo
            self._on_pair(*pending)

    def _subscribe_images(self, transport: str, qos_opts) -> None:
        """``left|right/image_raw`` (raw), or their ``/compressed`` topics as image_transport names
        them: the resolved (remapped) image topic plus ``/compressed``."""
        for side in (LEFT, RIGHT):
            topic = f"{SIDES[side]}/image_raw"
            if transport == "compressed":
                on_image = self._guarded(topic, lambda m, s=side: self._on_image(s, m, compressed_to_numpy))
                self.create_subscription(CompressedImage, self.resolve_topic_name(topic) + "/compressed", on_image,
                                         qos_profile_sensor_data, qos_overriding_options=qos_opts())
            else:
                on_image = self._guarded(topic, lambda m, s=side: self._on_image(s, m))
                self.create_subscription(Image, topic, on_image, qos_profile_sensor_data,
                                         qos_overriding_options=qos_opts())

    def _on_image(self, side: int, msg, decode: Callable[[Any], np.ndarray] = image_to_numpy) -> None:
        arrival = time.monotonic()
        self._counts[f"images_{SIDES[side]}"] += 1
        stamp = stamp_to_ns(msg.header.stamp)
        try:
            frame_id = check_frame_id(msg.header.frame_id, f"{SIDES[side]} image")
            self._check_stamp(stamp)
            img = decode(msg)
        except InputError as exc:
            self._bad_input(f"{SIDES[side]}/image_raw", exc)
            return
        if side == LEFT:
            self._left_frame_id = frame_id
            self._left_size = (img.shape[1], img.shape[0])
        self._last_image[side], self._last_stamp[side] = arrival, stamp
        self._sync.add(side, stamp, (stamp, frame_id, img, arrival))

    def _check_stamp(self, stamp_ns: int) -> None:
        """InputError for a stamp more than ``node.max_future_stamp`` ahead of the node's clock (not
        checked while a simulated clock reads 0): it would sit in the synchroniser for nothing."""
        now = self.get_clock().now().nanoseconds
        ahead = (stamp_ns - now) / 1e9
        limit = self._params.node.max_future_stamp
        if now > 0 and ahead > limit:
            raise InputError(f"stamp {stamp_ns / 1e9:.3f} s is {ahead:.3g} s ahead of the clock "
                             f"(node.max_future_stamp {limit:g} s); refused")

    def _calibration(self) -> StereoCalibration | None:
        """The rig for the next pair; None while a camera has no calibration yet. A rig that fails
        raises an InputError naming its sources, once built per pair of models (bounded work)."""
        models = [self._info_models[s] or self._url_models[s] for s in (LEFT, RIGHT)]
        if models[0] is None or models[1] is None:
            return None
        unit = self._params.calibration.translation_unit
        cached = self._calib_models
        key = (models[0], models[1], unit)
        if not _same_rig(cached, key):
            failed = self._calib_error
            if failed is not None and _same_rig(failed[0], key):
                raise InputError(failed[1])  # a new one: a stored exception re-raised keeps every pair's frames
            try:
                self._build_rig(models, unit)
            except InputError as exc:
                sources = " + ".join(f"{SIDES[s]}/camera_info" if self._info_models[s] is not None
                                     else f"{SIDES[s]}_camera_info_url" for s in (LEFT, RIGHT))
                self._calib_error = (key, f"calibration from {sources}: {exc}")
                raise InputError(self._calib_error[1]) from None
            self._calib_models = key
        return self._calib

    def _build_rig(self, models: list, unit: str) -> None:
        """``_calib`` (and ``_to_optical`` for rectified input) from the two camera models; logs the
        translation unit once, and again only when the choice changes."""
        if self._params.node.input_rectified:
            rig = rectified_calibration(models[0], models[1], translation_unit=unit)
            self._calib, self._to_optical = rig.calib, rig.to_optical
        else:
            self._calib = StereoCalibration.from_models(models[0], models[1], translation_unit=unit)
            self._to_optical = None
        line = describe_translation_unit(self._calib)
        if line != self._unit_logged:
            self._unit_logged = line
            self.get_logger().info(line)

    def _on_pair(self, left, right) -> None:
        (stamp_ns, frame_id, left_img, t_left), (_, _, right_img, t_right) = left, right
        try:
            calib = self._calibration()
            if calib is None:  # kept until a CameraInfo arrives; reported if it persists
                self._counts["pairs_without_calibration"] += 1
                self._uncalibrated = (left, right)
                return
            if left_img.shape[:2] != right_img.shape[:2]:
                raise InputError(f"left and right images differ in size: {left_img.shape[1]}x"
                                 f"{left_img.shape[0]} vs {right_img.shape[1]}x{right_img.shape[0]}")
            if (left_img.shape[1], left_img.shape[0]) != calib.left.size:
                raise InputError(f"image size {left_img.shape[1]}x{left_img.shape[0]} does not match "
                                 f"camera_info {calib.left.size[0]}x{calib.left.size[1]}")
        except InputError as exc:
            self._bad_input("stereo pair", exc)
            return
        frame = Frame(stamp_ns, frame_id, left_img, right_img, calib, max(t_left, t_right), self._to_optical)
        now = time.monotonic()
        self._in_rate.tick(now)
        self._counts["pairs"] += 1
        with self._cond:
            if self._recent and frame.stamp_ns < self._recent[-1].stamp_ns - 1_000_000_000:
                # time went back by > 1 s (a bag restarted or looped): forget the old pairs
                self.get_logger().info("image stamps jumped back; clearing buffered pairs and tracking")
                self._recent.clear()
                self._frames.clear()
                self.operator.forget_track()
            self._recent.append(frame)
            if self.operator.wants_frames:
                if len(self._frames) == self._frames.maxlen:
                    self._counts["frames_dropped"] += 1  # drop-oldest: the worker is behind
                self._frames.append(frame)
            self._wake = True
            self._cond.notify()

    def _validate_click(self, u: float, v: float, frame_id: str) -> None:
        if not (math.isfinite(u) and math.isfinite(v)):
            raise InputError(f"click ({u}, {v}) is not finite")
        if frame_id and self._left_frame_id is not None and frame_id != self._left_frame_id:
            raise InputError(f"click frame_id {frame_id!r} is not the left image frame "
                             f"{self._left_frame_id!r}")
        if self._left_size is not None:
            w, h = self._left_size
            if not (0 <= u <= w - 1 and 0 <= v <= h - 1):
                raise InputError(f"click ({u:.1f}, {v:.1f}) is outside the {w}x{h} left image")

    def _on_click(self, msg) -> None:
        u, v = float(msg.point.x), float(msg.point.y)
        stamp = stamp_to_ns(msg.header.stamp) or None
        try:
            self._validate_click(u, v, msg.header.frame_id)
            if stamp is not None:
                self._check_stamp(stamp)
        except InputError as exc:
            self._bad_input("clicks", exc)
            return
        self._enqueue_click(Click(u, v, stamp, time.monotonic()))

    def _on_mouse_click(self, msg) -> None:
        u, v = float(msg.x), float(msg.y)
        try:
            self._validate_click(u, v, "")
        except InputError as exc:
            self._bad_input(self._params.node.mouse_click_topic, exc)
            return
        self._enqueue_click(Click(u, v, None, time.monotonic()))

    def _enqueue_click(self, click: Click) -> None:
        with self._cond:
            self._clicks.append(click)
            self._wake = True
            self._cond.notify()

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

    # ------------------------------------------------------------ worker
    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                job = self._next_job()
                self._flush_notes()
                if job is not None:
                    try:
                        self._process(job)
                    finally:
                        self._busy = False
                else:
                    self._prepare_calibration()
            except Exception as exc:  # noqa: BLE001 - the worker must survive anything
                self._internal_error("worker", exc)

    def _prepare_calibration(self) -> None:
        """While idle, build the stereo geometry of a new calibration (virtual points, epipolar
        tables: ``rig_geometry.stereo_geometry`` caches it per calibration) so the first detection after
        a click does not pay for it. Only the calibration of a pair that was accepted (its images
        of its size): a CameraInfo whose pairs all fail costs nothing here."""
        with self._lock:
            calib = self._recent[-1].calib if self._recent else None
        if calib is not None and calib is not self._prepared_calib:
            self._prepared_calib = calib  # once per calibration, also if it fails
            try:
                rig_geometry.stereo_geometry(calib, self._params.ipdic)
            except (InputError, NotFoundError) as exc:  # the detection will report it
                self.get_logger().warning(f"stereo geometry of the new calibration: {exc}")

    def _log_notes(self, notes) -> None:
        """The operator's notes: a line to /diagnostics later (``_flush_notes``, outside the lock) or a log line."""
        for note in notes:
            if note.report:
                self._notes.append((note.level, note.text))
            elif note.level == "warn":
                self.get_logger().warning(note.text)
            else:
                self.get_logger().info(note.text)

    def _flush_notes(self) -> None:
        """Report what ``_next_job`` noted under the lock (reporting takes the lock itself)."""
        while self._notes:
            self._report(*self._notes.pop(0), log=True)

    def _next_job(self) -> Job | None:
        """Wait for work: the operator's next detection, or None."""
        with self._cond:
            # woken by a new pair or click; the timeout serves the click timeouts and waits
            self._cond.wait_for(lambda: self._stop.is_set() or self._wake, timeout=0.2)
            self._wake = False
            if self._stop.is_set():
                return None
            now, op = time.monotonic(), self.operator
            while self._clicks:
                self._log_notes(op.add_click(self._clicks.popleft()))
            self._log_notes(op.expire_tip(now, self._last_stamp[LEFT]))
            op.update_idle_state()
            if op.target is not None:
                job, notes = op.target_job(now, self._recent, self._last_stamp[LEFT])
                self._log_notes(notes)
                if job is None and op.target is None:
                    self._counts["clicks_expired"] += 1
                self._busy = job is not None
                return job
            if op.track is not None and self._frames:
                frame = max(self._frames, key=lambda f: f.stamp_ns)
                self._counts["frames_superseded"] += len(self._frames) - 1  # only the newest counts
                self._frames.clear()
                job = op.track_job(frame)
                self._busy = job is not None
                return job
            self._frames.clear()
            return None

    def _process(self, job: Job) -> None:
        frame, params = job.frame, self._params
        try:
            result = detect_job(self.operator, job, self._detector, params, frame.to_optical, self._lock)
        except (InputError, NotFoundError) as exc:
            self._failed(job, exc)
            return
        except Exception as exc:  # noqa: BLE001 - a detector bug fails this frame, not the node
            self._internal_error("detector", exc, report=False)  # _failed reports it
            self._failed(job, exc)
            return
        with self._lock:
            if not self.operator.succeeded(job, result):
                return  # reset or a new click pair while detecting: result is stale
        self._publish_result(frame, result, np.asarray(job.tip, float), np.asarray(job.grasp, float))

    def _failed(self, job: Job, exc: Exception) -> None:
        frame = job.frame
        if isinstance(exc, NotFoundError):
            kind, level = "not found", "warn"
        else:
            kind, level = ("bad input" if isinstance(exc, InputError) else "internal error"), "error"
        self._counts["failures"] += 1
        with self._lock:
            message = self.operator.failed(job, frame.stamp_ns, kind, exc)
            lost = self.operator.state is State.LOST
        if message is None:
            return
        self._report(level, message, log=True)
        if lost:
            self._marker_pub.publish(delete_markers(self._header(frame)))
        result = exc.result if isinstance(exc, LowConfidenceError) else None
        if result is not None and self._debug_pub.get_subscription_count() > 0:  # the evidence, for inspection
            self._publish_debug(frame, result, self._header(frame), None, None)
        self._publish_status(frame, result, str(exc))

    def _publish_status(self, frame: Frame, result: DetectionResult | None, error: str | None) -> None:
        doc = status_document(frame.stamp_ns, frame.frame_id, result, error)
        self._result_pub.publish(String(data=json.dumps(doc)))

    def _header(self, frame: Frame) -> Header:
        return Header(frame_id=frame.frame_id, stamp=ns_to_stamp(frame.stamp_ns))

    def _publish_result(self, frame: Frame, result: DetectionResult, tip_click: np.ndarray,
                        grasp_click: np.ndarray) -> None:
        header = self._header(frame)
        self._path_pub.publish(path_msg(result.points, result.reconstruction.path_orientations, header))
        self._tip_pub.publish(pose_stamped(result.tip_pose, header))
        self._grasp_pub.publish(pose_stamped(result.grasp_pose, header))
        self._marker_pub.publish(thread_markers(result.points, result.tip_pose.position,
                                                result.grasp_pose.position, result.length, header))
        now = time.monotonic()
        self._latencies.append(now - frame.arrival)
        self._detect_times.append(float(result.timing.get("total_s", float("nan"))))
        self._out_rate.tick(now)
        self._counts["detections"] += 1
        self._last_length = float(result.length)
        if self._debug_pub.get_subscription_count() > 0:  # the overlay costs: only on demand
            self._publish_debug(frame, result, header, tip_click, grasp_click)
        self._publish_status(frame, result, None)
        self._report("ok", f"{self.operator.state.value}: thread {result.length * 1e3:.1f} mm, "
                           f"latency {self._latencies[-1] * 1e3:.0f} ms")

    def _publish_debug(self, frame: Frame, result: DetectionResult, header: Header,
                       tip_click: np.ndarray, grasp_click: np.ndarray) -> None:
        image = stereo_overlay(frame.left, frame.right, result, tip_click, grasp_click)
        self._debug_pub.publish(numpy_to_image(image, header.frame_id, header.stamp))
        self._counts["debug_images"] += 1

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
