"""A batch job's memory: one run's peak, not the sum of its runs' (workflow batch steps)."""

from __future__ import annotations


def return_freed_memory() -> None:
    """Large blocks straight from and back to the OS (glibc's mmap threshold fixed at 128
    KiB). A batch runs one recorded run after the other; by default glibc raises the
    threshold when a large block is freed, so the next run's arrays come from a heap that
    never shrinks, and a batch's peak grew with its runs (3 runs of 20 s: 198 MB against
    177 MB for one; with this, 181 MB). Allocation only: no value changes. No-op off glibc."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(-3, 128 * 1024)  # M_MMAP_THRESHOLD (malloc.h)
    except (OSError, AttributeError):
        pass
