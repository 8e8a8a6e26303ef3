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

"""The node's reporting: status lines for /diagnostics and the log, guarded callbacks, unexpected exceptions.

``NodeReporting`` is a mixin of ``node.SuturePerceptionNode``: it uses the statistics the node's
``_init_statistics`` sets up (counters, rates, the last status) and the calibration state of ``_init_state``.
"""
from __future__ import annotations

import collections
import time
import traceback
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .node_inputs import LEFT, RIGHT, SIDES

_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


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


class NodeReporting:
    """Status, /diagnostics and the guard of every executor callback (mixin of the node)."""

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
            # the length may be this much longer: its depth is unmeasured over depth_unmeasured_m of the thread
            "thread_length_uncertainty_m": "" if (r := self._last_length_range) is None else f"{r.uncertainty_m:.5f}",
            "depth_unmeasured_m": "" if r is None else f"{r.unmeasured_m:.5f}",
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
