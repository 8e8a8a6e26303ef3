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

"""Spinning an rclpy executor in tests without teardown races.

``executor.spin()`` in a thread races with ``executor.shutdown()``: the spin loop can still be
inside ``spin_once`` when shutdown destroys the executor's guard condition, and the thread then
dies with ``InvalidHandle``. ``Spinner`` spins in short ``spin_once`` steps and stops the loop
(and joins its thread) before the executor is shut down; ``Spinner.paused`` holds it between steps
while a test destroys an entity of a spun node (``Spinner.guarded`` wraps a node so that its
``destroy_*`` calls do that, e.g. for ``replay.replay``); ``spin_until`` is the foreground form and
``drain`` takes what has arrived.
A callback that raises stops the loop; ``Spinner.check`` (run by every wait of the harnesses)
then fails the test at once with that error instead of a later timeout.
"""
from __future__ import annotations

import contextlib
import threading
import time
from typing import Callable

from waiting import DEADLINE_S

STEP_S = 0.05


def spin_until(executor, cond: Callable[[], object], what: str, timeout: float = DEADLINE_S,
               poll: Callable[[], None] | None = None) -> None:
    """Spin ``executor`` in this thread until ``cond()`` holds; AssertionError after ``timeout``.
    No sleep between steps: ``spin_once`` itself waits for work, and a process that gave up its
    core between two images would fall behind a camera on a loaded machine."""
    deadline = time.monotonic() + timeout
    while not cond():
        if poll is not None:
            poll()
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        executor.spin_once(timeout_sec=STEP_S)


def drain(executor) -> None:
    """Run every callback that is ready, until nothing is: whatever has arrived is taken."""
    from rclpy.executors import TimeoutException

    while True:
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return
        handler()
        if handler.exception() is not None:
            raise handler.exception()


class Spinner:
    """Spins ``executor`` in a background thread until ``close()``."""

    def __init__(self, executor):
        self.executor = executor
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._holds = 0          # ``paused`` contexts open
        self._spinning = False   # inside a spin_once step
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._cond:
                while self._holds and not self._stop.is_set():
                    self._cond.wait(STEP_S)
                self._spinning = True
            try:
                self.executor.spin_once(timeout_sec=STEP_S)
            except BaseException as exc:  # noqa: BLE001 - reported by check()
                self.error = exc
                return
            finally:
                with self._cond:
                    self._spinning = False
                    self._cond.notify_all()

    def check(self) -> None:
        """Raise if the spin loop died (a callback raised, a handle was invalid)."""
        if self.error is not None:
            raise AssertionError(f"the spin thread died: {self.error!r}") from self.error

    @contextlib.contextmanager
    def paused(self):
        """A context in which the loop is between steps (it waits for the current one, at most
        ``STEP_S``): destroying an entity of a spun node there cannot race with the wait set."""
        with self._cond:
            self._holds += 1
            while self._spinning:
                self._cond.wait()
        try:
            yield
        finally:
            with self._cond:
                self._holds -= 1
                self._cond.notify_all()

    def guarded(self, node) -> "_Guarded":
        """``node`` whose ``destroy_publisher``/``destroy_subscription``/``destroy_client`` run paused."""
        return _Guarded(node, self)

    def close(self) -> None:
        """Stop the loop, wait for it, then shut the executor down."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.executor.shutdown(timeout_sec=2.0)


class _Guarded:
    def __init__(self, node, spinner: Spinner):
        self._node, self._spinner = node, spinner

    def __getattr__(self, name):
        attr = getattr(self._node, name)
        if not name.startswith("destroy_"):
            return attr

        def paused(*args, **kwargs):
            with self._spinner.paused():
                return attr(*args, **kwargs)
        return paused
