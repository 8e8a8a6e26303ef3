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

"""The node's worker thread: takes the operator's next job, runs the detection and publishes its outputs.

``NodeWorker`` is a mixin of ``node.SuturePerceptionNode``; ``_work`` is the body of its worker thread,
waiting on the node's condition for a pair or a click.
"""
from __future__ import annotations

import json
import time

import numpy as np
from std_msgs.msg import Header, String

from ..errors import InputError, NotFoundError
from ..pipeline.results import DetectionResult
from ..stereo import rig_geometry
from ..stereo.verify import LowConfidenceError, status_document
from ..tools.overlay import stereo_overlay
from .conversions import delete_markers, ns_to_stamp, numpy_to_image, path_msg, pose_stamped, thread_markers
from .node_inputs import LEFT, Frame
from .operator import Job, State
from .operator_job import detect_job


class NodeWorker:
    """The detection loop and the publishing of its results (mixin of the node)."""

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
        self._last_length_range = result.length_range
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
