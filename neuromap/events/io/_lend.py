"""Chunks a reader checked while it decoded them, handed on as they are (:class:`Batch`).

neuromap's own kernels (DAT, EVT 2.0, EVT 3.0, AEDAT4) write their events straight into
EVENT_DTYPE chunks and check each record as they write it (sorted, steps below the format's
``max_gap``, x < W, y < H, p in {0, 1}); a full chunk that passed comes as a :class:`Batch`, and
the registry looks only at its first and last timestamps (:func:`check_in_place` with
``checked``) before it yields the chunk itself, no copy. Any other chunk is checked record by
record (:func:`check_in_place`, one pass of max-reductions), or packed from its columns.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from neuromap.events import EVENT_DTYPE


class Batch:
    """A full EVENT_DTYPE chunk of a reader's own that it checked while decoding it against
    ``checked`` = (W, H, max_gap or 0): ``rows`` (the records) and ``cols`` (their t, x, y, p
    fields); the registry hands ``rows`` itself to the consumer."""

    __slots__ = ("cols", "rows", "checked")

    def __init__(self, rows: np.ndarray, checked: Optional[tuple] = None):
        self.rows = rows
        self.cols = tuple(rows[f] for f in EVENT_DTYPE.names)
        self.checked = checked


def checked_batch(rows: np.ndarray, W: int, H: int, max_gap=None) -> Batch:
    """The EVENT_DTYPE chunk ``rows`` its reader found sorted with steps below ``max_gap``, x < W,
    y < H and p in {0, 1} while decoding it, as a :class:`Batch`: the registry then looks only at
    its first and last timestamps."""
    return Batch(rows, (int(W), int(H), int(max_gap or 0)))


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
    r"""Whether EVENT_DTYPE records ``rows`` are valid events as they lie, once ``shift`` is
    taken off t, in one pass (:func:`_kernel`):

    .. math::

        0 \le t_i - s < \mathrm{span}, \quad 0 \le t_i - t_{i-1} < g \ (t_{-1} = \text{last\_t}),
        \quad 0 \le x_i < W, \quad 0 \le y_i < H, \quad p_i \in \{0, 1\}

    with :math:`g` = ``max_gap`` (no limit when None). That is what the registry's packing path
    accepts, minus p = -1 (which it rewrites to 0) and timestamps past ``span`` (which it refuses
    later, naming the event): False sends the batch down that path, which says what is wrong.
    ``checked`` = (W, H, max_gap or 0) when the reader checked these records with those values
    (:func:`checked_batch`): then t is sorted with steps below :math:`g` (and :math:`0 \le t_i < 2^{63}`), x, y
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
