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

"""The node's inputs: images, camera infos and clicks, checked, paired and queued for the worker.

``NodeInputs`` is a mixin of ``node.SuturePerceptionNode``: its callbacks run on the executor and never
detect; they fill the node's frame and click queues (``_init_state``) and wake the worker.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable
from urllib.parse import unquote, urlparse

import numpy as np
from geometry_msgs.msg import Point
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image

from ..errors import InputError
from ..geometry.calibration import StereoCalibration
from ..geometry.calibration_files import describe_translation_unit
from ..geometry.camera import CameraModel
from ..geometry.rectified import rectified_calibration
from .conversions import camera_info_to_model, compressed_to_numpy, image_to_numpy, stamp_to_ns
from .operator import Click

LEFT, RIGHT = 0, 1
SIDES = ("left", "right")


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


def _same_rig(a: tuple | None, b: tuple) -> bool:
    """Two (left model, right model, translation unit) keys name the same rig: the same model objects."""
    return a is not None and a[0] is b[0] and a[1] is b[1] and a[2] == b[2]


class NodeInputs:
    """Executor callbacks of the images, camera infos and clicks (mixin of the node)."""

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

    def _subscribe_mouse(self, topic: str) -> None:
        if self._mouse_sub is not None:
            self.destroy_subscription(self._mouse_sub)
            self._mouse_sub = None
        if topic:
            self._mouse_sub = self.create_subscription(
                Point, topic, self._guarded(topic, self._on_mouse_click), QoSProfile(depth=10))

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
