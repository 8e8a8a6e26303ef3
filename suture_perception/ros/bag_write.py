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


"""Writing rosbag2 recordings of the stereo camera and the operator's clicks.

``write_stereo_bag`` writes left/right ``sensor_msgs/Image`` + ``CameraInfo`` pairs and the
clicks (``geometry_msgs/PointStamped``) into an mcap or sqlite3 rosbag2 with the ``rosbags``
library (CDR from its Kilted typestore, QoS metadata for ``ros2 bag play``). No rclpy.
"""
from __future__ import annotations

import contextlib
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..errors import InputError
from .bag_read import QOS_DEPTH, one_line

TOPIC_LEFT_IMAGE = "left/image_raw"
TOPIC_LEFT_INFO = "left/camera_info"
TOPIC_RIGHT_IMAGE = "right/image_raw"
TOPIC_RIGHT_INFO = "right/camera_info"
TOPIC_CLICKS = "clicks"

MSG_IMAGE = "sensor_msgs/msg/Image"
MSG_INFO = "sensor_msgs/msg/CameraInfo"
MSG_POINT = "geometry_msgs/msg/PointStamped"
MSG_COMPRESSED = "sensor_msgs/msg/CompressedImage"
MSG_TF = "tf2_msgs/msg/TFMessage"
IMAGE_FORMATS = ("raw", "png", "jpeg")  # write_stereo_bag: Image, or CompressedImage on <image>/compressed

STORAGES = ("mcap", "sqlite3")
BAG_VERSION = 9            # rosbag2 metadata format of Jazzy/Kilted


@dataclass
class StereoFrame:
    """One synchronised stereo pair; both images get the stamp ``stamp_ns``.

    ``left``/``right``: HxWx3 uint8 BGR or HxW uint8 mono; ``left_info``/``right_info``:
    ``CameraModel``-like objects (width, height, K, D, distortion_model, R, P).
    """

    stamp_ns: int
    left: np.ndarray
    right: np.ndarray
    left_info: Any
    right_info: Any


@dataclass
class Click:
    """An operator click: recorded at ``record_ns`` on the frame stamped ``frame_stamp_ns``."""

    record_ns: int
    frame_stamp_ns: int
    u: float
    v: float


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def _reliable_qos(depth: int = QOS_DEPTH, durability: str = "volatile"):
    """QoS metadata of a reliable, keep-last publisher (volatile: what ``replay`` offers)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    infinite = QosTime(9223372036, 854775807)  # rmw's "infinite" duration
    kind = QosDurability.TRANSIENT_LOCAL if durability == "transient_local" else QosDurability.VOLATILE
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, kind,
               infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)


def _topic(namespace: str, name: str) -> str:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def _header(ts, stamp_ns: int, frame_id: str):
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)


def _image_msg(ts, img: Any, stamp_ns: int, frame_id: str, what: str):
    img = np.asarray(img)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise InputError(f"{what} must be HxWx3 (BGR) or HxW uint8, got {img.dtype} {img.shape}")
    encoding = "bgr8" if img.ndim == 3 else "mono8"
    h, w = img.shape[:2]
    return ts.types[MSG_IMAGE](
        header=_header(ts, stamp_ns, frame_id), height=h, width=w, encoding=encoding, is_bigendian=0,
        step=w * (3 if img.ndim == 3 else 1), data=np.ascontiguousarray(img).reshape(-1))


def _compressed_msg(ts, img: Any, stamp_ns: int, frame_id: str, codec: str, what: str):
    """image_transport's ``compressed`` message of ``img`` (as ``_image_msg`` checks it)."""
    import cv2

    raw = _image_msg(ts, img, stamp_ns, frame_id, what)
    ok, data = cv2.imencode(".png" if codec == "png" else ".jpg", np.asarray(img),
                            [cv2.IMWRITE_JPEG_QUALITY, 95] if codec == "jpeg" else [])
    if not ok:
        raise InputError(f"{what}: OpenCV could not encode it as {codec}")
    return ts.types[MSG_COMPRESSED](header=raw.header, format=f"{raw.encoding}; {codec} compressed {raw.encoding}",
                                    data=data.reshape(-1))


def _static_tf_msg(ts, stamp_ns: int, parent: str, child: str):
    """``/tf_static`` as a recording holds it: one identity transform ``parent`` -> ``child``."""
    t = ts.types
    transform = t["geometry_msgs/msg/Transform"](
        translation=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    stamped = t["geometry_msgs/msg/TransformStamped"](header=_header(ts, stamp_ns, parent), child_frame_id=child,
                                                      transform=transform)
    return t[MSG_TF](transforms=[stamped])


def _info_msg(ts, cam: Any, stamp_ns: int, frame_id: str, what: str):
    try:
        width, height = int(cam.width), int(cam.height)
        K = np.asarray(cam.K, dtype=np.float64).reshape(9)
        R = np.asarray(cam.R, dtype=np.float64).reshape(9)
        P = np.asarray(cam.P, dtype=np.float64).reshape(12)
        D = np.asarray(cam.D, dtype=np.float64).reshape(-1)
        model = str(cam.distortion_model)
    except (AttributeError, TypeError, ValueError) as exc:
        raise InputError(f"{what} is not a camera model (width, height, K, D, distortion_model, R, P): "
                         f"{exc}") from None
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                       do_rectify=False)
    return ts.types[MSG_INFO](
        header=_header(ts, stamp_ns, frame_id), height=height, width=width, distortion_model=model,
        d=D, k=K, r=R, p=P, binning_x=0, binning_y=0, roi=roi)


def _click_msg(ts, click: Click, frame_id: str):
    u, v = float(click.u), float(click.v)
    if not (math.isfinite(u) and math.isfinite(v)):
        raise InputError(f"click ({click.u}, {click.v}) is not finite")
    point = ts.types["geometry_msgs/msg/Point"](x=u, y=v, z=0.0)
    return ts.types[MSG_POINT](header=_header(ts, click.frame_stamp_ns, frame_id), point=point)


def _check_write_args(path: str | Path, storage: str, image_format: str) -> Path:
    if storage not in STORAGES:
        raise InputError(f"storage must be one of {STORAGES}, got {storage!r}")
    if image_format not in IMAGE_FORMATS:
        raise InputError(f"image format must be one of {IMAGE_FORMATS}, got {image_format!r}")
    path = Path(path)
    if path.exists():
        raise InputError(f"bag {path} exists already; not overwriting")
    return path


def _new_writer(path: Path, storage: str, compress: bool):
    """The (not yet opened) rosbags writer of ``write_stereo_bag``."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=BAG_VERSION, storage_plugin=plugin)
    if compress and storage != "mcap":
        raise InputError("chunk compression is an mcap feature; write sqlite3 bags uncompressed")
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return writer


class _StereoBagWriter:
    """The connections of an opened writer and the messages ``write_stereo_bag`` puts on them."""

    def __init__(self, writer: Any, ts: Any, pending: list[Click], namespace: str, image_format: str,
                 left_frame_id: str, right_frame_id: str):
        self.writer, self.ts, self.pending, self.image_format = writer, ts, pending, image_format
        self.frame_ids = {"left": left_frame_id, "right": right_frame_id}
        self.image_type, image_suffix = ((MSG_IMAGE, "") if image_format == "raw"
                                         else (MSG_COMPRESSED, "/compressed"))
        qos = [_reliable_qos()]
        topics = ((TOPIC_LEFT_IMAGE, self.image_type), (TOPIC_LEFT_INFO, MSG_INFO),
                  (TOPIC_RIGHT_IMAGE, self.image_type), (TOPIC_RIGHT_INFO, MSG_INFO), (TOPIC_CLICKS, MSG_POINT))
        self.conns = {name: writer.add_connection(
            _topic(namespace, name) + (image_suffix if msgtype == self.image_type else ""),
            msgtype, typestore=ts, offered_qos_profiles=qos) for name, msgtype in topics}

    def put(self, name: str, record_ns: int, msg: Any, msgtype: str) -> None:
        self.writer.write(self.conns[name], int(record_ns), bytes(self.ts.serialize_cdr(msg, msgtype)))

    def image(self, img: Any, stamp: int, fid: str, what: str):
        if self.image_format == "raw":
            return _image_msg(self.ts, img, stamp, fid, what)
        return _compressed_msg(self.ts, img, stamp, fid, self.image_format, what)

    def flush_clicks(self, until_ns: float) -> None:
        """Write the clicks recorded at or before ``until_ns``."""
        while self.pending and self.pending[0].record_ns <= until_ns:
            click = self.pending.pop(0)
            self.put(TOPIC_CLICKS, click.record_ns, _click_msg(self.ts, click, self.frame_ids["left"]), MSG_POINT)

    def static_tf(self, stamp: int) -> None:
        """Add the latched ``/tf_static`` connection and its one message."""
        latched = [_reliable_qos(durability="transient_local")]
        self.conns["tf_static"] = self.writer.add_connection("/tf_static", MSG_TF, typestore=self.ts,
                                                             offered_qos_profiles=latched)
        self.put("tf_static", stamp, _static_tf_msg(self.ts, stamp, "world", self.frame_ids["left"]), MSG_TF)

    def frame(self, frame: StereoFrame, stamp: int) -> None:
        """Write the clicks recorded until ``stamp``, then both images and camera infos of ``frame``."""
        self.flush_clicks(stamp)
        for side, img, cam in (("left", frame.left, frame.left_info), ("right", frame.right, frame.right_info)):
            fid = self.frame_ids[side]
            info = _info_msg(self.ts, cam, stamp, fid, f"{side} camera info at {stamp}")
            height, width = np.asarray(img).shape[:2]
            if (width, height) != (info.width, info.height):
                raise InputError(f"{side} image at {stamp} is {width}x{height} but its "
                                 f"camera is {info.width}x{info.height}")
            self.put(f"{side}/image_raw", stamp, self.image(img, stamp, fid, f"{side} image at {stamp}"),
                     self.image_type)
            self.put(f"{side}/camera_info", stamp, info, MSG_INFO)


def write_stereo_bag(path: str | Path, frames: Iterable[StereoFrame], clicks: Iterable[Click],
                     storage: str = "mcap", left_frame_id: str = "left_camera_optical_frame",
                     right_frame_id: str = "right_camera_optical_frame", namespace: str = "",
                     image_format: str = "raw", static_tf: bool = False, compress: bool = False) -> Path:
    """Write a stereo recording as a rosbag2 directory at ``path`` (must not exist yet).

    Topics (under ``namespace``): ``left/image_raw``, ``left/camera_info``,
    ``right/image_raw``, ``right/camera_info`` (recorded at the frame stamp, one of each per
    frame) and ``clicks`` (recorded at ``Click.record_ns``; header stamp = the clicked
    frame's stamp, ``point.x, point.y`` = ``u, v`` in original left pixels, frame id of the
    left camera). Frame stamps must increase. Images must match their camera's size.

    As a camera recording on a robot often is: ``image_format`` png or jpeg writes the images as
    image_transport's ``sensor_msgs/CompressedImage`` on ``<side>/image_raw/compressed``;
    ``static_tf`` adds a latched ``/tf_static`` (``tf2_msgs/TFMessage``, the left camera frame under
    ``world``); ``compress`` zstd-compresses the mcap chunks, as the mcap storage of
    ``ros2 bag record`` does with its zstd presets (mcap only).
    """
    from rosbags.rosbag2 import WriterError

    path = _check_write_args(path, storage, image_format)
    ts = _typestore()
    pending = sorted(clicks, key=lambda c: c.record_ns)
    writer = _new_writer(path, storage, compress)
    try:
        writer.open()
        out = _StereoBagWriter(writer, ts, pending, namespace, image_format, left_frame_id, right_frame_id)
        last = None
        for frame in frames:
            stamp = int(frame.stamp_ns)
            if static_tf and last is None:
                out.static_tf(stamp)
            if stamp < 0 or (last is not None and stamp <= last):
                raise InputError(f"frame stamps must be non-negative and increasing, got {stamp} after {last}")
            last = stamp
            out.frame(frame, stamp)
        out.flush_clicks(math.inf)
        writer.close()
    except BaseException as exc:
        with contextlib.suppress(Exception):  # release the storage, then drop the partial bag
            writer.abort()
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(exc, WriterError):
            raise InputError(f"cannot write bag {path}: {one_line(exc)}") from None
        raise
    return path
