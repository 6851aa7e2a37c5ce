"""The numba kernels of neuromap's AEDAT4 reader (:mod:`neuromap.events.io._aedat4_kernel` says
what they decode and why): LZ4 frames, the events flatbuffer, the scan of a window's packets and
the decoding of a range of them into an output chunk. Module-level functions, so that numba's
cache finds them in every new process (as closures over one another it missed and compiled them
again each time, 9-14 s here); the reader imports this module when it first decodes.
"""
from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

#: Bytes of a packet decompressed to find its event count (more where its flatbuffer needs it).
PEEK = 64
#: A peek's scratch: PEEK bytes, then at most one LZ4 block of the largest size (4 MB).
TMP_BYTES = PEEK + (4 << 20) + 32


@intrinsic
def load_u64(typingctx, arr, idx):  # pragma: no cover - compiled
    """8 bytes of a uint8 array at any byte offset (the caller keeps idx + 8 <= size)."""
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = builder.bitcast(builder.gep(a.data, [args[1]]), ir.IntType(64).as_pointer())
        return builder.load(ptr, align=1)
    return types.uint64(arr, idx), codegen


@intrinsic
def store_u64(typingctx, arr, idx, val):  # pragma: no cover - compiled
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = builder.bitcast(builder.gep(a.data, [args[1]]), ir.IntType(64).as_pointer())
        builder.store(args[2], ptr, align=1)
        return context.get_dummy_value()
    return types.void(arr, idx, val), codegen


jit = nb.njit(cache=True, nogil=True, boundscheck=False)


@jit
def u32(b, i):  # pragma: no cover - compiled
    return np.int64(b[i]) | (np.int64(b[i + 1]) << 8) | (np.int64(b[i + 2]) << 16) | (np.int64(b[i + 3]) << 24)


@nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def more(src, s, send, n):  # pragma: no cover - compiled
    """A length of 15 or more: ``n`` plus the bytes from ``src[s]`` on while they are 255, and the
    first that is not: (length, next s), or (-1, s) where the block ends first."""
    while s < send:
        b = np.int64(src[s])
        s += 1
        n += b
        if b != 255:
            return n, s
    return np.int64(-1), s


@nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def copy(src, s, dst, d, k):  # pragma: no cover - compiled
    """``dst[d:d + k] = src[s:s + k]``, 8 bytes at a time where 8 more lie inside both arrays.
    ``src`` may be ``dst`` with ``s + 8 <= d`` (an LZ4 match at an offset of 8 or more: each 8
    bytes read were written before)."""
    if s + k <= src.shape[0] - 8 and d + k <= dst.shape[0] - 8:
        i = 0
        while i < k:
            store_u64(dst, d + i, load_u64(src, s + i))
            i += 8
    else:
        for i in range(k):
            dst[d + i] = src[s + i]


@jit
def lz4_block(src, s, send, dst, d, dend, stop):  # pragma: no cover - compiled
    """Decode the LZ4 block src[s:send] into dst from d (the output before d is its history):
    the new d, or < 0. Stops early once d >= stop."""
    wide_src = src.shape[0] - 8
    wide_dst = dst.shape[0] - 8
    s_fast = min(send, wide_src) - 32       # sequences of < 15 literals and < 19 bytes of match
    d_fast = min(dend, wide_dst, stop) - 48     # starting before these need no other check
    while s < send:
        while s < s_fast and d < d_fast:
            token = np.int64(src[s])
            ll = token >> 4
            ml = token & 15
            if ll == 15 or ml == 15:
                break
            store_u64(dst, d, load_u64(src, s + 1))
            store_u64(dst, d + 8, load_u64(src, s + 9))
            s += 1 + ll
            d += ll
            off = np.int64(src[s]) | (np.int64(src[s + 1]) << 8)
            s += 2
            if off == 0 or off > d:
                return -1
            m = d - off
            if off >= 8:
                store_u64(dst, d, load_u64(dst, m))
                store_u64(dst, d + 8, load_u64(dst, m + 8))
                store_u64(dst, d + 16, load_u64(dst, m + 16))
            else:
                for i in range(ml + 4):
                    dst[d + i] = dst[m + i]
            d += ml + 4
        if s >= send:
            break
        token = np.int64(src[s])
        s += 1
        ll = token >> 4
        if ll == 15:
            ll, s = more(src, s, send, ll)
            if ll < 0:
                return -1
        if ll > send - s or ll > dend - d:
            return -1
        if ll <= 16 and s + 16 <= wide_src and d + 16 <= wide_dst:   # most: two stores
            store_u64(dst, d, load_u64(src, s))
            store_u64(dst, d + 8, load_u64(src, s + 8))
        else:
            copy(src, s, dst, d, ll)
        s += ll
        d += ll
        if s >= send:           # the last sequence has literals only
            break
        if send - s < 2:
            return -1
        off = np.int64(src[s]) | (np.int64(src[s + 1]) << 8)
        s += 2
        if off == 0 or off > d:
            return -1
        ml = token & 15
        if ml == 15:
            ml, s = more(src, s, send, ml)
            if ml < 0:
                return -1
        ml += 4
        if ml > dend - d:
            return -1
        m = d - off
        if off >= 8 and ml <= 24 and d + 24 <= wide_dst:           # most: three stores
            store_u64(dst, d, load_u64(dst, m))
            store_u64(dst, d + 8, load_u64(dst, m + 8))
            store_u64(dst, d + 16, load_u64(dst, m + 16))
        elif off >= 8:
            copy(dst, m, dst, d, ml)
        else:
            for i in range(ml):
                dst[d + i] = dst[m + i]
        d += ml
        if d >= stop:
            return d
    return d


@nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def frame_header(src, s, send):  # pragma: no cover - compiled
    """The LZ4 frame header at src[s:send]: (position of its first block, the largest block,
    its flags, its content size or -1), or (an error code < 0, 0, 0, -1)."""
    none = np.int64(0)
    if send - s < 7:
        return np.int64(-2), none, none, np.int64(-1)
    if src[s] != 0x04 or src[s + 1] != 0x22 or src[s + 2] != 0x4D or src[s + 3] != 0x18:
        return np.int64(-2), none, none, np.int64(-1)
    flg = np.int64(src[s + 4])
    bd = np.int64(src[s + 5])
    if (flg >> 6) != 1 or (flg & 0x03) != 0 or (bd & 0x8F) != 0 or ((bd >> 4) & 7) < 4:
        return np.int64(-3), none, none, np.int64(-1)
    block_max = np.int64(1) << (8 + 2 * ((bd >> 4) & 7))
    if flg & 0x08:
        if send - s < 15:
            return np.int64(-2), none, none, np.int64(-1)
        return s + 15, block_max, flg, u32(src, s + 6) | (u32(src, s + 10) << 32)
    return s + 7, block_max, flg, np.int64(-1)


@nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def block_at(src, pos, send, block_max):  # pragma: no cover - compiled
    """The block whose size word is at src[pos]: (its size, whether it is stored, its data's
    position); size 0 at the end mark, -1 where the frame is cut or the block too large."""
    if send - pos < 4:
        return np.int64(-1), False, pos
    size = u32(src, pos)
    stored = (size & 0x80000000) != 0
    size &= 0x7FFFFFFF
    if size > block_max or size > send - pos - 4:
        return np.int64(-1), stored, pos
    return size, stored, pos + 4


@jit
def lz4_frame(src, s, send, dst, stop):  # pragma: no cover - compiled
    """Decode the LZ4 frame src[s:send] into dst (bytes written, or < 0), stopping early once
    stop bytes are out. dst must be 16 bytes longer than the largest output allowed."""
    pos, block_max, flg, content = frame_header(src, s, send)
    if pos < 0:
        return pos
    bcs = 4 if flg & 0x10 else 0
    dend = dst.shape[0] - 16
    d = np.int64(0)
    while True:
        size, stored, pos = block_at(src, pos, send, block_max)
        if size < 0:
            return -1
        if size == 0 and not stored:
            if content >= 0 and d != content and d < stop:
                return -8
            return d
        if stored:
            k = min(size, dend - d)
            if k < size and d + k < stop:
                return -4
            dst[d:d + k] = src[pos:pos + k]
            d += k
        else:
            start = d
            d = lz4_block(src, pos, pos + size, dst, d, min(dend, start + block_max), stop)
            if d < 0:
                return -4 if d == -1 and start + block_max > dend else d
        if d >= stop:
            return d
        pos += size + bcs


@jit
def frame_bound(src, s, send):  # pragma: no cover - compiled
    """The most bytes the LZ4 frame src[s:send] may decompress to (its blocks' sizes walked),
    or < 0."""
    pos, block_max, flg, content = frame_header(src, s, send)
    if pos < 0:
        return pos
    bcs = 4 if flg & 0x10 else 0
    total = np.int64(0)
    while True:
        size, stored, pos = block_at(src, pos, send, block_max)
        if size < 0:
            return -1
        if size == 0 and not stored:
            return total
        total += size if stored else min(block_max, 255 * size + 64)
        pos += size + bcs


@jit
def events_at(b, length, full):  # pragma: no cover - compiled
    """(offset of the first Event, count) of a size-prefixed EVTS flatbuffer b[:length]; a count
    < 0 is an error code. ``full`` False: b holds only the buffer's first ``length`` bytes (a
    peek): the events themselves are not required to lie in them, and -12 says the table lies
    past them."""
    short = -5 if full else -12
    if length < 12:
        return -1, short
    if b[8] != 0x45 or b[9] != 0x56 or b[10] != 0x54 or b[11] != 0x53:     # "EVTS"
        return -1, -5
    if full and 4 + u32(b, 0) > length:
        return -1, -5
    root = 4 + u32(b, 4)
    if root + 4 > length:
        return -1, short
    soff = u32(b, root)
    if soff >= 0x80000000:
        soff -= 0x100000000
    vt = root - soff
    if vt < 4:
        return -1, -5
    if vt + 4 > length:
        return -1, short
    vsize = np.int64(b[vt]) | (np.int64(b[vt + 1]) << 8)
    tsize = np.int64(b[vt + 2]) | (np.int64(b[vt + 3]) << 8)
    if vsize < 4:
        return -1, -5
    if vt + vsize > length:
        return -1, short
    f0 = (np.int64(b[vt + 4]) | (np.int64(b[vt + 5]) << 8)) if vsize >= 6 else 0
    if f0 == 0:
        return -1, -6
    if f0 + 4 > tsize:
        return -1, -5
    if root + f0 + 4 > length:
        return -1, short
    vec = root + f0 + u32(b, root + f0)
    if vec + 4 > length:
        return -1, short
    n = u32(b, vec)
    if full and vec + 4 + 16 * n > length:
        return -1, -5
    return vec + 4, n


@jit
def scan(data, pos, end, sid, ids, compression, meta, tmp):  # pragma: no cover - compiled
    """Walk the packets of data[pos:end], adding a row to ``meta`` (from row 0) for each event
    packet of stream ``sid``: its data's offset, byte count, events and the bytes its
    decompression may need (its LZ4 blocks' sizes, at most its flatbuffer's size prefix). Returns (position of the first packet not walked, rows, status):
    status 0 at a packet not whole in the window (or the window's end), 1 when meta is full,
    -12 at a packet whose count lies past its first PEEK bytes (the caller counts it), -9 at a
    stream id not in ``ids``, another code < 0 at a damaged packet. ``tmp``: PEEK plus the
    largest LZ4 block (4 MB) plus 32 bytes."""
    k = 0
    while pos + 8 <= end:
        stream = u32(data, pos)
        size = u32(data, pos + 4)
        if size > end - pos - 8:
            return pos, k, 0
        known = False
        for i in range(ids.shape[0]):
            if ids[i] == stream:
                known = True
        if not known:
            return pos, k, -9
        if stream == sid:
            if k >= meta.shape[0]:
                return pos, k, 1
            a = pos + 8
            if compression == 0:
                need = size
                off, n = events_at(data[a:a + size], size, True)
            else:
                need = frame_bound(data, a, a + size)
                if need < 0:
                    return pos, k, need
                got = lz4_frame(data, a, a + size, tmp, PEEK)
                if got < 0:
                    return pos, k, got
                if got >= 4:        # no more than its flatbuffer's size prefix says
                    need = min(need, 4 + u32(tmp, 0))
                off, n = events_at(tmp, got, got < PEEK)     # (got < PEEK: the frame ended)
                if n >= 0 and off + 16 * n > need:
                    return pos, k, -5
            if n < 0:
                return pos, k, n
            meta[k, 0] = a
            meta[k, 1] = size
            meta[k, 2] = n
            meta[k, 3] = need
            k += 1
        pos += 8 + size
    return pos, k, 0


@jit
def decode(data, meta, i0, i1, skip, last, out, fill, scratch, compression, st, W, H):  # pragma: no cover
    """Event packets i0..i1-1 of meta (events ``skip`` on of the first, the first ``last`` of the
    last one, -1: all) into ``out`` (EVENT_DTYPE read as int64 pairs) from record ``fill``.
    Returns the next record, or < 0 (an error code; st[2] then holds the packet's index). The
    check of the records written: st[0] |= (W - 1 - x) | (H - 1 - y) | (t - t_before) over them,
    negative exactly when one is outside the sensor or earlier than the one before it (st[1]: the
    last t, before the first: a t no record is earlier than)."""
    acc, prev = st[0], st[1]
    wm, hm = W - 1, H - 1
    for i in range(i0, i1):
        a = meta[i, 0]
        size = meta[i, 1]
        if compression == 0:
            buf = data
            off, n = events_at(data[a:a + size], size, True)
            off += a
        else:
            room = min(scratch.shape[0], meta[i, 3] + 16)      # (the packet's own bound)
            got = lz4_frame(data, a, a + size, scratch[:room], room)
            if got < 0:
                st[2] = i
                return got
            buf = scratch
            off, n = events_at(scratch, got, True)
        if n < 0:
            st[2] = i
            return n
        if n != meta[i, 2]:
            st[2] = i
            return -7
        lo = skip if i == i0 else 0
        hi = min(last, n) if (i == i1 - 1 and last >= 0) else n
        e = off + 16 * lo
        for _ in range(lo, hi):     # (events_at: the n events lie inside buf)
            t = np.int64(load_u64(buf, e))
            rest = np.int64(load_u64(buf, e + 8))
            x = rest & 0xFFFF
            y = (rest >> 16) & 0xFFFF
            p = np.int64(((rest >> 32) & 0xFF) != 0)                 # a bool: any byte but 0 is true
            out[2 * fill] = t
            out[2 * fill + 1] = (rest & 0xFFFFFFFF) | (p << 32)     # x, y, p; not the padding
            fill += 1
            e += 16
            acc |= (wm - x) | (hm - y) | (t - prev)
            prev = t
    st[0], st[1] = acc, prev
    return fill
