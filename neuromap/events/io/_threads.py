"""The second thread of neuromap's in-process readers (the CSV parser, the EVT 2.0 and EVT 3.0
kernels), their block reads, how many cores they may use, and whether a file is in the page cache
(which decides how some readers read it: the AEDAT4 kernel, DAT's stripes)."""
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
    Why: a file read from disk is bound by the disk, and two decoders reading two places of it
    were slower than one (measured, 20 M-event DAT file not in the cache: 6.7-8.5 ms per million
    events striped against 5.8-6.3 with one decoder; EVT 2.0 4.5-5.7 against 5.1-5.9)."""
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
