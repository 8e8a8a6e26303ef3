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

"""Approximate-time synchronisation of N message streams (left/right images, camera infos).

``make_synchronizer`` returns an object with ``add(index, stamp_ns, item)``, writable
``slop`` (seconds) and ``queue_size``, ``queue_lengths()`` and ``clear()``. It wraps
``message_filters.ApproximateTimeSynchronizer`` when that package is importable, and
otherwise uses ``ApproximateTimeSync`` below, which follows the same policy:

* every input keeps at most ``queue_size`` items keyed by stamp (a repeated stamp
  replaces the older item; beyond the bound the item that arrived first is dropped, which
  for a stream in stamp order is the oldest stamp, and whatever the stamps are, so a few
  stray stamps, far in the future or the past, are pushed out by the next ``queue_size``
  items instead of holding the queue);
* when an item arrives, each other input contributes its items within ``slop`` of the new
  stamp; among those combinations the one with the smallest spread (max - min stamp) is
  emitted if that spread is <= ``slop`` (inclusive; message_filters uses ``<``), and its
  items are removed from the queues. Unmatched items stay until pushed out by the bound,
  so a late partner can still complete an older set (outputs may be out of stamp order).

The callback runs in the thread that called ``add`` after the internal lock is released.
"""
from __future__ import annotations

import itertools
import threading
from typing import Any, Callable


class ApproximateTimeSync:
    """Pure-Python approximate-time policy (see the module docstring)."""

    def __init__(self, n_inputs: int, queue_size: int, slop: float, callback: Callable[..., Any]):
        if n_inputs < 1:
            raise ValueError("need at least one input")
        self._queues: list[dict[int, Any]] = [{} for _ in range(n_inputs)]
        self._lock = threading.Lock()
        self._callback = callback
        self.queue_size = queue_size
        self.slop = slop

    @property
    def queue_size(self) -> int:
        return self._queue_size

    @queue_size.setter
    def queue_size(self, value: int) -> None:
        if int(value) < 1:
            raise ValueError("queue_size must be >= 1")
        self._queue_size = int(value)

    @property
    def slop(self) -> float:
        return self._slop_ns / 1e9

    @slop.setter
    def slop(self, seconds: float) -> None:
        if not seconds >= 0.0:
            raise ValueError("slop must be >= 0")
        self._slop_ns = int(round(seconds * 1e9))

    def queue_lengths(self) -> list[int]:
        with self._lock:
            return [len(q) for q in self._queues]

    def clear(self) -> None:
        with self._lock:
            for q in self._queues:
                q.clear()

    def add(self, index: int, stamp_ns: int, item: Any) -> bool:
        """Insert ``item`` of input ``index``; return True if it completed (and emitted) a set."""
        with self._lock:
            match = self._insert_and_match(index, int(stamp_ns), item)
        if match is None:
            return False
        self._callback(*match)
        return True

    def _insert_and_match(self, index: int, stamp: int, item: Any) -> list[Any] | None:
        queues, slop = self._queues, self._slop_ns
        mine = queues[index]
        mine.pop(stamp, None)  # a repeated stamp arrives anew
        mine[stamp] = item     # dicts keep insertion order: the first key arrived first
        while len(mine) > self._queue_size:
            del mine[next(iter(mine))]
        candidates: list[list[int]] = []
        for i, q in enumerate(queues):
            if i == index:
                candidates.append([stamp])
                continue
            near = sorted((s for s in q if abs(s - stamp) <= slop), key=lambda s: abs(s - stamp))
            if not near:
                return None
            candidates.append(near)
        best, best_spread = None, None
        for combo in itertools.product(*candidates):
            spread = max(combo) - min(combo)
            if spread <= slop and (best_spread is None or spread < best_spread):
                best, best_spread = combo, spread
        if best is None:
            return None
        return [q.pop(s) for q, s in zip(queues, best)]


class _Header:
    __slots__ = ("stamp",)

    def __init__(self, stamp: Any):
        self.stamp = stamp


class _Stamped:
    """Carrier with the ``header.stamp`` message_filters reads."""

    __slots__ = ("header", "item")

    def __init__(self, stamp_ns: int, item: Any):
        from builtin_interfaces.msg import Time

        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.header = _Header(Time(sec=sec, nanosec=nanosec))
        self.item = item


class MessageFiltersSync:
    """Same interface, backed by ``message_filters.ApproximateTimeSynchronizer``.

    Its constructor is called with keyword arguments only (positional parameters after
    ``slop`` differ between ROS distributions).
    """

    def __init__(self, message_filters: Any, n_inputs: int, queue_size: int, slop: float,
                 callback: Callable[..., Any]):
        self._inputs = [message_filters.SimpleFilter() for _ in range(n_inputs)]
        self._sync = message_filters.ApproximateTimeSynchronizer(
            fs=self._inputs, queue_size=int(queue_size), slop=float(slop))
        self._sync.registerCallback(lambda *wrapped: callback(*(w.item for w in wrapped)))
        self._slop = float(slop)

    @property
    def queue_size(self) -> int:
        return int(self._sync.queue_size)

    @queue_size.setter
    def queue_size(self, value: int) -> None:
        self._sync.queue_size = int(value)

    @property
    def slop(self) -> float:
        return self._slop

    @slop.setter
    def slop(self, seconds: float) -> None:
        from rclpy.duration import Duration

        self._slop = float(seconds)
        self._sync.slop = Duration(seconds=float(seconds))

    def queue_lengths(self) -> list[int]:
        return [len(q) for q in getattr(self._sync, "queues", [])]

    def clear(self) -> None:
        for q in getattr(self._sync, "queues", []):
            q.clear()

    def add(self, index: int, stamp_ns: int, item: Any) -> bool:
        self._inputs[index].signalMessage(_Stamped(stamp_ns, item))
        return False  # message_filters does not report whether a set was completed


def make_synchronizer(n_inputs: int, queue_size: int, slop: float, callback: Callable[..., Any],
                      use_message_filters: bool = True):
    """``MessageFiltersSync`` when ``message_filters`` imports (and is wanted), else
    ``ApproximateTimeSync``; both call ``callback(item_0, ..., item_{n-1})``."""
    if use_message_filters:
        try:
            import message_filters
        except ImportError:
            pass
        else:
            return MessageFiltersSync(message_filters, n_inputs, queue_size, slop, callback)
    return ApproximateTimeSync(n_inputs, queue_size, slop, callback)
