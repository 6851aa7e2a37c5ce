"""The second thread of neuromap's in-process readers (the CSV parser, the EVT 2.0 and EVT 3.0
kernels), and their block reads."""
from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Iterator, Optional

import numpy as np


def usable_cores() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@contextlib.contextmanager
def second_thread(name: str, threads: int = 1) -> Iterator[Optional[ThreadPoolExecutor]]:
    """``threads`` worker threads (``neuromap-NAME``) where the process may use two cores, else
    None; they are waited for when the block ends, also when a reader's generator is closed
    half-way."""
    ex = ThreadPoolExecutor(threads, thread_name_prefix=f"neuromap-{name}") if usable_cores() > 1 else None
    try:
        yield ex
    finally:
        if ex is not None:
            ex.shutdown(wait=True)


def read_block(f, buf: np.ndarray) -> int:
    """Read the next block of ``f`` (from its position) into ``buf``: bytes read. No
    ``posix_fadvise(WILLNEED)`` for the block after it: from the virtual disk that made the cold
    read of the benchmark's 81 MB EVT 2.0 file 85-91 ms against 51-64 ms with the kernel's own
    read-ahead (expelliarmus alone: 59-73 ms), side by side, 2026-12-25."""
    return f.readinto(memoryview(buf).cast("B"))
