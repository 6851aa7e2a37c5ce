"""The second thread of neuromap's in-process readers (the CSV parser, the DAT, EVT 2.0 and EVT 3.0
kernels), their block reads, how many cores they may use, and whether a file is in the page cache
(which decides how the AEDAT4 and DAT kernels read it: from its memory map, or in blocks)."""
from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Iterator, Optional

import numpy as np

from neuromap.machine import usable_cores


@contextlib.contextmanager
def second_thread(name: str) -> Iterator[Optional[ThreadPoolExecutor]]:
    """One worker thread (``neuromap-NAME``) where the process may use two cores, else None; it is
    waited for when the block ends, also when a reader's generator is closed half-way."""
    ex = ThreadPoolExecutor(1, thread_name_prefix=f"neuromap-{name}") if usable_cores() > 1 else None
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


def in_page_cache(path, samples: int = 8) -> bool:
    """Whether ``samples`` bytes spread over the file are in the page cache (``RWF_NOWAIT`` reads).
    Why: a file in the cache is read fastest from its memory map (no copy), one on disk in blocks
    read ahead by a thread (a fault at a time on a map waits for the disk; a truncated file gives
    a short read, not SIGBUS)."""
    flag = getattr(os, "RWF_NOWAIT", None)
    if flag is None:
        return False
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        size = os.fstat(fd).st_size
        buf = bytearray(1)
        for i in range(samples):
            if os.preadv(fd, [buf], size * i // samples, flag) != 1:
                return False
        return True
    except OSError:      # BlockingIOError: not in the cache
        return False
    finally:
        os.close(fd)
