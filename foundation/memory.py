"""Memory freed inside the process given back to the system (glibc), so that it stops
counting in the resident size."""

from __future__ import annotations

import ctypes
import functools


@functools.cache
def _malloc_trim():  # noqa: ANN202
    return getattr(ctypes.CDLL(None), "malloc_trim", None)  # glibc only


def return_freed_memory() -> None:
    """Give back to the system the memory the process has freed but malloc still holds.

    glibc keeps what a thread frees in that thread's own arena, where only that arena's later
    allocations reuse it: after work done on several threads (the MCAP encoder, the recording,
    observability's chunks) tens of MB stay resident though nothing uses them, and the next
    stage's peak comes on top. ``malloc_trim(0)`` releases the free pages of every arena
    (milliseconds). Nothing happens where the C library has no such call.
    """
    trim = _malloc_trim()
    if trim is not None:
        trim(0)
