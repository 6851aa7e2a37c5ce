"""Decoded records handed on as EVENT_DTYPE chunks where they lie, in a decoder's shared memory.

expelliarmus' C decoder (Prophesee DAT) writes its ``event_t`` records (t int64, x and
y int16, p uint8; 16 bytes, C-aligned) straight into a shared-memory slot of the decoder process
(:mod:`neuromap.events.io._sandbox`). EVENT_DTYPE has the same layout, so a batch that fills one
output chunk needs no copy into it: the registry checks the records in place (:func:`check_in_place`)
and yields the slot itself as the chunk (:meth:`Batch.lend`). The slot goes back to the decoder
only once nobody holds that chunk or any view of it (a weak reference to the one array they all
hang from: numpy collapses every view's ``base`` to it), so a consumer may keep a chunk as long as
it likes. (A process forked while it holds such a chunk shares that memory with its parent: what
the child sees of it after the parent dropped it is undefined. neuromap's Lava runs fork with a
Recording in memory, whose events are its own (``read_recording`` copies a lone lent chunk).) Why: copying the records into EVENT_DTYPE (reading 16 bytes and writing 16 an event)
cost the parent about what expelliarmus' whole decoding costs, and the read kept within 1.25x of
the library alone only while both processes had a core each (``benchmarks/README.md``).
"""
from __future__ import annotations

import sys
import weakref
from typing import Optional

import numpy as np

from neuromap.events import EVENT_DTYPE


def lendable(st: np.dtype, fields) -> bool:
    """Whether records of ``st`` (their t, x, y, p fields named ``fields``) can be read as
    EVENT_DTYPE: the same itemsize and offsets, little-endian integer fields of the same sizes.
    (expelliarmus' x and y are int16 and p uint8: :func:`check_in_place` refuses negative x or y
    and p other than 0 or 1, so every accepted value reads the same as EVENT_DTYPE's.)"""
    if st.itemsize != EVENT_DTYPE.itemsize or list(fields) != list(EVENT_DTYPE.names):
        return False
    for f in EVENT_DTYPE.names:
        dt, off = st.fields[f][:2]
        mine, my_off = EVENT_DTYPE.fields[f][:2]
        if off != my_off or dt.itemsize != mine.itemsize or dt.kind not in "iu" or dt.byteorder not in "=<|":
            return False
    return st.fields["t"][0].kind == "i" and sys.byteorder == "little"


class Batch:
    """A decoder's records in a shared-memory slot, laid out as EVENT_DTYPE (:func:`lendable`).

    ``rows`` (the records) and ``cols`` (their t, x, y, p fields) are valid until the next item is
    asked for, as any column tuple a reader yields. When ``can_lend`` (the sandbox sets it while
    fewer than ``MAX_LENT`` of the worker's slots are out), :meth:`lend` gives the records as an
    EVENT_DTYPE array over the slot itself; the caller must have checked them
    (:func:`check_in_place`)."""

    __slots__ = ("cols", "rows", "can_lend", "_base", "lent", "checked")

    def __init__(self, base: np.ndarray, st: np.dtype, fields):
        self._base = base
        self.rows = base.view(st)
        self.cols = tuple(self.rows[f] for f in fields)
        self.can_lend = False
        self.lent = False
        #: (W, H, max_gap or 0) the decoder process checked the records against (:func:`check_batch`)
        self.checked: Optional[tuple] = None

    def lend(self) -> np.ndarray:
        if not self.can_lend:
            raise RuntimeError("internal: no shared-memory slot left to lend")
        self.lent = True
        return self.rows.view(EVENT_DTYPE)

    def drop(self) -> Optional[weakref.ref]:
        """Forget the slot; when it was lent, a weak reference that dies with the last view."""
        ref = weakref.ref(self._base) if self.lent else None
        self._base = self.rows = self.cols = None
        return ref


def checked_batch(rows: np.ndarray, W: int, H: int, max_gap=None) -> Batch:
    """An EVENT_DTYPE array of neuromap's own (not a decoder's slot) that its reader checked while
    decoding it, as :func:`check_batch` would (t sorted with steps below ``max_gap``, x < W,
    y < H, p in {0, 1}), handed on as a checked, lendable batch: the registry then looks only at
    its first and last timestamps. (neuromap's numba decoders: :mod:`~neuromap.events.io._evt2_kernel`,
    :mod:`~neuromap.events.io._evt3_kernel`.)"""
    b = Batch(rows, EVENT_DTYPE, EVENT_DTYPE.names)
    b.can_lend, b.checked = True, (int(W), int(H), int(max_gap or 0))
    return b


_KERNEL = []   # [kernel or None], compiled on first use


def _kernel():
    """A numba kernel over the records read as two little-endian uint64 words an event (t; then
    x | y << 16 | p << 32 in the low five bytes): unsigned max-reductions only, no branch in the
    loop, so that it vectorises (0.5-1.0 ns an event on this project's 2-core machine, against
    1.1-1.3 for the branching checks of the packing kernel). A decrease of t wraps to 2**64 - d,
    so the largest step catches decreases and jumps at once."""
    if not _KERNEL:
        try:
            import numba as nb

            @nb.njit(cache=True, nogil=True)
            def ok(a, shift, span, lim, W, H):  # pragma: no cover - compiled
                n = a.shape[0] // 2
                if n == 0:
                    return True
                low, byte = np.uint64(0xFFFF), np.uint64(0xFF)
                s16, s32 = np.uint64(16), np.uint64(32)
                w = a[1]
                mt, md = a[0] - shift, np.uint64(0)
                mx, my, mp = w & low, (w >> s16) & low, (w >> s32) & byte
                for i in range(1, n):
                    t = a[2 * i]
                    w = a[2 * i + 1]
                    mt = max(mt, t - shift)
                    md = max(md, t - a[2 * i - 2])
                    mx = max(mx, w & low)
                    my = max(my, (w >> s16) & low)
                    mp = max(mp, (w >> s32) & byte)
                return mt < span and md < lim and mx < W and my < H and mp <= np.uint64(1)

            _KERNEL.append(ok)
        except ImportError:  # pragma: no cover
            _KERNEL.append(None)
    return _KERNEL[0]


def check_in_place(rows: np.ndarray, shift: int, last_t, W: int, H: int, max_gap, span: int,
                   checked: Optional[tuple] = None) -> bool:
    r"""Whether records ``rows`` (:func:`lendable`) are valid events as they lie, once ``shift`` is
    taken off t, in one pass (:func:`_kernel`):

    .. math::

        0 \le t_i - s < \mathrm{span}, \quad 0 \le t_i - t_{i-1} < g \ (t_{-1} = \text{last\_t}),
        \quad 0 \le x_i < W, \quad 0 \le y_i < H, \quad p_i \in \{0, 1\}

    with :math:`g` = ``max_gap`` (no limit when None). That is what the registry's packing path
    accepts, minus p = -1 (which it rewrites to 0) and timestamps past ``span`` (which it refuses
    later, naming the event): False sends the batch down that path, which says what is wrong.
    ``checked`` = (W, H, max_gap or 0) when :func:`check_batch` passed on these records with those
    values: then t is sorted with steps below :math:`g` (and :math:`0 \le t_i < 2^{63}`), x, y
    and p are in range, and only the first and last timestamps are left to look at."""
    if W > 32768 or H > 32768 or not rows.flags.c_contiguous or rows.dtype.itemsize != 16:
        return False     # (W, H <= 32768: a negative int16 x or y reads as 32768 or more, and fails)
    if not rows.size:
        return True
    t0 = int(rows["t"][0]) - shift
    if t0 < 0 or (last_t is not None and (t0 < last_t or (max_gap and t0 - last_t >= max_gap))):
        return False
    if checked is not None and checked == (W, H, int(max_gap or 0)):
        return int(rows["t"][-1]) - shift < span
    k = _kernel()
    if k is None:
        return False
    lim = int(max_gap) if max_gap else 2 ** 63
    return bool(k(rows.view(np.uint64), np.uint64(shift), np.uint64(span), np.uint64(lim),
                  np.uint64(W), np.uint64(H)))
