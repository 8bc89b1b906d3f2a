"""Freed memory given back to the system (:mod:`foundation.memory`)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from foundation import memory

STATM = Path("/proc/self/statm")


def _resident_mb() -> float:
    return int(STATM.read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@pytest.mark.skipif(
    memory._malloc_trim() is None or not STATM.exists(), reason="needs glibc and /proc"
)
def test_memory_a_thread_freed_leaves_the_resident_size() -> None:
    # 200 MB in blocks below malloc's mmap threshold, made and freed on a thread of its own
    # (its own arena), the last block kept so that the arena cannot shrink from its top
    kept: list[bytearray] = []

    def work() -> None:
        blocks = [bytearray(100_000) for _ in range(2000)]
        for b in blocks:
            b[::4096] = b"\1" * len(b[::4096])  # touch every page
        kept.append(blocks[-1])
        del blocks

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    held = _resident_mb()
    memory.return_freed_memory()
    assert held - _resident_mb() > 150
