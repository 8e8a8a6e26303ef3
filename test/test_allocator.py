"""``allocator.keep_freed_memory``: freed multi-megabyte arrays are reused without page faults."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

# allocates and frees arrays of 1-12 MB, a few alive at a time (a detection's pattern), and
# prints the minor page faults of the repeated cycles and what keep_freed_memory returned
_CYCLES = r"""
import json, resource, sys
import numpy as np
from suture_perception import allocator
applied = allocator.keep_freed_memory() if sys.argv[1] == "keep" else None
sizes = np.random.default_rng(0).integers(1 << 20, 12 << 20, 60)
def cycle():
    alive = []
    for s in sizes:
        alive.append(np.ones(int(s), np.uint8))
        if len(alive) > 3:
            alive.pop(0)
cycle()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    cycle()
print(json.dumps({"applied": applied, "faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before}))
"""


def _run(mode: str, **env) -> dict:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", _CYCLES, mode], capture_output=True, text=True, check=True,
                         env={**clean, **env}, timeout=60)
    return json.loads(out.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_freed_arrays_are_reused_without_page_faults():
    system, kept = _run("system"), _run("keep")
    assert kept["applied"] is True
    assert system["faults"] > 1000                 # glibc's defaults hand the memory back and fault it in again
    assert kept["faults"] < 0.05 * system["faults"]


def test_the_users_own_malloc_tuning_wins():
    assert _run("keep", MALLOC_TRIM_THRESHOLD_="131072")["applied"] is False
    assert _run("keep", GLIBC_TUNABLES="glibc.malloc.trim_threshold=131072")["applied"] is False
