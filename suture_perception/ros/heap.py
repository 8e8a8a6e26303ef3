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


"""The C heap of a process that receives large messages of varying sizes (glibc only).

glibc serves an allocation of at least ``M_MMAP_THRESHOLD`` bytes with its own ``mmap`` and
unmaps it on ``free``, so the memory goes back to the system at once. Its default threshold is
dynamic: each time such a block is freed the threshold rises to that block's size (up to
32 MiB), so from then on image-sized buffers (the DDS layer's copy, the deserialised message,
the decoded image) come from the heap, and a heap whose free space is cut up by blocks of
other sizes keeps it. Over DDS, a stream of images of changing sizes then grows the node's RSS
by hundreds of MB (benchmarks/fuzz_node.py). A fixed threshold (``mallopt``) turns the dynamic
rule off: blocks of image size are unmapped when freed (``node.malloc_mmap_threshold``).
"""
from __future__ import annotations

import ctypes
import platform

M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter number (malloc.h)
MAX_MMAP_THRESHOLD = 32 * 1024 * 1024  # glibc's largest accepted value on 64-bit systems


def set_mmap_threshold(nbytes: int) -> bool:
    """Fix glibc's mmap threshold at ``nbytes`` (0: leave glibc's dynamic threshold). True when set;
    False on another C library or when glibc refuses the value."""
    if nbytes <= 0 or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, ctypes.c_int(int(nbytes))))
