r"""Prophesee EVT 3.0 decoded by a numba kernel in neuromap's own process.

EVT 3.0 is a stream of little-endian 16-bit words, the type in the top four bits. The decoder
keeps a state: the time base :math:`b` (from EVT_TIME_HIGH), the current time :math:`\tau`, the
row :math:`y`, the vector base :math:`x_b` and polarity :math:`p_b`, and the count :math:`L` of
24-bit time loops. With :math:`v` a word's low 12 bits:

.. math::

    \begin{aligned}
    \texttt{0x8 TIME\_HIGH}:&\ b' = 2^{12} v + 2^{24} L;\ \text{if } b > b' \text{ and }
        b - b' \ge (2^{24} - 2^{12}) - 10 \cdot 2^{12}:\ b' \mathrel{+}= 2^{24},\ L \mathrel{+}= 1;
        \quad b = \tau = b' \\
    \texttt{0x6 TIME\_LOW}:&\ \tau = b + v \\
    \texttt{0x0 ADDR\_Y}:&\ y = v \bmod 2^{11} \\
    \texttt{0x3 VECT\_BASE\_X}:&\ x_b = v \bmod 2^{11},\ p_b = \lfloor v / 2^{11} \rfloor \\
    \texttt{0x2 ADDR\_X}:&\ \text{event } (t = \tau,\ x = v \bmod 2^{11},\ y,\ p = \lfloor v / 2^{11} \rfloor) \\
    \texttt{0x4 VECT\_12 / 0x5 VECT\_8}:&\ \text{an event } (\tau, (x_b + k) \bmod 2^{16}, y, p_b)
        \text{ for each set bit } k \text{ of the low 12 / 8 bits};\
        x_b = (x_b + 12 \text{ or } 8) \bmod 2^{16}
    \end{aligned}

Words before the first TIME_HIGH are skipped, and every other type (EXT_TRIGGER, OTHERS,
CONTINUED_4/12, reserved) is skipped. That is Prophesee's decoder (OpenEB's
``metavision_evt3_raw_file_decoder``) as the ``evt3`` package restates it; the tests decode
random word streams with both and require the same events (``tests/test_io_evt3_kernel.py``).

Why not ``evt3`` itself in the sandboxed decoder process: it decodes 55-70 M events/s on this
project's 2-core machine (15 ns an event), and the parent then packed its columns; this kernel
decodes 1.8-1.9x as fast on one core (20 M events of the reading benchmark: 120-130 ms against
220-245 ms for ``evt3.decode_file_batches``, side by side, 2026-12-25). It runs in neuromap's
process because there is no foreign code to isolate: it reads only the words of its block and
writes at most 12 records past a chunk's ``n`` (the chunk has room for them), whatever the
words say, and it ends after one pass over the block.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Union

import numpy as np

from neuromap.events import EVENT_DTYPE, copy_events
from neuromap.events.io import _buffers
from neuromap.events.io._lend import Batch, checked_batch
from neuromap.events.io._threads import read_block, second_thread

#: Bytes read per block (even: whole words).
BLOCK_BYTES = 8 << 20
#: Records a vector word may write past the chunk's end (a VECT_12 word with 12 bits set).
SPILL = 12

#: The decoder's state (an int64 array carried from block to block), then the check since the
#: chunk began: the largest x written, the largest row set (ADDR_Y), the largest step back in
#: time (TIME_LOW, TIME_HIGH; 0 when time never went back). Rows and time steps are taken where
#: they are set, which costs less than at every event and is stricter: a row set and not used, or
#: time going back and forward again between two events, fails the check, and the registry then
#: checks that chunk itself.
STARTED, TIME_BASE, TIME, LOOPS, Y, BASE_X, POL, MAX_X, MAX_Y, MAX_DROP = range(10)

_KERNEL: list = []


def kernel():
    """The numba kernel ``decode(words, pos, out, fill, n, state) -> (pos, fill)``: decode
    ``words[pos:]`` into ``out`` (EVENT_DTYPE records read as int64 pairs: t, then
    x | y << 16 | p << 32), from record ``fill`` until ``n`` records are written (at most
    :data:`SPILL` - 1 more: ``out`` holds ``n + SPILL``) or the words end; the state's last
    four entries follow the records written (the check of :func:`chunks`, done while they are in
    registers: 15 % of the read, against a pass of the registry's check afterwards)."""
    if not _KERNEL:
        import numba as nb

        @nb.njit(cache=True, nogil=True, boundscheck=False)
        def decode(words, pos, out, fill, n, st):  # pragma: no cover - compiled
            end = words.shape[0]
            started, tb, cur, loops = st[0], st[1], st[2], st[3]
            y, bx, pol = st[4], st[5], st[6]
            mx, my, drop = st[7], st[8], st[9]
            i = pos
            while i < end and started == 0:
                w = np.int64(words[i])
                i += 1
                if (w >> 12) == 8:
                    tb = (w & 0xFFF) << 12
                    cur = tb
                    started = 1
            while i < end and fill < n:
                w = np.int64(words[i])
                i += 1
                typ = w >> 12
                if typ == 2:                      # ADDR_X: one event
                    x = w & 0x7FF
                    out[2 * fill] = cur
                    out[2 * fill + 1] = x | (y << 16) | (((w >> 11) & 1) << 32)
                    fill += 1
                    mx = max(mx, x)
                elif typ == 0:                    # ADDR_Y
                    y = w & 0x7FF
                    my = max(my, y)
                elif typ == 6:                    # TIME_LOW
                    t = tb + (w & 0xFFF)
                    drop = max(drop, cur - t)
                    cur = t
                elif typ == 4 or typ == 5:        # VECT_12 / VECT_8
                    count = 12 if typ == 4 else 8
                    valid = w & (0xFFF if typ == 4 else 0xFF)
                    if valid:
                        rest = (y << 16) | (pol << 32)
                        while valid:
                            k = 0
                            v = valid
                            while (v & 1) == 0:
                                v >>= 1
                                k += 1
                            x = (bx + k) & 0xFFFF
                            out[2 * fill] = cur
                            out[2 * fill + 1] = rest | x
                            fill += 1
                            mx = max(mx, x)
                            valid &= valid - 1
                    bx = (bx + count) & 0xFFFF
                elif typ == 3:                    # VECT_BASE_X
                    bx = w & 0x7FF
                    pol = (w >> 11) & 1
                elif typ == 8:                    # TIME_HIGH, with the 24-bit loop
                    nb_ = ((w & 0xFFF) << 12) + loops * 16777216
                    if tb > nb_ and tb - nb_ >= 16773120 - 40960:
                        nb_ += 16777216
                        loops += 1
                    drop = max(drop, cur - nb_)
                    tb = nb_
                    cur = tb
            st[0], st[1], st[2], st[3] = started, tb, cur, loops
            st[4], st[5], st[6] = y, bx, pol
            st[7], st[8], st[9] = mx, my, drop
            return i, fill

        _KERNEL.append(decode)
    return _KERNEL[0]


def decode_words(words: np.ndarray) -> np.ndarray:
    """All events of EVT 3.0 ``words`` (uint16, the data after the header) as EVENT_DTYPE, unchecked:
    the kernel's plain reading, for tests and tools."""
    k = kernel()
    st = np.zeros(10, np.int64)
    parts, pos = [], 0
    words = np.ascontiguousarray(words, dtype="<u2")
    while True:
        out = np.empty(max(len(words), 1) + SPILL, EVENT_DTYPE)
        pos, fill = k(words, pos, out.view(np.int64), 0, len(out) - SPILL, st)
        parts.append(out[:fill])
        if pos >= len(words):
            return np.concatenate(parts) if len(parts) > 1 else parts[0]


def _restart(st: np.ndarray, spill: np.ndarray) -> None:
    """Begin a chunk's check with the records ``spill`` it starts with (a vector word's last ones,
    all at one time and row)."""
    st[MAX_X] = int(spill["x"].max()) if len(spill) else 0
    st[MAX_Y] = int(spill["y"][0]) if len(spill) else 0
    st[MAX_DROP] = 0


def chunks(path: Path, body: int, n: int, sensor) -> Iterator[Union[np.ndarray, Batch]]:
    """The events of the EVT 3.0 data of ``path`` from byte ``body`` on (whole words: the caller
    checked), ``n`` at a time (the last chunk shorter): a full chunk whose records the kernel found
    sorted and inside ``sensor()`` (W, H) comes as a :class:`~neuromap.events.io._lend.Batch`
    marked checked (the registry then looks only at its first and last timestamps), any other as
    an EVENT_DTYPE array the registry validates. A second thread reads the next block meanwhile.
    Memory: two blocks and a few chunks."""
    decode = kernel()
    st = np.zeros(10, np.int64)
    pool = _buffers.ChunkPool(n + SPILL)
    bufs = [_buffers.empty(BLOCK_BYTES // 2, "<u2") for _ in "ab"]   # the block decoded, the next one read
    out, fill = pool.take(), 0
    with second_thread("evt3") as ex, open(path, "rb", buffering=0) as f:
        f.seek(body)
        got = read_block(f, bufs[0])
        while got:
            ahead = ex.submit(read_block, f, bufs[1]) if ex is not None else None
            try:
                words = bufs[0][:got // 2]
                pos = 0
                while pos < len(words):
                    pos, fill = decode(words, pos, out.view(np.int64), fill, n, st)
                    if fill < n:
                        continue
                    nxt = pool.take()
                    copy_events(nxt[:fill - n], out[n:fill])      # a vector word's spill
                    W, H = sensor()
                    # (the check counted the spill's records too, which are the next chunk's: strict)
                    ok = st[MAX_DROP] == 0 and st[MAX_X] < W and st[MAX_Y] < H
                    item = checked_batch(out[:n], W, H) if ok else out[:n]
                    _restart(st, nxt[:fill - n])
                    out, fill = nxt, fill - n
                    yield item
                    del item
            finally:
                nxt_got = ahead.result() if ahead is not None else None
            got = nxt_got if ahead is not None else read_block(f, bufs[1])
            bufs.reverse()
        words = None
    _buffers.recycle(bufs)
    if fill:
        yield out[:fill]
