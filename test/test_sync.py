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

"""ApproximateTimeSync policy: matching, out-of-order input, drops, slop edges, queue bound."""
import sys
import types

import pytest

from suture_perception.ros import sync
from suture_perception.ros.sync import ApproximateTimeSync, make_synchronizer

MS = 1_000_000


def collector(n=2, queue_size=10, slop=0.01):
    out = []
    s = ApproximateTimeSync(n, queue_size, slop, lambda *items: out.append(items))
    return s, out


def test_pairs_match_and_are_removed():
    s, out = collector()
    assert not s.add(0, 100 * MS, "L100")
    assert s.add(1, 103 * MS, "R103")
    assert out == [("L100", "R103")]
    assert s.queue_lengths() == [0, 0]


def test_out_of_order_stamps_all_pair_up():
    s, out = collector(slop=0.005)
    for i, t in enumerate([300, 100, 200]):
        s.add(0, t * MS, f"L{t}")
    for t in [200, 300, 100]:
        s.add(1, (t + 1) * MS, f"R{t}")
    assert sorted(out) == [("L100", "R100"), ("L200", "R200"), ("L300", "R300")]
    assert out[0] == ("L200", "R200")  # emitted in arrival order of the completing item


def test_drop_on_one_input_leaves_the_orphan_pending():
    s, out = collector(slop=0.01)
    for t in range(5):
        s.add(0, t * 100 * MS, f"L{t}")
        if t != 3:
            s.add(1, t * 100 * MS + 2 * MS, f"R{t}")
    assert [o[0] for o in out] == ["L0", "L1", "L2", "L4"]
    assert s.queue_lengths() == [1, 0]


def test_slop_edge_is_inclusive():
    s, out = collector(slop=0.010)
    s.add(0, 0, "L")
    s.add(1, 10 * MS + 1, "R_late")     # 1 ns beyond the slop
    assert out == []
    s.add(1, 10 * MS, "R_edge")         # exactly the slop
    assert out == [("L", "R_edge")]
    assert s.queue_lengths() == [0, 1]  # the late one stays queued


def test_smallest_spread_wins():
    s, out = collector(slop=0.020)
    s.add(1, 90 * MS, "R90")
    s.add(1, 105 * MS, "R105")
    s.add(0, 100 * MS, "L100")
    assert out == [("L100", "R105")]
    # three inputs: nearest-to-new on each input (95, 105) spreads 10 ms > slop 8 ms, but (95, 98) fits
    s3, out3 = collector(n=3, slop=0.008)
    s3.add(1, 95 * MS, "A95")
    s3.add(2, 105 * MS, "B105")
    s3.add(2, 92 * MS, "B92")
    s3.add(0, 100 * MS, "C100")
    assert out3 == [("C100", "A95", "B92")]


def test_queue_bound_drops_oldest():
    s, out = collector(queue_size=5, slop=0.001)
    for t in range(20):
        s.add(0, t * 100 * MS, t)
    assert s.queue_lengths() == [5, 0]
    s.add(1, 0, "R0")           # its partner was pushed out
    assert out == []
    s.add(1, 1900 * MS, "R19")  # newest is kept
    assert out == [(19, "R19")]
    s.add(1, 1 * MS, "R1ms")    # the right queue is bounded too
    assert s.queue_lengths() == [4, 2]


def test_repeated_stamp_replaces():
    s, out = collector()
    s.add(0, 5 * MS, "old")
    s.add(0, 5 * MS, "new")
    s.add(1, 5 * MS, "R")
    assert out == [("new", "R")]


def test_live_parameter_changes_and_validation():
    s, out = collector(slop=0.001)
    s.add(0, 0, "L")
    s.add(1, 5 * MS, "R")
    assert out == []
    s.slop = 0.01
    s.add(1, 6 * MS, "R2")
    assert out == [("L", "R2")]
    s.queue_size = 1
    s.add(0, 1000 * MS, "a")
    s.add(0, 2000 * MS, "b")
    assert s.queue_lengths()[0] == 1
    with pytest.raises(ValueError):
        s.slop = -1.0
    with pytest.raises(ValueError):
        s.queue_size = 0
    s.clear()
    assert s.queue_lengths() == [0, 0]


def test_callback_runs_outside_the_lock():
    seen = []
    s = ApproximateTimeSync(2, 10, 0.01, lambda *items: seen.append(s.queue_lengths()))
    s.add(0, 0, "L")
    s.add(1, 0, "R")  # would deadlock if the callback ran under the lock
    assert seen == [[0, 0]]


def test_make_synchronizer_falls_back_without_message_filters(monkeypatch):
    monkeypatch.setitem(sys.modules, "message_filters", None)  # import raises ImportError
    assert isinstance(make_synchronizer(2, 10, 0.01, print), ApproximateTimeSync)


def test_message_filters_wrapper_uses_keywords_only(monkeypatch):
    class SimpleFilter:
        def __init__(self):
            self.cbs = []

        def registerCallback(self, cb):
            self.cbs.append(cb)

        def signalMessage(self, msg):
            for cb in self.cbs:
                cb(msg)

    class FakeSync(SimpleFilter):
        def __init__(self, *, fs, queue_size, slop):  # keyword-only, like a future signature
            super().__init__()
            self.queue_size, self.slop, self.queues = queue_size, slop, [[] for _ in fs]
            self.latest = {}
            for i, f in enumerate(fs):
                f.registerCallback(lambda m, i=i: self._add(i, m))

        def _add(self, i, msg):
            self.latest[i] = msg
            if len(self.latest) == len(self.queues):
                msgs = [self.latest[k] for k in sorted(self.latest)]
                self.latest = {}
                self.signalMessage(*msgs)

        def signalMessage(self, *msgs):
            for cb in self.cbs:
                cb(*msgs)

    fake = types.SimpleNamespace(SimpleFilter=SimpleFilter, ApproximateTimeSynchronizer=FakeSync)
    monkeypatch.setitem(sys.modules, "message_filters", fake)
    out = []
    s = make_synchronizer(2, 7, 0.02, lambda *items: out.append(items))
    assert isinstance(s, sync.MessageFiltersSync) and s.queue_size == 7
    s.add(0, 1_500_000_000, "L")
    s.add(1, 1_500_000_000, "R")
    assert out == [("L", "R")]


def test_stray_stamps_do_not_hold_the_queue_and_never_break_matching():
    """Far-future stamps fill one input: the next ``queue_size`` items push them out (arrival
    order), a new item is never dropped while it is matched (was: KeyError), and pairs flow."""
    far = 10**9 * MS
    for side in (0, 1):
        s, out = collector(queue_size=10, slop=0.005)
        for k in range(10):
            s.add(side, far + k * MS, f"future{k}")
        for t in range(15):
            s.add(0, t * 100 * MS, f"L{t}")
            s.add(1, t * 100 * MS + MS, f"R{t}")
        assert out == [(f"L{t}", f"R{t}") for t in range(15)]
        assert max(s.queue_lengths()) <= 10


def test_any_stamp_order_keeps_pairing():
    import random
    rng = random.Random(3)
    s, out = collector(queue_size=4, slop=0.001)
    for _ in range(2000):  # random stamps on both inputs, some of them equal
        side, stamp = rng.randrange(2), rng.randrange(50) * 10 * MS
        s.add(side, stamp, (side, stamp))
        assert max(s.queue_lengths()) <= 4
    for left, right in out:
        assert left[0] == 0 and right[0] == 1 and abs(left[1] - right[1]) <= MS
    s.clear()
    s.add(0, 5 * MS, "L")
    s.add(1, 5 * MS, "R")
    assert out[-1] == ("L", "R")
