"""Spinning an rclpy executor in tests without teardown races.

``executor.spin()`` in a thread races with ``executor.shutdown()``: the spin loop can still be
inside ``spin_once`` when shutdown destroys the executor's guard condition, and the thread then
dies with ``InvalidHandle``. ``Spinner`` spins in short ``spin_once`` steps and stops the loop
(and joins its thread) before the executor is shut down; ``Spinner.paused`` holds it between steps
while a test destroys an entity of a spun node; ``spin_while`` is the foreground form.
"""
from __future__ import annotations

import contextlib
import threading
import time
from typing import Callable

STEP_S = 0.05


def spin_while(executor, keep_going: Callable[[], bool], timeout: float, drain: float = 0.0) -> None:
    """Spin while ``keep_going()`` holds (at most ``timeout`` s), then ``drain`` s more for
    messages still in flight."""
    deadline = time.monotonic() + timeout
    while keep_going() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=STEP_S)
    end = time.monotonic() + drain
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=STEP_S)


class Spinner:
    """Spins ``executor`` in a background thread until ``close()``."""

    def __init__(self, executor):
        self.executor = executor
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
            finally:
                with self._cond:
                    self._spinning = False
                    self._cond.notify_all()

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

    def close(self) -> None:
        """Stop the loop, wait for it, then shut the executor down."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.executor.shutdown(timeout_sec=2.0)
