"""glibc allocator setting for the processes that run ``detect`` frame after frame.

A stereo detection allocates and frees arrays of one to a few megabytes (grey channels, darkness
ratios, upsampled band masks). With glibc's default, adaptive thresholds a freed block of that size
is often handed back to the kernel (``munmap``, or a trim of the heap top), and the next frame's
arrays page-fault the same memory in again: about a thousand minor faults per stereo pair, each
page zeroed by the kernel (``benchmarks/bench_stereo.py --system-malloc`` measures the cost).
``keep_freed_memory`` raises the mmap threshold above any per-frame array and the trim threshold
above a frame's working set, so freed memory is reused in-process. The resident set then stays at
the peak of one detection instead of shrinking and growing with every frame; it does not grow
beyond that peak.

The node, the CLI and the benchmarks call it at start. A user's own ``MALLOC_MMAP_THRESHOLD_``,
``MALLOC_TRIM_THRESHOLD_`` or ``GLIBC_TUNABLES=glibc.malloc...`` win; other C libraries are left alone.
A process-wide setting, so the pure core never calls it: a library must not retune its host.
"""
from __future__ import annotations

import ctypes
import os

_M_TRIM_THRESHOLD = -1  # mallopt parameter numbers, glibc's malloc.h
_M_MMAP_THRESHOLD = -3
_USER_TUNABLES = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")

MMAP_THRESHOLD = 64 << 20   # bytes: a 4K bgr frame is 25 MB, its float32 darkness 33 MB
TRIM_THRESHOLD = 256 << 20  # bytes of free heap top kept before returning memory to the kernel


def keep_freed_memory(mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD) -> bool:
    """Set glibc's mmap and trim thresholds (``mallopt``); True if both were set.

    False, changing nothing, when the environment already tunes glibc's malloc or the C library
    has no ``mallopt`` (musl, macOS)."""
    if any(k in os.environ for k in _USER_TUNABLES) or "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) and mallopt(_M_TRIM_THRESHOLD, int(trim_threshold)))
