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

"""``CalibrationCache``: values derived from a calibration object (depth ranges, stereo geometry, reduced
rigs), kept per object for a bounded number of calibrations."""
from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from typing import Any


class CalibrationCache:
    """Values derived from a calibration object, one per object and key, for at most ``size``
    calibrations (least recently used dropped first; entries of calibrations gone are dropped on
    the next build). A value may hold its calibration (a ``StereoGeometry`` does): the bound, not
    the weak reference, is what lets such a calibration go."""

    def __init__(self, size: int = 4) -> None:
        self.size = int(size)
        self._entries: OrderedDict[int, tuple[weakref.ref, Any, Any]] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, calib: Any, key: Any, build) -> Any:
        """The value for ``calib`` and ``key``; ``build()`` makes it when there is none yet."""
        with self._lock:
            hit = self._entries.get(id(calib))
            if hit is not None and hit[0]() is calib and hit[1] == key:
                self._entries.move_to_end(id(calib))
                return hit[2]
        value = build()
        with self._lock:
            for k in [k for k, (ref, _, _) in self._entries.items() if ref() is None]:
                del self._entries[k]
            self._entries[id(calib)] = (weakref.ref(calib), key, value)
            self._entries.move_to_end(id(calib))
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
