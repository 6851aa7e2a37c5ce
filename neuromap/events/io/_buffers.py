"""The readers' large buffers, reused: output chunks (:class:`ChunkPool`) and block buffers
(:func:`empty`), also from one read to the next in a process (:func:`recycle`).

A fresh array of megabytes costs the first touch of every page: the kernel zeroes it, and for
numpy's large arrays (which ask for transparent huge pages) it may first compact memory to find
2 MiB pages. Measured on the reading benchmark's 81 MB EVT 2.0 file, read again and again in one
process, 2026-12-25: each read took 76 MB of fresh pages (19,500 faults without huge pages, 3,150
with), and one read in four spent 80-120 ms in the kernel instead of 25-45, taking 130-165 ms
instead of 63-72. So a reader's buffers, when it is done with them, go to a list of spares
(at most :data:`SPARE_BYTES` in all, and a sixteenth of the memory budget, ``--max-memory``; the
oldest given up first) that the next read takes from.
Only an array nothing else holds is kept (CPython's reference count says so), and only owning
arrays: a chunk handed to a consumer is reused only once the consumer dropped it and every
view of it.
"""
from __future__ import annotations

import sys
import threading

import numpy as np

from neuromap import memory
from neuromap.events import EVENT_DTYPE

#: Spare buffers kept between reads, in all (bytes).
SPARE_BYTES = 128 << 20

_spares: list[np.ndarray] = []
_lock = threading.RLock()   # (re-entrant: a pool's __del__ may run in a collection inside a lock)


def empty(shape, dtype) -> np.ndarray:
    """An owning array like ``np.empty(shape, dtype)``: a spare of that shape and dtype where one
    is kept, else a new one."""
    dtype = np.dtype(dtype)
    shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
    with _lock:
        for i in range(len(_spares) - 1, -1, -1):
            a = _spares[i]
            if a.shape == shape and a.dtype == dtype:
                return _spares.pop(i)
    return np.empty(shape, dtype)


def recycle(arrays: list) -> None:
    """Keep those of ``arrays`` (a list) that nothing but the list holds, as spares for
    :func:`empty`; the list is emptied."""
    keep = []
    for i in range(len(arrays)):
        a = arrays[i]
        # references: the list, ``a``, getrefcount's argument
        if a.base is None and a.nbytes >= (1 << 20) and sys.getrefcount(a) <= 3:
            keep.append(a)
        del a
    arrays.clear()
    if not keep:
        return
    cap = min(SPARE_BYTES, memory.limit() // 16)
    with _lock:
        _spares.extend(keep)
        total = sum(a.nbytes for a in _spares)
        while total > cap and _spares:
            total -= _spares.pop(0).nbytes


class ChunkPool:
    """Output chunks of ``n`` EVENT_DTYPE events, reused once nobody else holds them.

    :meth:`take` returns one of the last :data:`KEEP` chunks it handed out whose only remaining
    reference is the pool's own (the caller dropped it, and every view of it: CPython's reference
    count says so), else a spare (:func:`empty`) or a new array. A caller that keeps its chunks
    (:func:`~neuromap.events.io.read_recording`) gets a new array every time. Used for the chunks
    the registry packs columns into and those the CSV parser and neuromap's kernels fill (``KEEP``
    may be set per pool: the EVT 2.0 reader takes a block's chunks at once). When the pool goes
    (its read ended), the chunks nobody holds become spares for the next read (:func:`recycle`)."""

    KEEP = 3

    def __init__(self, n: int):
        self.n = int(n)
        self.chunks: list[np.ndarray] = []

    def take(self) -> np.ndarray:
        for c in self.chunks:
            if sys.getrefcount(c) <= 3:   # the list's reference, the loop variable, the argument
                return c
        c = empty(self.n, EVENT_DTYPE)
        if len(self.chunks) >= self.KEEP:
            self.chunks.pop(0)
        self.chunks.append(c)
        return c

    def __del__(self):
        try:
            recycle(self.chunks)
        except Exception:  # pragma: no cover - interpreter shutdown
            pass
