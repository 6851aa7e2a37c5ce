r"""Prophesee DAT decoded by a numba kernel in neuromap's own process.

After its ``%`` header lines and two bytes (event type and size: 8-byte CD events), a DAT file is
a stream of little-endian 64-bit words :math:`w`, one event each. With :math:`l = w \bmod 2^{32}`
(the 32-bit timestamp) and :math:`u = \lfloor w / 2^{32} \rfloor`, and :math:`o` the count of
timestamp overflows so far (0 at the start, :math:`l_{-1} = 0`):

.. math::

    o_i = o_{i-1} + [\, l_i < l_{i-1} \,],\qquad
    t_i = 2^{32} o_i + l_i,\quad x_i = u_i \bmod 2^{14},\quad
    y_i = \lfloor u_i / 2^{14} \rfloor \bmod 2^{14},\quad p_i = \lfloor u_i / 2^{28} \rfloor \bmod 2^{4}

That is expelliarmus 1.1's ``read_dat`` (its C source, line for line); the tests decode random
words with both and require the same events (``tests/test_io_dat_kernel.py``). The records are
checked as they are written: the bitwise or of :math:`(W - 1 - x) \mid (H - 1 - y) \mid (1 - p)
\mid (g - 1 - (t_i - t_{i-1}))` over a chunk is negative exactly when a record lies outside the
sensor, has a polarity other than 0/1, or follows the one before it by :math:`g = 2^{31}` us or
more (a gap the 32-bit timestamps cannot tell from a wrap; the reader's ``max_gap_us``).

Why not expelliarmus in the sandboxed decoder process, as before: it decodes on one core, and
the parent waited on its shared-memory slots; with two decoders in stripes it was 0.88-0.98 of
expelliarmus' time cold and 1.02-1.29 warm (benchmarks/README.md). Nothing foreign runs here: the
kernel reads only the words of its block and writes one record per word into a chunk counted for
it, so there is nothing to isolate. A second thread reads the next block meanwhile.
"""
from __future__ import annotations

import mmap
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterator, Union

import numpy as np

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.io import _buffers
from neuromap.events.io._lend import Batch, checked_batch
from neuromap.events.io._threads import in_page_cache, read_block, usable_cores

#: Bytes read per block (whole 8-byte words), for a file not in the page cache.
BLOCK_BYTES = 8 << 20
#: A file in the page cache of at least this many bytes is decoded from its memory map.
MAP_BYTES = 16 << 20
#: Runs of at least this many words are decoded in two halves at once (on two or more cores).
SPLIT_WORDS = 1 << 16
#: The decoder's state (an int64 array): overflows so far, the last 32-bit timestamp, the last t
#: (-1 before the first record), and the check since the chunk began.
OVERFLOWS, LAST_LOW, LAST_T, CHECK = range(4)

_KERNEL: list = []


def kernel():
    """The numba kernel ``decode(words, out, at, st, W, H, gap)``: the events of ``words`` (uint64)
    into ``out`` (EVENT_DTYPE records read as int64 pairs: t, then x | y << 16 | p << 32) from
    record ``at`` on, the state ``st`` (:data:`OVERFLOWS` ...) carried on and its check
    (:data:`CHECK`) following the records."""
    if not _KERNEL:
        import numba as nb

        @nb.njit(cache=True, nogil=True, boundscheck=False)
        def decode(words, out, at, st, W, H, gap):  # pragma: no cover - compiled
            o, low, last, acc = st[0], st[1], st[2], st[3]
            wm, hm, gm = W - 1, H - 1, gap - 1
            for i in range(words.shape[0]):
                w = np.int64(words[i])
                lo = w & 0xFFFFFFFF
                if lo < low:
                    o += 1
                low = lo
                t = (o << 32) | lo
                if last < 0:      # (the first record of the file, or of a second half: no step before it)
                    last = t
                x = (w >> 32) & 0x3FFF
                y = (w >> 46) & 0x3FFF
                p = (w >> 60) & 0xF
                j = at + i
                out[2 * j] = t
                out[2 * j + 1] = x | (y << 16) | (p << 32)
                acc |= (wm - x) | (hm - y) | (1 - p) | (gm - (t - last))
                last = t
            st[0], st[1], st[2], st[3] = o, low, last, acc

        _KERNEL.append(decode)
    return _KERNEL[0]


def decode_words(words: np.ndarray) -> np.ndarray:
    """The events of DAT ``words`` (uint64, the data after the header and its two bytes) as
    EVENT_DTYPE, unchecked: the kernel's plain reading, for tests."""
    words = np.ascontiguousarray(words, dtype="<u8")
    out = np.empty(len(words), EVENT_DTYPE)
    st = np.array([0, 0, -1, 0], np.int64)
    kernel()(words, out.view(np.int64), 0, st, 1 << 14, 1 << 14, 1 << 62)
    return out


def _decode(decode, words, out: np.ndarray, st: np.ndarray, W: int, H: int, gap: int, ex) -> None:
    """``words`` into ``out`` (as many records), carrying the state ``st``; a long run in two
    halves at once, the second in ``ex`` (None: one pass). The second half starts from the
    32-bit timestamp before it and the overflows at the run's start; where the first half had an
    overflow, its t are shifted by the overflows it missed (:math:`2^{32}` each) afterwards, and
    the step where the halves meet is checked here."""
    m = len(words)
    o64 = out.view(np.int64)
    if ex is None or m < SPLIT_WORDS:
        decode(words, o64, 0, st, W, H, gap)
        return
    mid = m // 2
    o0 = int(st[OVERFLOWS])
    st2 = np.array([o0, int(words[mid - 1]) & 0xFFFFFFFF, -1, 0], np.int64)
    second = ex.submit(decode, words[mid:], o64, mid, st2, W, H, gap)
    try:
        decode(words[:mid], o64, 0, st, W, H, gap)
    finally:
        second.result()
    missed = int(st[OVERFLOWS]) - o0
    if missed:
        out["t"][mid:] += missed << 32
        st2[OVERFLOWS] += missed
        st2[LAST_T] += missed << 32
    step = int(out["t"][mid]) - int(st[LAST_T])
    st[CHECK] |= st2[CHECK] | ((gap - 1) - step)
    st[OVERFLOWS], st[LAST_LOW], st[LAST_T] = st2[OVERFLOWS], st2[LAST_LOW], st2[LAST_T]


def chunks(path: Path, start: int, n: int, sensor, max_gap: int) -> Iterator[Union[np.ndarray, Batch]]:
    """The events of the DAT data of ``path`` from byte ``start`` on (after the header and its two
    bytes; whole words: the caller checked), ``n`` at a time (the last chunk shorter): a full chunk
    the kernel found inside ``sensor()`` (W, H), with polarities 0/1 and no step of ``max_gap`` us
    or more, comes as a checked :class:`~neuromap.events.io._lend.Batch`, any other as an
    EVENT_DTYPE array the registry validates (and refuses, naming the event).

    A file in the page cache (:data:`MAP_BYTES` or more) is decoded from its memory map, any other
    read in blocks, the next one by a thread while this one is decoded; each chunk's words in two
    halves at once where two cores may be used (:func:`_decode`). Memory: two blocks (or the map's
    pages) and a few chunks."""
    decode = kernel()
    W, H = sensor()
    st = np.array([0, 0, -1, 0], np.int64)
    pool = _buffers.ChunkPool(n)
    bufs: list = []
    split = usable_cores() > 1
    mapped = words = None
    with ThreadPoolExecutor(2 if split else 1, thread_name_prefix="neuromap-dat") as ex, \
            open(path, "rb", buffering=0) as f:
        half = ex if split else None

        cur = [pool.take(), 0]        # the chunk being filled, and its records

        def emit(words):
            """``words`` into the chunks, yielding each one filled."""
            pos = 0
            while pos < len(words):
                out, fill = cur
                k = min(n - fill, len(words) - pos)
                _decode(decode, words[pos:pos + k], out[fill:fill + k], st, W, H, max_gap, half)
                pos += k
                cur[1] = fill = fill + k
                if fill == n:
                    ok = st[CHECK] >= 0
                    st[CHECK] = 0
                    cur[:] = [pool.take(), 0]
                    yield checked_batch(out, W, H, max_gap) if ok else out
                    del out

        size = os.fstat(f.fileno()).st_size
        try:
            if size - start >= MAP_BYTES and in_page_cache(path):
                mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                words = np.frombuffer(mapped, "<u8", count=(size - start) // 8, offset=start)
                yield from emit(words)
            else:
                bufs = [_buffers.empty(BLOCK_BYTES // 8, "<u8") for _ in "ab"]   # the block decoded, the next read
                f.seek(start)
                got = read_block(f, bufs[0])
                while got:
                    if got % 8:
                        raise UserError(f"{path}: truncated DAT file (it changed while it was read: the "
                                        f"data ends inside an 8-byte event)")
                    ahead = ex.submit(read_block, f, bufs[1])
                    try:
                        words = bufs[0][:got // 8]
                        yield from emit(words)
                    finally:
                        got = ahead.result()
                    bufs.reverse()
        finally:
            words = None
            if mapped is not None:
                mapped.close()
    _buffers.recycle(bufs)
    if cur[1]:
        yield cur[0][:cur[1]]
