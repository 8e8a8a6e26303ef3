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


"""Replay of rosbag2 recordings through DDS and the ``suture-perception replay`` CLI.

* ``replay`` works like ``ros2 bag play``: one publisher per topic, the recorded CDR bytes are
  published as they are, with the recorded timing scaled by ``rate``.
* ``add_arguments`` / ``run`` implement ``suture-perception replay``.

rclpy is imported when ``replay`` is called, not at import.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from ..errors import InputError
from .bag_read import QOS_DEPTH, BagInfo, TopicSpec, bag_info, read_bag

SETTLE_S = 0.25            # after the writers matched, time for the readers to match back
ACK_TIMEOUT_S = 2.0        # at the end, bounded wait for reliable readers to acknowledge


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


def _replay_topics(path: str | Path, rate: float, start_offset: float, remap: Mapping[str, str] | None,
                   qos: Any, clock_hz: float, topics: Iterable[str] | None, exclude: Iterable[str]):
    """Check ``replay``'s arguments; the topics to play, their message classes and the absolute remapping."""
    _check_replay_args(rate, start_offset, remap or {}, qos)
    remap = {_absolute(k): _absolute(v) for k, v in (remap or {}).items()}
    if not (isinstance(clock_hz, (int, float)) and math.isfinite(clock_hz) and clock_hz >= 0):
        raise InputError(f"clock rate must be >= 0 Hz, got {clock_hz!r}")
    specs = _playable_info(path, start_offset).topics
    classes = _playable_topics(specs, topics, exclude)
    return [s for s in specs if s.name in classes], classes, remap


def _private_node():
    """A private rclpy context (DDS settings of the environment as they are) and a node in it."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    return ctx, rclpy.create_node("suture_perception_replay", context=ctx)


@dataclass
class _Player:
    """The publishers of one ``replay`` and its schedule."""

    rate: float
    start_offset: float
    stop: threading.Event
    timer: Any
    on_published: Callable[[str, int, int], None] | None
    pubs: dict = field(default_factory=dict)
    clock: Any = None
    published: int = 0

    def open(self, node: Any, specs: list[TopicSpec], classes: dict[str, Any], remap: Mapping[str, str],
             qos: Any, clock_hz: float) -> None:
        for s in specs:
            self.pubs[s.name] = node.create_publisher(classes[s.name], remap.get(_absolute(s.name), s.name),
                                                      _publisher_qos(s, qos))
        if clock_hz > 0:
            self.clock = _Clock(node, clock_hz)

    def close(self, node: Any) -> None:
        for pub in self.pubs.values():
            node.destroy_publisher(pub)
        if self.clock is not None:
            node.destroy_publisher(self.clock.pub)

    def play(self, path: str | Path, loop: bool) -> ReplayStats:
        """Publish the bag once, or until stopped when ``loop``; then wait for the acknowledgements."""
        loops, t_start = 0, self.timer.now()
        while not self.stop.is_set():
            held, complete = self._play_once(path)
            loops += complete
            if not loop or not held:
                break
        _wait_acked(list(self.pubs.values()), self.stop)
        return ReplayStats(self.published, loops, self.timer.now() - t_start, self.stop.is_set())

    def _play_once(self, path: str | Path) -> tuple[bool, bool]:
        """One pass over the bag: (whether it held a message, whether the pass ran to its end)."""
        first_ns = wall0 = None
        with contextlib.closing(read_bag(path)) as messages:
            for topic, _, record_ns, raw in messages:
                if first_ns is None:
                    first_ns = record_ns
                bag_t = (record_ns - first_ns) / 1e9 - self.start_offset
                if bag_t < 0 or topic not in self.pubs:
                    continue
                if wall0 is None:  # the first message to publish goes out now
                    wall0 = self.timer.now() - bag_t / self.rate
                if self.timer.wait(self.stop, max(0.0, wall0 + bag_t / self.rate - self.timer.now())):
                    return True, False
                if self.clock is not None:
                    self.clock.tick(record_ns)
                self.pubs[topic].publish(raw)
                self.published += 1
                if self.on_published is not None:
                    self.on_published(topic, record_ns, self.published)
        return first_ns is not None, True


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
    specs, classes, remap = _replay_topics(path, rate, start_offset, remap, qos, clock_hz, topics, exclude)
    stop = stop_event or threading.Event()
    player = _Player(rate, start_offset, stop, timer or WallClock(), on_published)
    own = node is None
    ctx = None
    if own:
        ctx, node = _private_node()
    try:
        player.open(node, specs, classes, remap, qos, clock_hz)
        if wait_for_subscribers > 0:
            _wait_for_subscribers(list(player.pubs.values()), wait_for_subscribers, wait_timeout, stop)
        return player.play(path, loop)
    finally:
        player.close(node)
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
