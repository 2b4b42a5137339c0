"""glibc malloc settings for training on the CPU.

A training step allocates and frees activations of tens of MB. By default glibc serves those with
fresh mmap'd pages (or trims its heap) and hands them back on free, so every step faults them in
again: on a 2-core AMD EPYC three quarters of the training's CPU time went to the kernel. Keeping
freed memory for reuse removes that (`keep_freed_memory`; measured in docs/bench/ab_colour_norm.md).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

#: mallopt parameters (glibc malloc.h)
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
#: settings: never trim the heap below 2 GiB - 1, grow it 1 GiB at a time, mmap only blocks of
#: 32 MiB and more (glibc's largest threshold); the heap keeps the training's peak (a few GB)
SETTINGS = ((M_TRIM_THRESHOLD, 2**31 - 1), (M_TOP_PAD, 2**30), (M_MMAP_THRESHOLD, 32 * 2**20))


def keep_freed_memory() -> bool:
    """Apply `SETTINGS` through glibc's mallopt; True when all took, False where there is no glibc
    (musl, macOS: nothing changes)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    ok = all(mallopt(param, value) == 1 for param, value in SETTINGS)
    if not ok:
        log.warning("mallopt refused a setting: training keeps glibc's default allocation")
    return ok
