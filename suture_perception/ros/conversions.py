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

"""Conversions between ROS 2 messages and the package's numpy / core types.

Images: ``image_to_numpy`` decodes a ``sensor_msgs/Image`` into the array layout the core
uses (``(H, W)`` uint8 for grey, ``(H, W, 3)`` uint8 BGR for colour) after checking the
encoding, the row stride and the buffer length; ``numpy_to_image`` goes the other way
(the debug overlay). Calibration: ``camera_info_to_model`` / ``model_to_camera_info``.
Results: ``pose_msg``, ``path_msg`` and ``thread_markers`` build the node's outputs from a
``DetectionResult``'s 3D curve and poses (metres, left camera optical frame).

Every decoding error raises ``InputError`` with a one-line message; nothing here needs a
running rclpy context (messages are plain Python objects).
"""
from __future__ import annotations

import array
import math
from typing import Any

import cv2
import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose as PoseMsg, PoseStamped, Quaternion, Vector3
from nav_msgs.msg import Path
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ..geometry.camera import CameraModel
from ..errors import InputError
from ..geometry.pose import Pose

#: encoding -> (channels, numpy dtype, cv2 conversion to the core layout or None)
ENCODINGS: dict[str, tuple[int, type, int | None]] = {
    "mono8": (1, np.uint8, None),
    "8UC1": (1, np.uint8, None),
    "mono16": (1, np.uint16, None),
    "16UC1": (1, np.uint16, None),
    "bgr8": (3, np.uint8, None),
    "8UC3": (3, np.uint8, None),
    "rgb8": (3, np.uint8, cv2.COLOR_RGB2BGR),
    "bgra8": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "8UC4": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, np.uint8, cv2.COLOR_RGBA2BGR),
    # ROS names the colour of the top-left 2x2 block; cv2's *RGGB* aliases follow the same
    # convention (cv2.COLOR_BayerRGGB2BGR == cv2.COLOR_BayerBG2BGR, as cv_bridge maps it).
    "bayer_rggb8": (1, np.uint8, cv2.COLOR_BayerRGGB2BGR),
    "bayer_bggr8": (1, np.uint8, cv2.COLOR_BayerBGGR2BGR),
    "bayer_gbrg8": (1, np.uint8, cv2.COLOR_BayerGBRG2BGR),
    "bayer_grbg8": (1, np.uint8, cv2.COLOR_BayerGRBG2BGR),
}


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _buffer(data: Any) -> np.ndarray:
    """Zero-copy uint8 view of a message's ``data`` (array.array, bytes, list or ndarray)."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:  # a plain list of ints
        return np.asarray(data, dtype=np.uint8)


def _to_8bit(img16: np.ndarray) -> np.ndarray:
    """16-bit grey levels -> uint8, 65535 -> 255 (rounded)."""
    return (img16.astype(np.float32) * (255.0 / 65535.0) + 0.5).astype(np.uint8)


def image_to_numpy(msg: Any) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` (duck-typed) into the core's image layout.

    Returns ``(H, W)`` uint8 for mono8/8UC1, ``(H, W)`` uint8 for mono16/16UC1 (scaled by
    1/257, so 65535 -> 255), and ``(H, W, 3)`` uint8 BGR for every colour and Bayer encoding
    (Bayer demosaiced with OpenCV). Row padding (``step`` > width * pixel size) is removed.
    Raises ``InputError`` for an unknown encoding, an empty image, a ``step`` too small for
    the width, or ``len(data) != step * height``.
    """
    encoding = str(getattr(msg, "encoding", ""))
    if encoding not in ENCODINGS:
        raise InputError(f"unsupported image encoding {encoding!r} (supported: {', '.join(ENCODINGS)})")
    channels, dtype, conversion = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise InputError(f"empty image ({width}x{height}, encoding {encoding})")
    itemsize = np.dtype(dtype).itemsize
    row_bytes = width * channels * itemsize
    if step < row_bytes:
        raise InputError(f"image step {step} is smaller than width * pixel size = {row_bytes} ({encoding})")
    buf = _buffer(msg.data)
    if buf.size != step * height:
        raise InputError(f"image data has {buf.size} bytes, expected step * height = {step} * {height} "
                         f"= {step * height}")
    rows = buf.reshape(height, step)[:, :row_bytes]
    img = rows.view(np.dtype(dtype).newbyteorder(">" if getattr(msg, "is_bigendian", 0) else "<")
                    if itemsize > 1 else dtype)
    img = img.reshape((height, width) if channels == 1 else (height, width, channels))
    if itemsize > 1:
        img = _to_8bit(img)
    img = np.ascontiguousarray(img)
    if conversion is not None:
        img = cv2.cvtColor(img, conversion)
    return img


def compressed_to_numpy(msg: Any) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (image_transport's ``compressed``: JPEG or PNG) into
    the core's image layout, as ``image_to_numpy`` does for raw images.

    ``format`` is image_transport's ``"<original encoding>; <jpeg|png> compressed <encoding>"`` or a
    bare ``"jpeg"``/``"png"``; the pixels are taken as BGR unless the compressed encoding is RGB(A).
    Raises ``InputError`` for ``compressedDepth`` (depth maps are no camera image) and for data
    OpenCV cannot decode.
    """
    fmt = str(getattr(msg, "format", "")).strip()
    if "compresseddepth" in fmt.lower():
        raise InputError(f"compressedDepth images are depth maps, not camera images (format {fmt!r})")
    buf = _buffer(msg.data)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None or img.size == 0:
        raise InputError(f"compressed image ({fmt or 'no format'}, {buf.size} bytes) cannot be decoded")
    if img.dtype == np.uint16:
        img = _to_8bit(img)
    elif img.dtype != np.uint8:
        raise InputError(f"compressed image of depth {img.dtype} is not supported ({fmt!r})")
    packed = fmt.rpartition("compressed")[2].strip().lower()
    rgb = packed.startswith("rgb")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_RGBA2BGR if rgb else cv2.COLOR_BGRA2BGR)
    elif img.ndim == 3 and rgb:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    return np.ascontiguousarray(img)


def numpy_to_image(img: np.ndarray, frame_id: str = "", stamp: Time | None = None,
                   encoding: str | None = None) -> Image:
    """Array -> ``sensor_msgs/Image``. ``encoding`` defaults to mono8 (2D uint8), bgr8 (3
    channels), bgra8 (4 channels) or mono16 (2D uint16); the data is packed (no padding)."""
    img = np.asarray(img)
    if img.size == 0:
        raise InputError("cannot encode an empty image")
    channels = 1 if img.ndim == 2 else (img.shape[2] if img.ndim == 3 else 0)
    if encoding is None:
        if img.dtype == np.uint8 and channels in (1, 3, 4):
            encoding = {1: "mono8", 3: "bgr8", 4: "bgra8"}[channels]
        elif img.dtype == np.uint16 and channels == 1:
            encoding = "mono16"
        else:
            raise InputError(f"no image encoding for an array of shape {img.shape} and dtype {img.dtype}")
    if encoding not in ENCODINGS:
        raise InputError(f"unsupported image encoding {encoding!r}")
    want_channels, dtype, _ = ENCODINGS[encoding]
    if channels != want_channels or img.dtype != dtype:
        raise InputError(f"array of shape {img.shape} and dtype {img.dtype} does not match encoding {encoding}")
    img = np.ascontiguousarray(img)
    msg = Image()
    msg.header = Header(frame_id=frame_id, stamp=stamp if stamp is not None else Time())
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(img.shape[1] * want_channels * img.dtype.itemsize)
    data = array.array("B")
    data.frombytes(img.astype(img.dtype.newbyteorder("<"), copy=False).tobytes())
    msg.data = data
    return msg


def camera_info_to_model(msg: Any) -> CameraModel:
    """``sensor_msgs/CameraInfo`` -> ``CameraModel`` (validated by ``CameraModel``)."""
    return CameraModel.from_camera_info(msg)


def model_to_camera_info(model: CameraModel, frame_id: str = "", stamp: Time | None = None) -> CameraInfo:
    """``CameraModel`` -> ``sensor_msgs/CameraInfo`` (no binning, full-image RoI)."""
    msg = CameraInfo()
    msg.header = Header(frame_id=frame_id, stamp=stamp if stamp is not None else Time())
    msg.width, msg.height = int(model.width), int(model.height)
    msg.distortion_model = model.distortion_model
    msg.d = [float(v) for v in model.D]
    msg.k = [float(v) for v in np.asarray(model.K).ravel()]
    msg.r = [float(v) for v in np.asarray(model.R).ravel()]
    msg.p = [float(v) for v in np.asarray(model.P).ravel()]
    return msg


def pose_msg(pose: Pose) -> PoseMsg:
    """``reconstruction.Pose`` (position metres, quaternion xyzw) -> ``geometry_msgs/Pose``."""
    p = np.asarray(pose.position, dtype=float)
    q = np.asarray(pose.orientation, dtype=float)
    return PoseMsg(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                   orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def pose_stamped(pose: Pose, header: Header) -> PoseStamped:
    return PoseStamped(header=header, pose=pose_msg(pose))


def path_msg(points: np.ndarray, orientations: np.ndarray, header: Header) -> Path:
    """3D curve ``(N, 3)`` with per-point quaternions ``(N, 4)`` xyzw -> ``nav_msgs/Path``
    (every pose carries ``header``)."""
    points = np.asarray(points, dtype=float)
    orientations = np.asarray(orientations, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or orientations.shape != (len(points), 4):
        raise InputError(f"path needs (N, 3) points and (N, 4) quaternions, got {points.shape} "
                         f"and {orientations.shape}")
    poses = [PoseStamped(header=header, pose=pose_msg(Pose(p, q))) for p, q in zip(points, orientations)]
    return Path(header=header, poses=poses)


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def thread_markers(points: np.ndarray, tip: np.ndarray, grasp: np.ndarray, length: float,
                   header: Header, ns: str = "suture_thread", line_width: float = 0.0005) -> MarkerArray:
    """RViz markers of one detection: the curve as a line strip, tip (red) and grasp (green)
    spheres and a text with the length in millimetres next to the grasp point."""
    points = np.asarray(points, dtype=float)
    span = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    sphere = max(3.0 * line_width, 0.03 * span)

    def base(marker_id: int, kind: int, color: ColorRGBA) -> Marker:
        m = Marker(header=header, ns=ns, id=marker_id, type=kind, action=Marker.ADD, color=color)
        m.pose.orientation.w = 1.0
        return m

    strip = base(0, Marker.LINE_STRIP, _color(0.1, 0.6, 1.0))
    strip.scale = Vector3(x=line_width)
    strip.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
    markers = [strip]
    for marker_id, where, color in ((1, tip, _color(1.0, 0.1, 0.1)), (2, grasp, _color(0.1, 0.9, 0.1))):
        m = base(marker_id, Marker.SPHERE, color)
        m.pose.position = Point(x=float(where[0]), y=float(where[1]), z=float(where[2]))
        m.scale = Vector3(x=sphere, y=sphere, z=sphere)
        markers.append(m)
    text = base(3, Marker.TEXT_VIEW_FACING, _color(1.0, 1.0, 1.0))
    text.pose.position = Point(x=float(grasp[0]), y=float(grasp[1]) - 2.0 * sphere, z=float(grasp[2]))
    text.scale = Vector3(z=max(sphere, 0.002))
    text.text = f"{length * 1000.0:.1f} mm" if math.isfinite(length) else "length n/a"
    markers.append(text)
    return MarkerArray(markers=markers)


def delete_markers(header: Header, ns: str = "suture_thread") -> MarkerArray:
    """A MarkerArray that removes this node's markers (after a reset or a lost track)."""
    return MarkerArray(markers=[Marker(header=header, ns=ns, action=Marker.DELETEALL)])
