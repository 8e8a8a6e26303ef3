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

"""rosbag2 recordings of the stereo camera and the operator's clicks, and their replay.

* ``write_stereo_bag`` writes left/right ``sensor_msgs/Image`` + ``CameraInfo`` pairs and the
  clicks (``geometry_msgs/PointStamped``) into an mcap or sqlite3 rosbag2 with the
  ``rosbags`` library (CDR from its Kilted typestore, QoS metadata for ``ros2 bag play``).
* ``read_bag`` iterates any rosbag2 in time order; broken or missing bags raise ``InputError``.
* ``replay`` works like ``ros2 bag play``: one publisher per topic, the recorded CDR bytes are
  published as they are, with the recorded timing scaled by ``rate``.
* ``add_arguments`` / ``run`` implement ``suture-perception replay``.

Only ``replay`` needs rclpy (imported when called); writing and reading bags do not.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

import numpy as np

from ..errors import InputError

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
QOS_DEPTH = 10             # replay publishers: RELIABLE, VOLATILE, KEEP_LAST(QOS_DEPTH)
SETTLE_S = 0.25            # after the writers matched, time for the readers to match back
ACK_TIMEOUT_S = 2.0        # at the end, bounded wait for reliable readers to acknowledge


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


@dataclass
class ReplayStats:
    """What ``replay`` did."""

    published: int
    loops: int
    duration_s: float
    stopped: bool


class WallClock:
    """``replay``'s time source: monotonic seconds and an interruptible wait (a test passes a
    simulated one to check the schedule exactly, whatever the machine's load)."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def wait(stop: threading.Event, seconds: float) -> bool:
        """Wait ``seconds`` or until ``stop`` is set; True if it was."""
        return stop.wait(seconds)


# --------------------------------------------------------------------------- writing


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
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError

    if storage not in STORAGES:
        raise InputError(f"storage must be one of {STORAGES}, got {storage!r}")
    if image_format not in IMAGE_FORMATS:
        raise InputError(f"image format must be one of {IMAGE_FORMATS}, got {image_format!r}")
    path = Path(path)
    if path.exists():
        raise InputError(f"bag {path} exists already; not overwriting")
    ts = _typestore()
    pending = sorted(clicks, key=lambda c: c.record_ns)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=BAG_VERSION, storage_plugin=plugin)
    if compress and storage != "mcap":
        raise InputError("chunk compression is an mcap feature; write sqlite3 bags uncompressed")
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    image_type, image_suffix = (MSG_IMAGE, "") if image_format == "raw" else (MSG_COMPRESSED, "/compressed")
    try:
        writer.open()
        qos = [_reliable_qos()]
        topics = ((TOPIC_LEFT_IMAGE, image_type), (TOPIC_LEFT_INFO, MSG_INFO),
                  (TOPIC_RIGHT_IMAGE, image_type), (TOPIC_RIGHT_INFO, MSG_INFO), (TOPIC_CLICKS, MSG_POINT))
        conns = {name: writer.add_connection(_topic(namespace, name) + (image_suffix if msgtype == image_type else ""),
                                             msgtype, typestore=ts, offered_qos_profiles=qos)
                 for name, msgtype in topics}

        def put(name: str, record_ns: int, msg: Any, msgtype: str) -> None:
            writer.write(conns[name], int(record_ns), bytes(ts.serialize_cdr(msg, msgtype)))

        def image(img: Any, stamp: int, fid: str, what: str):
            if image_format == "raw":
                return _image_msg(ts, img, stamp, fid, what)
            return _compressed_msg(ts, img, stamp, fid, image_format, what)

        def flush_clicks(until_ns: float) -> None:
            while pending and pending[0].record_ns <= until_ns:
                click = pending.pop(0)
                put(TOPIC_CLICKS, click.record_ns, _click_msg(ts, click, left_frame_id), MSG_POINT)

        last = None
        for frame in frames:
            stamp = int(frame.stamp_ns)
            if static_tf and last is None:
                latched = [_reliable_qos(durability="transient_local")]
                conns["tf_static"] = writer.add_connection("/tf_static", MSG_TF, typestore=ts,
                                                           offered_qos_profiles=latched)
                put("tf_static", stamp, _static_tf_msg(ts, stamp, "world", left_frame_id), MSG_TF)
            if stamp < 0 or (last is not None and stamp <= last):
                raise InputError(f"frame stamps must be non-negative and increasing, got {stamp} after {last}")
            last = stamp
            flush_clicks(stamp)
            for side, img, cam, fid in (("left", frame.left, frame.left_info, left_frame_id),
                                        ("right", frame.right, frame.right_info, right_frame_id)):
                info = _info_msg(ts, cam, stamp, fid, f"{side} camera info at {stamp}")
                height, width = np.asarray(img).shape[:2]
                if (width, height) != (info.width, info.height):
                    raise InputError(f"{side} image at {stamp} is {width}x{height} but its "
                                     f"camera is {info.width}x{info.height}")
                put(f"{side}/image_raw", stamp, image(img, stamp, fid, f"{side} image at {stamp}"), image_type)
                put(f"{side}/camera_info", stamp, info, MSG_INFO)
        flush_clicks(math.inf)
        writer.close()
    except BaseException as exc:
        with contextlib.suppress(Exception):  # release the storage, then drop the partial bag
            writer.abort()
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(exc, WriterError):
            raise InputError(f"cannot write bag {path}: {_one_line(exc)}") from None
        raise
    return path


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class TopicSpec:
    """One topic of a bag: its type and the QoS profiles offered when it was recorded."""

    name: str
    msgtype: str
    qos: tuple


def _open_reader(path: str | Path):
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise InputError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(f"bag {path} is a directory without metadata.yaml (not a rosbag2 bag)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags/sqlite/mcap raise many types for a broken bag
        raise InputError(f"cannot open bag {path}: {_one_line(exc)}") from None
    return reader


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag from its metadata (cheap: no message data is read)."""

    topics: tuple[TopicSpec, ...]
    message_count: int
    duration_s: float


def bag_info(path: str | Path) -> BagInfo:
    """Topics, message count and duration of the bag at ``path`` (``InputError`` if unreadable)."""
    reader = _open_reader(path)
    try:
        specs: dict[str, TopicSpec] = {}
        for conn in reader.connections:
            old = specs.get(conn.topic)
            if old is not None and old.msgtype != conn.msgtype:
                raise InputError(f"bag {path}: topic {conn.topic} has two types {old.msgtype}, {conn.msgtype}")
            qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
            specs[conn.topic] = TopicSpec(conn.topic, conn.msgtype, (old.qos if old else ()) + qos)
        count = int(reader.message_count)
        duration = reader.duration / 1e9 if count else 0.0
        return BagInfo(tuple(specs.values()), count, duration)
    finally:
        reader.close()


def read_bag(path: str | Path) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, record_ns, rawdata)`` of every message of the bag, in time order.

    The bag is opened (and checked) before this returns; a bag that breaks while being read
    (truncated, corrupt chunk) raises ``InputError`` from the iterator.
    """
    reader = _open_reader(path)

    def messages() -> Iterator[tuple[str, str, int, bytes]]:
        try:
            for conn, record_ns, raw in reader.messages():
                yield conn.topic, conn.msgtype, int(record_ns), raw if isinstance(raw, bytes) else bytes(raw)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - corrupt data surfaces as arbitrary exceptions
            raise InputError(f"bag {path} is corrupt: {_one_line(exc)}") from None
        finally:
            reader.close()

    return messages()


# --------------------------------------------------------------------------- replay


def _message_class(msgtype: str):
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise InputError(f"message type {msgtype} is not available in this ROS installation") from None


def _playable_topics(specs: Iterable[TopicSpec], topics: Iterable[str] | None,
                     exclude: Iterable[str]) -> dict[str, Any]:
    """Topic -> message class of the topics to play: those in ``topics`` (all when None) and not in
    ``exclude``; a topic whose type is not installed here is skipped with one warning line."""
    wanted = None if topics is None else {_absolute(t) for t in topics}
    unwanted = {_absolute(t) for t in exclude}
    known = {_absolute(s.name) for s in specs}
    for name in sorted((wanted or set()) - known):
        print(f"replay: warning: topic {name} is not in the bag", file=sys.stderr)
    classes = {}
    for s in specs:
        name = _absolute(s.name)
        if (wanted is not None and name not in wanted) or name in unwanted:
            continue
        try:
            classes[s.name] = _message_class(s.msgtype)
        except InputError as exc:
            print(f"replay: warning: skipping {s.name}: {exc}", file=sys.stderr)
    if not classes:
        raise InputError("no topic of the bag is left to play (--topics/--exclude, or no known type)")
    return classes


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def _publisher_qos(spec: TopicSpec, qos: Any):
    """QoS of the replay publisher of ``spec`` (see ``replay``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    if isinstance(qos, QoSProfile):
        return qos
    if qos == "best_effort":
        return qos_profile_sensor_data
    durability = DurabilityPolicy.VOLATILE
    if qos == "auto" and spec.qos and all(q.durability.name == "TRANSIENT_LOCAL" for q in spec.qos):
        durability = DurabilityPolicy.TRANSIENT_LOCAL  # latched topics stay latched
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def _check_replay_args(rate: float, start_offset: float, remap: Mapping[str, str], qos: Any) -> None:
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number, got {rate!r}")
    if not (isinstance(start_offset, (int, float)) and math.isfinite(start_offset) and start_offset >= 0):
        raise InputError(f"start offset must be >= 0 s, got {start_offset!r}")
    for old, new in remap.items():
        if not isinstance(old, str) or not isinstance(new, str) or not old or not new:
            raise InputError(f"bad remapping {old!r} -> {new!r}")
    if isinstance(qos, str) and qos not in ("auto", "reliable", "best_effort"):
        raise InputError(f"qos must be auto, reliable, best_effort or a QoSProfile, got {qos!r}")


def _playable_info(path: str | Path, start_offset: float) -> BagInfo:
    info = bag_info(path)
    if info.message_count == 0:
        raise InputError(f"bag {path} holds no messages")
    if start_offset > info.duration_s:
        raise InputError(f"start offset {start_offset:g} s is beyond the bag's {info.duration_s:.3f} s")
    return info


def replay(path: str | Path, rate: float = 1.0, loop: bool = False, start_offset: float = 0.0,
           remap: Mapping[str, str] | None = None, qos: Any = "auto", node: Any = None,
           stop_event: threading.Event | None = None,
           on_published: Callable[[str, int, int], None] | None = None,
           wait_for_subscribers: int = 0, wait_timeout: float = 10.0,
           topics: Iterable[str] | None = None, exclude: Iterable[str] = (),
           clock_hz: float = 0.0, timer: Any = None) -> ReplayStats:
    """Publish the bag at ``path`` with its recorded timing, like ``ros2 bag play``.

    One publisher per topic, created from the type name (``sensor_msgs/msg/Image`` ->
    ``sensor_msgs.msg.Image``); the recorded CDR bytes are published unchanged. Message
    ``i`` goes out ``(record_ns[i] - record_ns[first]) / rate`` seconds after the start;
    ``start_offset`` (s, bag time) skips the beginning; ``loop`` repeats until ``stop_event``
    is set. ``remap`` renames topics (``{old: new}``, with or without the leading slash).

    ``qos``: ``"auto"`` = RELIABLE, VOLATILE, KEEP_LAST(10) - matched by reliable and by
    best-effort (sensor-data) subscribers - keeping TRANSIENT_LOCAL for topics recorded as
    latched; ``"reliable"`` the same without that exception; ``"best_effort"`` sensor-data QoS;
    or an ``rclpy.qos.QoSProfile`` for every topic.

    ``wait_for_subscribers`` > 0: before the first message, wait (at most ``wait_timeout`` s)
    until every publisher has that many subscribers. ``node``: an existing rclpy node to
    publish from; without one, a private context and node are created with the DDS settings
    of the environment as they are, and destroyed at the end. ``on_published(topic, record_ns, count)``
    is called after each message. Returns ``ReplayStats``.

    ``topics`` / ``exclude``: play only these topics / not these; a topic whose message type is
    not installed here (``tf2_msgs`` on a bare install, a vendor type) is skipped with one warning
    line, the rest plays. ``clock_hz`` > 0: ``/clock`` (rosgraph_msgs/Clock) carries the bag's
    record time, at most ``clock_hz`` times a second and before every message, for nodes run
    with ``use_sim_time``. ``timer``: time source of the schedule (default ``WallClock``).
    """
    _check_replay_args(rate, start_offset, remap or {}, qos)
    remap = {_absolute(k): _absolute(v) for k, v in (remap or {}).items()}
    if not (isinstance(clock_hz, (int, float)) and math.isfinite(clock_hz) and clock_hz >= 0):
        raise InputError(f"clock rate must be >= 0 Hz, got {clock_hz!r}")
    specs = _playable_info(path, start_offset).topics
    classes = _playable_topics(specs, topics, exclude)
    specs = [s for s in specs if s.name in classes]
    stop = stop_event or threading.Event()
    timer = timer or WallClock()

    own = node is None
    ctx = None
    if own:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        ctx = rclpy.Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("suture_perception_replay", context=ctx)
    pubs, clock = {}, None
    try:
        for s in specs:
            pubs[s.name] = node.create_publisher(classes[s.name], remap.get(_absolute(s.name), s.name),
                                                 _publisher_qos(s, qos))
        if clock_hz > 0:
            clock = _Clock(node, clock_hz)
        if wait_for_subscribers > 0:
            _wait_for_subscribers(list(pubs.values()), wait_for_subscribers, wait_timeout, stop)
        published, loops, t_start = 0, 0, timer.now()
        while not stop.is_set():
            first_ns = wall0 = None
            with contextlib.closing(read_bag(path)) as messages:
                for topic, _, record_ns, raw in messages:
                    if first_ns is None:
                        first_ns = record_ns
                    bag_t = (record_ns - first_ns) / 1e9 - start_offset
                    if bag_t < 0 or topic not in pubs:
                        continue
                    if wall0 is None:  # the first message to publish goes out now
                        wall0 = timer.now() - bag_t / rate
                    if timer.wait(stop, max(0.0, wall0 + bag_t / rate - timer.now())):
                        break
                    if clock is not None:
                        clock.tick(record_ns)
                    pubs[topic].publish(raw)
                    published += 1
                    if on_published is not None:
                        on_published(topic, record_ns, published)
                else:
                    loops += 1
            if not loop or first_ns is None:
                break
        _wait_acked(list(pubs.values()), stop)
        return ReplayStats(published, loops, timer.now() - t_start, stop.is_set())
    finally:
        for pub in pubs.values():
            node.destroy_publisher(pub)
        if clock is not None:
            node.destroy_publisher(clock.pub)
        if own:
            node.destroy_node()
            ctx.try_shutdown()


class _Clock:
    """``/clock`` publisher of a replay: the bag time, at most ``hz`` times a second."""

    def __init__(self, node: Any, hz: float):
        from rosgraph_msgs.msg import Clock

        self._msg, self._period_ns, self._last_ns = Clock(), int(1e9 / hz), None
        self.pub = node.create_publisher(Clock, "/clock", QOS_DEPTH)

    def tick(self, bag_ns: int) -> None:
        if self._last_ns is not None and 0 <= bag_ns - self._last_ns < self._period_ns:
            return
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self.pub.publish(self._msg)
        self._last_ns = bag_ns


def _wait_for_subscribers(pubs: list, count: int, timeout: float, stop: threading.Event) -> None:
    deadline = time.monotonic() + timeout
    while min(p.get_subscription_count() for p in pubs) < count:
        if time.monotonic() > deadline:
            missing = [p.topic_name for p in pubs if p.get_subscription_count() < count]
            print(f"replay: warning: after {timeout:g} s fewer than {count} subscriber(s) on "
                  f"{', '.join(missing)}; starting anyway", file=sys.stderr)
            return
        if stop.wait(0.02):
            return
    stop.wait(SETTLE_S)


def _wait_acked(pubs: list, stop: threading.Event) -> None:
    """Let reliable readers acknowledge the last samples before the writers go away."""
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy

    if stop.is_set():
        return
    deadline = time.monotonic() + ACK_TIMEOUT_S
    for pub in pubs:
        if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
            left = max(0.0, deadline - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


# --------------------------------------------------------------------------- CLI


def _remap_arg(text: str) -> tuple[str, str]:
    old, sep, new = text.partition(":=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"remapping must be old:=new, got {text!r}")
    return old, new


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``suture-perception replay``."""
    parser.add_argument("bag", help="rosbag2 directory (or .mcap / .db3 file)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="repeat until interrupted")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the bag")
    parser.add_argument("--remap", type=_remap_arg, nargs="+", action="extend", default=[],
                        metavar="OLD:=NEW", help="rename topics, e.g. /left/image_raw:=/cam/left")
    parser.add_argument("--qos", choices=["auto", "reliable", "best_effort"], default="auto",
                        help="publisher QoS (auto: reliable+volatile depth 10, latched topics stay latched)")
    parser.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                        help="wait until every topic has N subscribers before starting")
    parser.add_argument("--wait-timeout", type=float, default=10.0, metavar="S",
                        help="longest wait for subscribers (default 10 s)")
    parser.add_argument("--topics", nargs="+", action="extend", default=None, metavar="TOPIC",
                        help="play only these topics (default: every topic of a known type)")
    parser.add_argument("--exclude", nargs="+", action="extend", default=[], metavar="TOPIC",
                        help="do not play these topics")
    parser.add_argument("--clock", type=float, nargs="?", const=40.0, default=0.0, metavar="HZ",
                        help="publish /clock with the bag time (default 40 Hz when given), for use_sim_time")
    parser.add_argument("--domain-id", type=int, default=None, metavar="D",
                        help="ROS domain id (default: the environment's ROS_DOMAIN_ID, else 0)")


def run(args: argparse.Namespace) -> int:
    """``suture-perception replay``: progress on stderr; SIGINT/SIGTERM stop cleanly (exit 0)."""
    from tqdm import tqdm

    if args.wait_for_subscribers < 0 or not (args.wait_timeout >= 0):
        raise InputError("--wait-for-subscribers and --wait-timeout must be >= 0")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise InputError(f"--domain-id must be in [0, 232], got {args.domain_id}")
    _check_replay_args(args.rate, args.start_offset, dict(args.remap), args.qos)
    info = _playable_info(args.bag, args.start_offset)
    total = info.message_count if not args.loop and args.start_offset == 0 else None
    if args.domain_id is not None:  # else the environment's ROS_DOMAIN_ID (ROS's default 0), as the node's
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)

    stop = threading.Event()
    handlers = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    bar = tqdm(total=total, unit="msg", desc="replay", file=sys.stderr, dynamic_ncols=True)
    try:
        stats = replay(args.bag, rate=args.rate, loop=args.loop, start_offset=args.start_offset,
                       remap=dict(args.remap), qos=args.qos, stop_event=stop,
                       on_published=lambda *_: bar.update(1),
                       wait_for_subscribers=args.wait_for_subscribers, wait_timeout=args.wait_timeout,
                       topics=args.topics, exclude=args.exclude, clock_hz=args.clock)
    finally:
        bar.close()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    state = "interrupted" if stats.stopped else "done"
    print(f"replay: {state}: {stats.published} messages, {stats.loops} full pass(es), "
          f"{stats.duration_s:.2f} s", file=sys.stderr)
    return 0
