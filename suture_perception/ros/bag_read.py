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


"""Reading rosbag2 recordings: ``bag_info`` (topics, QoS, count, duration from the metadata) and
``read_bag`` (every message in time order); broken or missing bags raise ``InputError``.

No rclpy: the ``rosbags`` library reads mcap and sqlite3 bags.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from ..errors import InputError

QOS_DEPTH = 10             # recorded topics and replay publishers: RELIABLE, VOLATILE, KEEP_LAST(QOS_DEPTH)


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
        raise InputError(f"cannot open bag {path}: {one_line(exc)}") from None
    return reader


def one_line(exc: BaseException) -> str:
    """The first line of ``exc``'s message (its type name when empty), for a one-line error."""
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
            raise InputError(f"bag {path} is corrupt: {one_line(exc)}") from None
        finally:
            reader.close()

    return messages()
