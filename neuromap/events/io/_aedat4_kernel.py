r"""AEDAT4 event packets decoded by numba kernels in neuromap's own process (LZ4 or uncompressed).

An AEDAT4 file is its header, then packets: a stream id (int32), a byte count (uint32) and that
many bytes, each packet one flatbuffer, compressed as the header says (here: none, or one LZ4
frame, as dv-processing writes them). An event packet's flatbuffer is size-prefixed with the
file identifier ``EVTS``; its table's field 0 is a vector of ``Event`` structs of 16 bytes: t int64,
x int16, y int16, on bool (any byte but 0 is true, as ``aedat`` reads it), padding: EVENT_DTYPE's
layout. Decoding a packet:

.. math::

    \text{packet} \xrightarrow{\text{LZ4 frame}^{-1}} b,\quad
    r = 4 + u_{32}(b, 4),\quad v = r - i_{32}(b, r),\quad
    e = r + f_0 + u_{32}(b, r + f_0),\quad n = u_{32}(b, e)

with :math:`f_0 = u_{16}(b, v + 4)` (0: no events, an error as for ``aedat``), and the events are
:math:`b[e + 4 + 16 k : e + 20 + 16 k]`, :math:`k < n`. An LZ4 frame is its magic 0x184D2204, flags,
blocks (a 31-bit size, the top bit set for a stored block) and an end mark; an LZ4 block is
sequences of a token (literal length : match length, 4 bits each, 15 meaning more bytes follow),
literals, and a match: a 16-bit offset back into the output and at least 4 bytes copied from
there. That is the LZ4 frame and block format (lz4 1.9's ``doc/lz4_Frame_format.md`` and
``doc/lz4_Block_format.md``) and ``aedat``'s reading of the packets (its ``aedat_core.rs``); the
tests read files written by dv-processing with both (``tests/test_io_aedat4_kernel.py``).

Not checked, unlike liblz4 in ``aedat``: the frame's header checksum and block and content
checksums, where a frame has them (dv-processing writes none); the events are validated as
always. Packets of the file's other streams (frames, IMU, triggers) are stepped over without being
decompressed; ``aedat`` decompresses them and checks their identifiers.

Why in process: ``aedat`` decodes on one core (its Rust LZ4 and flatbuffer code, then a copy into
numpy) and can abort the process on a damaged file, so it ran in a sandboxed decoder process and
the parent packed its columns: within 1.25x of ``aedat`` alone only while both processes had a core
each (0.57-0.89 cold over the runs of 2026-12-25). These kernels decode a window's packets in two
halves on two threads straight into the output chunk, checking the records as they write them. They
read only inside their window and write only inside their buffers, whatever the bytes say: each
length and offset is checked before it is used, and the wide copies (8 bytes at a time, as LZ4
decoders do) are taken only where 8 more bytes lie inside the arrays.
"""
from __future__ import annotations

import mmap
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path
from typing import Iterator, Union

import numpy as np

from neuromap import memory
from neuromap.errors import UserError
from neuromap.events.io import _buffers
from neuromap.events.io._lend import Batch, checked_batch
from neuromap.events.io._threads import in_page_cache, read_block, usable_cores

#: Error codes of the kernels (negative), by name for messages.
ERRORS = {
    -1: "its LZ4 data is damaged",
    -2: "it is not an LZ4 frame",
    -3: "its LZ4 frame uses a dictionary or a version this reader does not know",
    -4: "it decompresses to more than its LZ4 frame or its flatbuffer's size prefix allows",
    -5: "its events flatbuffer is damaged",
    -6: "its events flatbuffer has no events vector",
    -7: "its event count differs between two reads (internal)",
    -8: "its LZ4 frame's content size is wrong",
    -9: "its stream id is not one of the header's streams",
}
#: The check state's entries (an int64 array per half): the or of (W - 1 - x) | (H - 1 - y) |
#: (t - t_before) over the records written (negative exactly when one is outside the sensor or
#: earlier than the record before it: one or a record instead of three max-reductions, as the
#: EVT 2.0 kernel does), the last t written, and the packet an error was found in.
CHECK, LAST_T, BAD_PACKET = range(3)
#: The last t "before" a range's first record: no t a record may hold is earlier.
_BEFORE = -(1 << 62)


def kernels() -> dict:
    """The compiled kernels of :mod:`neuromap.events.io._aedat4_lz4` (numba is imported here, on
    first use)."""
    from neuromap.events.io import _aedat4_lz4 as k

    return {"scan": k.scan, "decode": k.decode, "lz4_frame": k.lz4_frame, "events_at": k.events_at,
            "frame_bound": k.frame_bound, "tmp_bytes": k.TMP_BYTES}


#: Bytes read per window (decoded while the next window is read).
BLOCK_BYTES = 8 << 20
#: Room before each window for the packet the window before it cut (a longer one costs a copy).
CARRY_BYTES = 2 << 20
#: Event packets described per scan of a window.
META_ROWS = 4096
#: A chunk's packets are decoded in two halves on two threads from this many events on.
SPLIT_EVENTS = 1 << 16
#: Files of at least this many bytes of packets that are in the page cache are decoded from a
#: memory map of the file instead of windows read into buffers (the copy of 182 MB cost 20-25 ms).
MAP_BYTES = 16 << 20


class _Check:
    """The check of the records written into one output chunk so far: the halves' checks, and
    the steps in time where one range of records follows another."""

    __slots__ = ("acc", "last")

    def __init__(self):
        self.acc, self.last = 0, None

    def merge(self, st: np.ndarray, first_t: int) -> None:
        """A range of records whose check is ``st`` and whose first t is ``first_t``."""
        if self.last is not None:
            self.acc |= first_t - self.last
        self.acc |= int(st[CHECK])
        self.last = int(st[LAST_T])

    def ok(self) -> bool:
        return self.acc >= 0


def _units(counts: np.ndarray, i: int, skip: int, room: int):
    """The packets from packet ``i`` (its first ``skip`` events taken already) whose events fill at
    most ``room`` records: (end packet, events of the last one to take or -1 for all, events,
    next packet, its events taken)."""
    total, j, k = 0, i, len(counts)
    while j < k:
        avail = int(counts[j]) - (skip if j == i else 0)
        if total + avail > room:
            lo = skip if j == i else 0
            return j + 1, lo + room - total, room, j, lo + room - total
        total += avail
        j += 1
    return k, -1, total, k, 0


def chunks(path: Path, start: int, end: int, sid: int, ids, compression: int, n: int,
           sensor) -> Iterator[Union[np.ndarray, Batch]]:
    """The events of stream ``sid`` in the packets of ``path`` from byte ``start`` (after the
    header) to ``end`` (the packet table), ``n`` at a time (the last chunk shorter): a full chunk
    whose records were found sorted and inside ``sensor()`` (W, H) comes as a checked
    :class:`~neuromap.events.io._lend.Batch`, any other as an EVENT_DTYPE array the registry
    validates. ``ids``: every stream id of the header; ``compression`` 0 (none) or 1/2 (LZ4).
    A thread reads the next window while the packets of this one are decoded, in two halves
    where a chunk's share is large. Memory: two windows, two scratch buffers, a few chunks."""
    kern = kernels()
    scan, decode = kern["scan"], kern["decode"]
    ids = np.asarray(sorted(ids), np.int64)
    pool = _buffers.ChunkPool(n)
    meta = np.zeros((META_ROWS, 4), np.int64)
    tmp = np.empty(kern["tmp_bytes"] if compression else 16, np.uint8)     # (a peek's scratch)
    scratch = [_buffers.empty(1 << 20, np.uint8), _buffers.empty(1 << 20, np.uint8)]
    states = [np.zeros(3, np.int64), np.zeros(3, np.int64)]
    W, H = sensor()     # (the check's sensor: the file's, or the one the command line gives)
    bufs = [_buffers.empty(CARRY_BYTES + BLOCK_BYTES, np.uint8) for _ in "ab"]
    out, fill, chk = pool.take(), 0, _Check()

    def fail(code: int, at: int):
        raise UserError(f"{path}: damaged AEDAT4 file: the packet at byte {at} "
                        f"({ERRORS.get(code, f'error {code}')})")

    def run(window, base, a, b, skip, last, at, events, j):
        """Packets a..b-1 of meta into out from record ``at`` (``events`` of them), with scratch
        and state j."""
        st = states[j]
        st[CHECK], st[LAST_T], st[BAD_PACKET] = 0, _BEFORE, 0
        r = decode(window, meta, a, b, skip, last, out.view(np.int64), at, scratch[j], compression, st, W, H)
        if r < 0:
            fail(int(r), base + int(meta[int(st[BAD_PACKET]), 0]) - 8)
        if r != at + events:
            fail(-7, base + int(meta[a, 0]) - 8)

    def merge(j: int, at: int, events: int) -> None:
        if events:
            chk.merge(states[j], int(out["t"][at]))

    def emit(window, base, k, ex):
        """meta's k event packets into the output chunks; full ones yielded."""
        nonlocal out, fill, chk
        counts = [int(c) for c in meta[:k, 2]]
        need = int(meta[:k, 3].max()) + 16 if k and compression else 0
        if len(scratch[0]) < need:
            memory.check(2 * need, f"decompressing the AEDAT4 packet of {need - 16:,} bytes at byte "
                                   f"{base + int(meta[int(np.argmax(meta[:k, 3])), 0]) - 8} of {path}")
            scratch[:] = [np.empty(need, np.uint8), np.empty(need, np.uint8)]
        i = skip = 0
        while i < k:
            i1, last, events, i_next, skip_next = _units(counts, i, skip, n - fill)
            m, half = i, 0          # two halves: packets i..m-1 here, m..i1-1 on the other thread
            if ex is not None and events >= SPLIT_EVENTS and i1 - i >= 2:
                while m < i1 - 1 and half < events // 2:
                    half += counts[m] - (skip if m == i else 0)
                    m += 1
            if m > i:
                other = ex.submit(run, window, base, m, i1, 0, last, fill + half, events - half, 1)
                try:
                    run(window, base, i, m, skip, -1, fill, half, 0)
                except BaseException:
                    wait([other])       # (the first half's error is the one to report)
                    raise
                other.result()
                merge(0, fill, half)
                merge(1, fill + half, events - half)
            else:
                run(window, base, i, i1, skip, last, fill, events, 0)
                merge(0, fill, events)
            fill += events
            i, skip = i_next, skip_next
            if fill == n:
                item = checked_batch(out, W, H) if chk.ok() else out
                out, fill, chk = pool.take(), 0, _Check()
                yield item
                del item

    def count(window, pos: int, base: int) -> None:
        """meta's row 0: the packet at ``pos``, its events counted from its whole flatbuffer."""
        a = pos + 8
        size = int(window[pos + 4:pos + 8].view("<u4")[0])
        need = int(kern["frame_bound"](window, a, a + size))
        memory.check(need, f"decompressing the AEDAT4 packet of {need:,} bytes at byte {base + pos} of {path}")
        big = np.empty(need + 16, np.uint8)
        got = int(kern["lz4_frame"](window, a, a + size, big, len(big)))
        if got < 0:
            fail(got, base + pos)
        _, cnt = kern["events_at"](big, got, True)
        if cnt < 0:
            fail(int(cnt), base + pos)
        meta[0] = (a, size, cnt, need)

    f = open(path, "rb", buffering=0)       # (read in order: a window, then the next one)
    f.seek(start)
    mapped = None
    try:
        split = usable_cores() > 1      # (two halves only with two cores; the reads ahead always)
        with ThreadPoolExecutor(2 if split else 1, thread_name_prefix="neuromap-aedat4") as ex:
            if end - start >= MAP_BYTES and in_page_cache(path):
                # one window: the file's pages where they lie (no copy), nothing to read ahead
                mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                window = np.frombuffer(mapped, np.uint8)[start:end]
                end = start + len(window)
            else:
                first = bufs[0][CARRY_BYTES:CARRY_BYTES + min(BLOCK_BYTES, end - start)]
                window = first[:read_block(f, first)]
                if len(window) < len(first):
                    end = start + len(window)   # (the file is shorter than its header said: cut below)
            base, pos_file = start, start + len(window)
            while True:
                want = min(BLOCK_BYTES, end - pos_file)
                nxt = bufs[1][CARRY_BYTES:CARRY_BYTES + want]
                ahead = ex.submit(read_block, f, nxt) if want else None
                try:
                    pos = 0
                    while True:      # the window's event packets, META_ROWS at a time
                        pos, k, status = scan(window, pos, len(window), sid, ids, compression, meta, tmp)
                        yield from emit(window, base, k, ex if split else None)
                        if status == 1:
                            continue
                        if status == -12:
                            count(window, pos, base)
                            yield from emit(window, base, 1, ex if split else None)
                            pos += 8 + int(meta[0, 1])
                            continue
                        if status < 0:
                            fail(int(status), base + pos)
                        break
                finally:
                    got = ahead.result() if ahead is not None else None
                if got is None:
                    got = read_block(f, nxt) if want else 0
                tail = window[pos:]
                if not want:
                    if len(tail):
                        raise UserError(f"{path}: truncated or damaged AEDAT4 file: the packet at byte "
                                        f"{base + pos} runs past the end of its packets (byte {end})")
                    break
                if got < want:
                    end = pos_file + got
                c = len(tail)
                if c <= CARRY_BYTES:
                    bufs[1][CARRY_BYTES - c:CARRY_BYTES] = tail
                    window = bufs[1][CARRY_BYTES - c:CARRY_BYTES + got]
                else:               # a packet longer than the room kept for it
                    window = np.concatenate([tail, nxt[:got]])
                base += pos
                pos_file += got
                bufs.reverse()
    finally:
        window = tail = nxt = first = None
        if mapped is not None:
            mapped.close()
        f.close()
    _buffers.recycle(bufs)
    _buffers.recycle(scratch)
    if fill:
        yield out[:fill]
