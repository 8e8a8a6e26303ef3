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

"""ros.heap: a fixed glibc mmap threshold gives freed image-sized buffers back to the system."""
import platform
import subprocess
import sys

import pytest

from suture_perception.ros import heap

GLIBC = platform.libc_ver()[0] == "glibc"

# Buffers of changing sizes (2-8 MB, like images of a hostile stream) with a small block kept
# between them, then all freed: RssAnon growth (MiB) from before the buffers to after the free.
CHILD = """
import sys
import numpy as np
from suture_perception.ros import heap

def anon():
    return int(open("/proc/self/status").read().split("RssAnon:")[1].split()[0]) / 1024

if sys.argv[1] != "0":
    assert heap.set_mmap_threshold(int(sys.argv[1]))
rng = np.random.default_rng(0)
np.ones(8 << 20, np.uint8)  # one large block freed: glibc's dynamic threshold rises to 8 MB
before = anon()
kept, small = [], []
for _ in range(40):
    kept.append(np.ones(int(rng.integers(2 << 20, 8 << 20)), np.uint8))
    small.append(np.ones(1000, np.uint8))
del kept
print(anon() - before)
"""


def _growth(threshold: int) -> float:
    out = subprocess.run([sys.executable, "-c", CHILD, str(threshold)], capture_output=True, text=True, check=True)
    return float(out.stdout)


@pytest.mark.skipif(not GLIBC, reason="glibc only")
def test_a_fixed_mmap_threshold_returns_freed_buffers():
    assert _growth(0) > 100.0  # glibc's dynamic rule: the ~200 MB stay in the heap behind the small blocks
    assert _growth(1 << 20) < 20.0


def test_zero_leaves_the_allocator_alone():
    assert heap.set_mmap_threshold(0) is False
