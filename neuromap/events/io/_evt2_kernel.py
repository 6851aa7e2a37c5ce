r"""Prophesee EVT 2.0 decoded by a numba kernel in neuromap's own process, on two cores.

EVT 2.0 is a stream of little-endian 32-bit words :math:`w`, the type :math:`w \gg 28` in the top
four bits, with the time high :math:`h` (initially 0) as the decoder's only state:

.. math::

    \begin{aligned}
    \texttt{0x0 CD\_OFF / 0x1 CD\_ON}:&\ \text{event } \big(t = 64 h + (w \gg 22 \bmod 2^6),\
        x = w \gg 11 \bmod 2^{11},\ y = w \bmod 2^{11},\ p = w \gg 28\big) \\
    \texttt{0x8 EVT\_TIME\_HIGH}:&\ h = w \bmod 2^{28} \\
    \texttt{0xA EXT\_TRIGGER, 0xE OTHERS, 0xF CONTINUED}:&\ \text{skipped}
    \end{aligned}

and any other type is an error (the file is damaged). That is expelliarmus 1.1's ``read_evt2``
(its C source, word for word); the tests decode random word streams with both and require the same
events and the same refusals (``tests/test_io_evt2_kernel.py``).

Why not expelliarmus in the sandboxed decoder process (as DAT still is): it decodes on one core,
and on top of it neuromap checked every record and, to use both cores, had two decoder processes
each scan the other's stripes: 1.8-2.3x expelliarmus' CPU time, and within 1.25x of its wall time
only while nothing else ran (benchmarks/README.md). Here each block of the file (two chunks of words,
8 MB at most) is decoded
in two parts at once, both straight into the output chunks: its event words are counted first
(0.2 ns a word), so the second part knows where its first event goes, and it starts with the last
time high before it (found by scanning back: one word in 64 of a sensor's stream is one). The
second thread then reads the next block, and the parts' sizes follow the two threads' speeds
(:func:`_share`). The kernel checks the records while it writes them. No foreign code runs: the
kernel reads only its block's words and writes at most one record per word into chunks counted
for them, so there is nothing to isolate.
"""
from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Iterator, Union

import numpy as np

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.io import _buffers
from neuromap.events.io._lend import Batch, checked_batch
from neuromap.events.io._threads import read_block, second_thread

#: Bytes read per block at most (whole words).
BLOCK_BYTES = 16 << 20
#: Blocks of at least this many words are decoded in two parts at once (on two or more cores).
SPLIT_MIN_WORDS = 1 << 16
#: The first block's share of words for the first thread (the next ones': :func:`_share`; on the
#: reading benchmark's file it settles near 0.6).
FIRST_SHARE = 0.55

#: The decoder's state (an int64 array): the time high, the last t, and the check since the chunk
#: began: the bitwise or of (W - 1 - x) | (H - 1 - y) | (t - t_before) over its records, negative
#: exactly when one of them is outside the sensor or earlier than the record before it. (One or
#: a record instead of three max-reductions: 14 % less time for the kernel, measured side by side.)
TIME_HIGH, LAST_T, CHECK = range(3)
#: status codes the kernel returns
OK, BAD_WORD = 0, 2

_KERNEL: list = []


def kernel():
    """The numba kernels ``(decode, count)``: ``decode(words, pos, end, out, fill, stop, state)
    -> (pos, fill, status)`` decodes ``words[pos:end]`` into ``out`` (EVENT_DTYPE records read as
    int64 pairs: t, then x | y << 16 | p << 32) from record ``fill`` until record ``stop`` is
    reached or the words end (status OK), or up to a word of no EVT 2.0 type (status BAD_WORD,
    ``pos`` its index), the state's check (:data:`CHECK`, against a sensor of ``W`` x ``H``)
    following the records it writes; ``count(words, lo, hi)`` is the number of event words
    (types 0, 1) in ``words[lo:hi]``."""
    if not _KERNEL:
        import numba as nb

        @nb.njit(cache=True, nogil=True, boundscheck=False)
        def decode_from(words, out, fill, stop, st, W, H):  # pragma: no cover - compiled
            # (a loop over range(len) from 0: numba then leaves out the negative-index checks,
            # 10 % faster than a while loop from pos)
            th, last, acc = st[0], st[1], st[2]
            wm, hm = W - 1, H - 1
            m = words.shape[0]
            room = stop - fill
            used, status, k = m, 0, 0
            for i in range(m):
                if k == room:
                    used = i
                    break
                w = np.int64(words[i])
                typ = w >> 28
                if typ <= 1:
                    t = (th << 6) | ((w >> 22) & 0x3F)
                    x = (w >> 11) & 0x7FF
                    y = w & 0x7FF
                    j = fill + k
                    out[2 * j] = t
                    out[2 * j + 1] = x | (y << 16) | (typ << 32)
                    k += 1
                    acc |= (wm - x) | (hm - y) | (t - last)
                    last = t
                elif typ == 8:
                    th = w & 0xFFFFFFF
                elif typ != 10 and typ != 14 and typ != 15:
                    status = 2
                    used = i
                    break
            st[0], st[1], st[2] = th, last, acc
            return used, fill + k, status

        def decode(words, pos, end, out, fill, stop, st, W=2048, H=2048):
            used, fill, status = decode_from(words[pos:end], out, fill, stop, st, W, H)
            return pos + used, fill, status

        @nb.njit(cache=True, nogil=True)
        def count_in(words):  # pragma: no cover - compiled
            k = 0
            for i in range(words.shape[0]):
                k += np.int64(words[i] < np.uint32(0x20000000))
            return k

        def count(words, lo, hi):
            return count_in(words[lo:hi])

        _KERNEL.append((decode, count))
    return _KERNEL[0]


def time_high_before(words: np.ndarray, i: int, lo: int, th: int) -> int:
    """The last time high set in ``words[lo:i]``, else ``th`` (the one in force at ``lo``)."""
    j = i - 1
    while j >= lo:
        k = max(lo, j - 4095)
        hit = np.flatnonzero((words[k:j + 1] >> np.uint32(28)) == np.uint32(8))
        if hit.size:
            return int(words[k + hit[-1]] & np.uint32(0xFFFFFFF))
        j = k - 1
    return th


def decode_words(words: np.ndarray) -> tuple[np.ndarray, int]:
    """``(events, index of the first word of no EVT 2.0 type or len(words))`` of ``words``
    (uint32, the data after the header), unchecked: the kernel's plain reading, for tests."""
    words = np.ascontiguousarray(words, dtype="<u4")
    out = np.empty(max(len(words), 1), EVENT_DTYPE)
    st = np.zeros(3, np.int64)
    pos, fill, status = kernel()[0](words, 0, len(words), out.view(np.int64), 0, len(out), st)
    return out[:fill], pos


def _bad(path, offset: int, word: int) -> UserError:
    return UserError(f"{path}: cannot decode EVT2 file: the word at byte {offset} (0x{word:08x}) has event type "
                     f"0x{word >> 28:x}, which EVT 2.0 does not define; the decoder stopped before the end of "
                     f"the file (the file is damaged)")


def _second_half(count, decode, words, pos, end, outs, fill, st, stretches, f, nxt):
    """The second thread: count the event words before ``pos`` (the first part's events follow
    record ``fill`` of ``outs[0]``), decode ``words[pos:end]`` into the chunks from there on,
    each to its end; append each chunk's part and check to ``stretches``, ``(chunk, from, to,
    check, first t, last t)``; then read the next block of ``f`` into
    ``nxt``. Returns ``(pos, j, fill, status, seconds, bytes read, (j0, f0))``: where it stopped,
    how long it all took, the next block's size, and where the first part's events end."""
    t0 = time.perf_counter()
    n = len(outs[0])
    j, fill = j0, f0 = divmod(fill + count(words, 0, pos), n)
    while True:
        a = fill
        pos, fill, status = decode(words, pos, end, outs[j].view(np.int64), fill, n, st)
        first = int(outs[j]["t"][a]) if fill > a else 0
        stretches.append((j, a, fill, int(st[CHECK]), first, int(st[LAST_T])))
        st[CHECK] = 0
        if status or pos == end:
            got = read_block(f, nxt)
            return pos, j, fill, status, time.perf_counter() - t0, got, (j0, f0)
        j, fill = j + 1, 0


def _share(share: float, w1: int, t1: float, w2: int, t2: float) -> float:
    r"""The next block's share of words for the first thread, from this block's: the first
    thread decoded :math:`w_1` words in :math:`t_1` seconds, handing on its chunks (the consumer's
    work in between included), the second :math:`w_2` in :math:`t_2`, reading the next block
    included. The share that would have made both take as long is :math:`s^* = r_1 / (r_1 + r_2)`
    with :math:`r_i = w_i / t_i`; the next share is :math:`(s + s^*) / 2`, within [0.1, 0.9]. (On
    the reading benchmark's file it settles near 0.6 within three blocks.)"""
    if t1 <= 0 or t2 <= 0 or w1 <= 0 or w2 <= 0:
        return share
    r1, r2 = w1 / t1, w2 / t2
    return min(0.9, max(0.1, 0.5 * (share + r1 / (r1 + r2))))


def chunks(path: Path, body: int, n: int, sensor) -> Iterator[Union[np.ndarray, Batch]]:
    """The events of the EVT 2.0 data of ``path`` from byte ``body`` on (whole words: the caller
    checked), ``n`` at a time (the last chunk shorter): a full chunk the kernel found sorted and
    inside ``sensor()`` (W, H) comes as a checked :class:`~neuromap.events.io._lend.Batch`, any
    other as an EVENT_DTYPE array the registry validates. The events before a damaged word are
    yielded, then UserError names the word.

    A block is decoded in two parts, the first in this thread, the second in another, which
    counts the first part's event words (0.2 ns a word) to know where its own first event goes:
    both write straight into the output chunks (the chunk where they meet gets records from
    both), none is copied. Memory: two blocks, the chunks a block's events fill, and what the
    consumer holds."""
    decode, count = kernel()
    W, H = sensor()
    decode = functools.partial(decode, W=W, H=H)    # (the check's sensor)
    st = np.zeros(3, np.int64)
    block = min(BLOCK_BYTES, 4 * max(SPLIT_MIN_WORDS, 2 * n))      # about two chunks' words a block
    bufs = [_buffers.empty(block // 4, "<u4") for _ in "ab"]   # the block decoded, the next one read
    pool = _buffers.ChunkPool(n)
    pool.KEEP = 4 + len(bufs[0]) // n      # (a block's chunks, and those the consumer holds)
    out, fill = pool.take(), 0
    share = FIRST_SHARE   # of a block's words decoded in this thread (:func:`_share`)

    def done(chunk):
        """A full chunk, as a checked batch or as an array; the check restarts."""
        ok = st[CHECK] >= 0
        st[CHECK] = 0
        return checked_batch(chunk, W, H) if ok else chunk

    with second_thread("evt2") as ex, open(path, "rb", buffering=0) as f:
        f.seek(body)
        offset = body         # of the block's first word in the file
        got = read_block(f, bufs[0])
        while got:
            words = bufs[0][:got // 4]
            m = len(words)
            mid = max(1, int(m * share)) if ex is not None and m >= SPLIT_MIN_WORDS else m
            # chunks for every word an event (those left empty go back to the pool)
            outs = [out] + [pool.take() for _ in range((fill + m) // n)]
            second = None
            if mid < m:
                st2 = np.zeros(3, np.int64)
                st2[TIME_HIGH] = time_high_before(words, mid, 0, int(st[TIME_HIGH]))
                stretches: list = []
                t_main = time.perf_counter()
                second = ex.submit(_second_half, count, decode, words, mid, m, outs, fill, st2, stretches,
                                   f, bufs[1])
            try:
                pos, j = 0, 0
                while True:       # the first half, in this thread
                    pos, fill, status = decode(words, pos, mid, outs[j].view(np.int64), fill, n, st)
                    if fill == n:   # (full from this part alone: before where the parts meet)
                        item = done(outs[j])
                        yield item
                        del item
                        j, fill = j + 1, 0
                    if status:
                        raise _bad(path, offset + 4 * pos, int(words[pos]))
                    if pos == mid:
                        break
                if second is not None:
                    t_main = time.perf_counter() - t_main
                    j1, f1 = j, fill
                    p2, j, fill, s2, t_second, got_next, meet = second.result()
                    if meet != (j1, f1):
                        raise UserError(f"{path}: internal: the EVT2 decoder's two parts do not meet")
                    share = _share(share, mid, t_main, m - mid, t_second)
                    second = None
                    for c, a_, b_, check, first, last in stretches:
                        if b_ > a_:     # its check goes on from the records before it
                            st[CHECK] |= check | (first - st[LAST_T])
                            st[LAST_T] = last
                        if b_ == n:
                            item = done(outs[c])
                            yield item
                            del item
                    st[TIME_HIGH] = st2[TIME_HIGH]
                    if s2:
                        raise _bad(path, offset + 4 * p2, int(words[p2]))
                else:
                    got_next = read_block(f, bufs[1])
                out = outs[j] if fill < n else pool.take()
                fill %= n
                del outs
            finally:
                if second is not None:
                    second.result()        # (the arrays must not change under it)
            offset += got
            got = got_next
            bufs.reverse()
        words = None
    _buffers.recycle(bufs)
    if fill:
        yield out[:fill]
