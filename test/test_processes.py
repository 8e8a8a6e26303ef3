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

"""``tools.processes.stop_process``: SIGINT, SIGKILL after the timeout, the exit code."""
from __future__ import annotations

import signal
import subprocess
import sys

from suture_perception.tools.processes import stop_process

from waiting import DEADLINE_S


def _child(code: str) -> subprocess.Popen:
    """A Python child that runs ``code`` and then says it is ready (its signal handlers are set by then)."""
    proc = subprocess.Popen([sys.executable, "-c", f"{code}\nprint('ready', flush=True)\nimport time\n"
                             "time.sleep(600)"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_sigint_stops_a_process_and_gives_its_exit_code():
    proc = _child("import signal, sys\nsignal.signal(signal.SIGINT, lambda *_: sys.exit(3))")
    assert stop_process(proc, timeout=DEADLINE_S) == 3
    proc.stdout.close()


def test_a_process_ignoring_sigint_is_killed_after_the_timeout():
    proc = _child("import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)")
    assert stop_process(proc, timeout=0.5) is None
    assert proc.returncode == -signal.SIGKILL
    proc.stdout.close()


def test_a_process_that_has_ended_is_left_alone():
    proc = subprocess.Popen([sys.executable, "-c", "raise SystemExit(4)"])
    proc.wait(timeout=DEADLINE_S)
    assert stop_process(proc) is None
    assert proc.returncode == 4
