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

"""The one way tests wait: poll a condition until it holds, with one generous deadline.

Tests never sleep a fixed time and never retry: they wait until what they need is true
(a subscription matched, a message counted, the node's state on /diagnostics) with
``wait_until``. ``DEADLINE_S`` is the same for every wait of every test and far above what
any condition takes on a loaded 2-core machine (the deadline only bounds a broken run).
"""
from __future__ import annotations

import time
from typing import Callable

DEADLINE_S = 120.0
POLL_S = 0.01


def wait_until(cond: Callable[[], object], what: str, timeout: float = DEADLINE_S,
               detail: Callable[[], str] | None = None, poll: Callable[[], None] | None = None) -> None:
    """Return as soon as ``cond()`` is true; AssertionError naming ``what`` (and ``detail()``,
    e.g. a log tail) after ``timeout`` s. ``poll()`` runs before each check and may raise to
    stop early (a dead child process, a dead spin thread)."""
    deadline = time.monotonic() + timeout
    while True:
        if poll is not None:
            poll()
        if cond():
            return
        if time.monotonic() > deadline:
            extra = f"\n{detail()}" if detail is not None else ""
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{extra}")
        time.sleep(POLL_S)
