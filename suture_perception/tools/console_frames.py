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

"""The operator console's frames (pure, no rclpy, no HTTP): ``FrameStore`` keeps the newest camera
frame only (drop-oldest); a page waits for a frame newer than the one it shows, so a slow page skips
frames instead of queueing them. JPEGs are encoded on demand (``encode_jpeg``), once per frame,
layout and scale factor (``stream_factor``), shared by every page.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from enum import Enum

import cv2
import numpy as np

from ..errors import InputError


class Layout(Enum):
    """What the live view shows: the left image, or left and right side by side."""

    LEFT = "left"
    PAIR = "pair"


@dataclass(frozen=True)
class FrameMeta:
    """What a page must send back with a click: which frame it showed."""

    seq: int
    stamp_ns: int
    frame_id: str
    width: int   # of the left image, full resolution
    height: int


@dataclass
class StoredFrame:
    meta: FrameMeta
    left: np.ndarray
    right: np.ndarray | None
    received: float  # time.monotonic()
    jpegs: dict = field(default_factory=dict)  # (layout, width) -> bytes
    lock: threading.Lock = field(default_factory=threading.Lock)


class FrameStore:
    """Newest frame only; ``wait_newer`` blocks until a frame newer than ``after`` arrives."""

    def __init__(self):
        self._cond = threading.Condition()
        self._frame: StoredFrame | None = None
        self._right: tuple[int, np.ndarray] | None = None  # newest right image and its stamp
        self._seq = 0

    def put(self, left: np.ndarray, right: np.ndarray | None, stamp_ns: int, frame_id: str,
            now: float) -> FrameMeta:
        """Store a new frame (replacing the previous one); without ``right`` it gets the newest
        right image given to ``set_right`` (its partner if that came first, else the one before)."""
        with self._cond:
            self._seq += 1
            meta = FrameMeta(self._seq, int(stamp_ns), str(frame_id), int(left.shape[1]), int(left.shape[0]))
            if right is None and self._right is not None:
                right = self._right[1]
            self._frame = StoredFrame(meta, left, right, now)
            self._cond.notify_all()
            return meta

    def set_right(self, stamp_ns: int, right: np.ndarray) -> None:
        """A right image; it joins the newest frame at once when their stamps are equal."""
        with self._cond:
            self._right = (int(stamp_ns), right)
            frame = self._frame
        if frame is not None and frame.meta.stamp_ns == int(stamp_ns):
            with frame.lock:
                frame.right = right
                frame.jpegs = {k: v for k, v in frame.jpegs.items() if k[0] is not Layout.PAIR}

    def newest(self) -> StoredFrame | None:
        with self._cond:
            return self._frame

    def wait_newer(self, after: int, timeout: float) -> StoredFrame | None:
        """The newest frame if its seq is above ``after`` (waiting at most ``timeout`` s), else None."""
        with self._cond:
            self._cond.wait_for(lambda: self._frame is not None and self._frame.meta.seq > after, timeout)
            frame = self._frame
            return frame if frame is not None and frame.meta.seq > after else None


def stream_factor(requested: int, source_width: int, max_width: int) -> int:
    """Integer factor a frame is scaled down by for a page ``requested`` px wide: the nearest
    to ``source / requested``, at least what ``max_width`` needs. Integer factors keep OpenCV's
    area averaging on its fast path (1 ms instead of 22 ms for 1536x1024 -> 832 px); the page
    scales the rest (by at most 4/3) and pages of about the same width share one encoding."""
    requested = min(max(int(requested), 1), max_width)
    return max(1, round(source_width / requested), math.ceil(source_width / max_width))


def compose(frame: StoredFrame, layout: Layout) -> np.ndarray:
    """The picture of ``layout``: left, or left | right (the left alone while no right image fits)."""
    left, right = frame.left, frame.right
    if layout is Layout.PAIR and right is not None and right.shape[:2] == left.shape[:2]:
        if right.ndim != left.ndim:
            left, right = (cv2.cvtColor(i, cv2.COLOR_GRAY2BGR) if i.ndim == 2 else i for i in (left, right))
        return np.hstack([left, right])
    return left


def encode_jpeg(frame: StoredFrame, layout: Layout, factor: int, quality: int) -> bytes:
    """JPEG of ``frame`` in ``layout`` scaled down by ``factor`` (cached on the frame)."""
    with frame.lock:
        key = (layout, factor)
        if key not in frame.jpegs:
            image = compose(frame, layout)
            if factor > 1:
                size = (max(1, round(image.shape[1] / factor)), max(1, round(image.shape[0] / factor)))
                image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
            if not ok:
                raise InputError(f"JPEG encoding failed for a {image.shape} image")
            frame.jpegs[key] = buf.tobytes()
        return frame.jpegs[key]
