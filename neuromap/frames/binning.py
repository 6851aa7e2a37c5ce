r"""Events -> binary frames, in one call (:func:`bin_events`) or incrementally (:class:`FrameStream`).

Definition (the contract of docs/design.md sec. 5). For events :math:`e_i = (t_i, x_i, y_i, p_i)`, a
window :math:`\Delta` (``window_us``) and a region of interest :math:`(x_0, y_0, w, h)`:

.. math::

    F[k, y, x] = 1 \iff \exists i:\ \lfloor t_i / \Delta \rfloor = k,\ x_i - x_0 = x,\ y_i - y_0 = y,
    \qquad 0 \le k < K,\ 0 \le x < w,\ 0 \le y < h

so frame k covers ``[k*window_us, (k+1)*window_us)`` measured from t = 0 of the recording (not
from its first event; to frame from the first event, read the recording with ``t0="first"``,
``--t0 first`` on the command line, which shifts every timestamp so that the first event is at
0), polarities are merged, events outside the region or outside the K frames
are dropped, and K defaults to ``t_last // window_us + 1`` (0 for no events).

How it is fast: the per-event work is a numba kernel that reads each event record once, keeps
the current frame index while timestamps stay inside that frame's window (events are time-sorted,
so no division per event), crops with two unsigned compares and writes without a branch (events
outside the region go to a sink byte past the last frame), into a zeroed stack on transparent
huge pages (nothing is written twice). Unsorted input is detected in the same pass and framed by a
second, order-independent kernel, with the same result. Without numba the same definition runs
as a numpy scatter (slower, identical output).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Iterable, Iterator

import numpy as np

from neuromap import machine, memory
from neuromap.errors import UserError

try:  # numba is a runtime dependency; the numpy path keeps neuromap usable without it
    import numba as _nb
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _nb = None

__all__ = ["n_frames", "bin_events", "bin_events_numpy", "FrameStream", "iter_frames", "iter_frame_blocks"]

_LINE = 64              # one cache line per framing thread for the sink byte
_SINK = 64 * _LINE      # bytes past the frames that absorb events outside the region (branch-free crop)
#: Bytes per event :func:`bin_events_numpy` holds at its peak besides the frames: the int64 copies of t,
#: x, y, the frame indices, the masks and the scatter's index arrays (49 measured with tracemalloc).
_NUMPY_EVENT_BYTES = 56


def n_frames(duration_us: int, window_us: int = 40_000) -> int:
    """Number of frames covering ``[0, duration_us)``."""
    return int(-(-int(duration_us) // int(window_us)))


# --------------------------------------------------------------------------------------- kernels
if _nb is not None:

    @_nb.njit(cache=True, nogil=True, boundscheck=False)
    def _frame_sorted(ev, i0, i1, window, x0, y0, w, h, k0, k1, strict, flat, sink):  # pragma: no cover
        """Frame events ``ev[i0:i1]`` into frames ``k0 <= k < k1`` of ``flat`` (frames * h * w + sinks);
        events outside the region are written to ``flat[sink]`` (one cache line per thread).

        ``flat`` must be zeroed. Returns 0, or -1 if the events are not
        sorted (or, with ``strict``, fall outside ``[k0, k1)``): the caller then uses
        :func:`_frame_any`. Without ``strict``, events of frames >= k1 are dropped (after checking
        that every later one is there too).
        """
        fs = w * h
        lo = np.int64(0)
        hi = np.int64(-1)             # empty window: the first event computes its frame
        base = np.int64(0)
        uw = np.uint64(w)
        uh = np.uint64(h)
        limit = k1 * window
        for i in range(i0, i1):
            e = ev[i]
            ti = np.int64(e.t)
            if ti >= hi:
                k = ti // window
                if k >= k1:
                    if strict:
                        return -1
                    for j in range(i + 1, i1):   # dropping the rest is right only if sorted
                        if np.int64(ev[j].t) < limit:
                            return -1
                    break
                if k < k0:
                    return -1
                lo = k * window
                hi = lo + window
                base = k * fs
            elif ti < lo:
                return -1
            xx = np.uint64(np.int64(e.x) - x0)
            yy = np.uint64(np.int64(e.y) - y0)
            idx = base + np.int64(yy) * w + np.int64(xx)
            flat[idx if (xx < uw) & (yy < uh) else sink] = True
        return 0

    @_nb.njit(cache=True, nogil=True, boundscheck=False)
    def _frame_any(ev, window, x0, y0, w, h, nf, flat):  # pragma: no cover
        """Order-independent framing into a zeroed ``flat``: one division per event."""
        fs = w * h
        sink = flat.size - 1
        uw = np.uint64(w)
        uh = np.uint64(h)
        unf = np.uint64(nf)
        for i in range(ev.size):
            e = ev[i]
            ti = np.int64(e.t)
            k = np.uint64(ti // window) if ti >= 0 else unf
            xx = np.uint64(np.int64(e.x) - x0)
            yy = np.uint64(np.int64(e.y) - y0)
            idx = np.int64(k) * fs + np.int64(yy) * w + np.int64(xx)
            flat[idx if (xx < uw) & (yy < uh) & (k < unf) else sink] = True
        return 0

    @_nb.njit(cache=True, nogil=True, boundscheck=False)
    def _frame_chunk(ev, i0, window, x0, y0, w, h, kbase, nbuf, kstop, flat, last):  # pragma: no cover
        """Streaming step: frame ``ev[i0:]`` into the pending frames ``kbase..kbase+nbuf-1`` held in
        ``flat`` (already zeroed), stopping at the first event of frame >= kbase+nbuf.

        Events of frames >= ``kstop`` (the requested number of frames) are dropped. ``last[0]``
        tracks the largest timestamp seen so far (to refuse decreasing time across chunks).
        Returns the index of the first event not consumed, or -(i+1) for an event whose frame has
        already been emitted (time went backwards).
        """
        fs = w * h
        sink = flat.size - 1
        uw = np.uint64(w)
        uh = np.uint64(h)
        lo = np.int64(0)
        hi = np.int64(-1)
        base = np.int64(0)
        kend = kbase + nbuf
        tmin = kbase * window
        tmax = last[0]
        for i in range(i0, ev.size):
            e = ev[i]
            ti = np.int64(e.t)
            if ti < tmin:
                if ti < 0:            # before the recording: dropped, as bin_events does
                    continue
                last[0] = tmax
                return -(i + 1)
            if ti > tmax:
                tmax = ti
            if ti >= hi or ti < lo:
                k = ti // window
                if k >= kstop:
                    lo = kstop * window
                    hi = np.int64(0x7FFFFFFFFFFFFFFF)
                    base = np.int64(-1)
                    continue
                if k >= kend:
                    last[0] = tmax
                    return i
                lo = k * window
                hi = lo + window
                base = (k - kbase) * fs
            if base < 0:
                continue
            xx = np.uint64(np.int64(e.x) - x0)
            yy = np.uint64(np.int64(e.y) - y0)
            idx = base + np.int64(yy) * w + np.int64(xx)
            flat[idx if (xx < uw) & (yy < uh) else sink] = True
        last[0] = tmax
        return ev.size


# ----------------------------------------------------------------------------------- helpers
def _zeros(nbytes: int) -> np.ndarray:
    """A zeroed bool buffer; large ones are marked for transparent huge pages first.

    ``np.zeros`` of a large block gets fresh (kernel-zeroed) pages from the OS, so nothing is
    written until the frames are; with 2 MiB pages the first-touch faults of a 180 MB frame stack
    cost ~20 ms instead of ~90 ms (measured on the 2-core development machine).
    """
    buf = np.zeros(nbytes, dtype=bool)
    if nbytes >= (8 << 20):
        machine.advise(buf.ctypes.data, nbytes, machine.MADV_HUGEPAGE)  # a failure only costs speed
    return buf


def _check_window(window_us) -> int:
    try:
        win = int(window_us)
    except (TypeError, ValueError):
        raise UserError(f"frame window must be a whole number of microseconds, got {window_us!r}") from None
    if win <= 0 or win != window_us:
        raise UserError(f"frame window must be a positive whole number of microseconds, got {window_us!r}")
    return win


def _check_region(sensor_size, roi) -> tuple[int, int, int, int]:
    try:
        W, H = (int(v) for v in sensor_size)
    except (TypeError, ValueError):
        raise UserError(f"sensor_size must be (width, height), got {sensor_size!r}") from None
    if roi is None:
        return 0, 0, W, H
    from neuromap.frames.roi import check_roi

    return check_roi(roi, (W, H))


def _check_events(events) -> np.ndarray:
    names = getattr(getattr(events, "dtype", None), "names", None) or ()
    if not isinstance(events, np.ndarray) or not {"t", "x", "y"} <= set(names) or events.ndim != 1:
        raise UserError("events must be a 1-D structured array with integer fields t, x, y")
    for f in ("t", "x", "y"):
        if events.dtype[f].kind not in "iu":
            raise UserError(f"event field {f!r} must be integer, got {events.dtype[f]}")
    return events


def _threads(threads, n_events: int) -> int:
    if threads is None:
        return 1
    n = int(threads)
    if n <= 0:  # 0 or negative: one per available core
        n = machine.usable_cores()
    return max(1, min(n, 64))


def bin_events_numpy(events: np.ndarray, sensor_size: tuple[int, int], window_us: int = 40_000, *,
                     roi: tuple[int, int, int, int] | None = None, num_frames: int | None = None) -> np.ndarray:
    """The definition, as a plain numpy scatter (the reference :func:`bin_events` is tested against).

    Same arguments and result as :func:`bin_events`; 5-20 M events/s.
    """
    events = _check_events(events)
    win = _check_window(window_us)
    x0, y0, w, h = _check_region(sensor_size, roi)
    if num_frames is None:
        num_frames = max(int(events["t"].max()) // win + 1, 0) if events.size else 0

    memory.check(int(num_frames) * w * h + _NUMPY_EVENT_BYTES * events.size,
                 f"a stack of {int(num_frames):,} frames of {w}x{h}")
    t = events["t"].astype(np.int64)
    out = np.zeros((int(num_frames), h, w), dtype=bool)
    if not t.size:
        return out
    x = events["x"].astype(np.int64) - x0
    y = events["y"].astype(np.int64) - y0
    k = np.floor_divide(t, win)
    keep = (x >= 0) & (x < w) & (y >= 0) & (y < h) & (k >= 0) & (k < num_frames)
    out.reshape(-1)[(k[keep] * h + y[keep]) * w + x[keep]] = True
    return out


def bin_events(events: np.ndarray, sensor_size: tuple[int, int], window_us: int = 40_000, *,
               roi: tuple[int, int, int, int] | None = None, num_frames: int | None = None,
               threads: int | None = None) -> np.ndarray:
    """Bin ``events`` into a boolean stack ``(frames, height, width)``, polarities merged.

    ``roi = (x, y, w, h)`` crops to that window first (events outside are dropped) and the result
    is ``(frames, h, w)``; the region must lie inside ``sensor_size = (width, height)``.
    ``num_frames`` defaults to enough frames for the latest event (``max(t) // window_us + 1``);
    frames past the last event are empty, events past ``num_frames`` are dropped. ``events`` is a
    structured array with integer fields ``t`` (µs), ``x``, ``y`` (any order; time-sorted is the
    fast path). ``threads``: None or 1 frames on the calling thread; n > 1 splits a time-sorted
    stream into n runs of whole frames framed in parallel (0: one per core).
    """
    events = _check_events(events)
    win = _check_window(window_us)
    x0, y0, w, h = _check_region(sensor_size, roi)
    if _nb is None:  # pragma: no cover
        return bin_events_numpy(events, sensor_size, win, roi=roi, num_frames=num_frames)
    t = events["t"]
    n = int(events.size)
    auto = num_frames is None
    if auto:  # t[-1] is the latest time if sorted; the sorted kernel checks that
        num_frames = max(int(t[-1] // win) + 1, 0) if n else 0
    nf = int(num_frames)
    if nf < 0:
        raise UserError(f"number of frames must be >= 0, got {num_frames}")
    fs = w * h

    memory.check(nf * fs + _SINK, f"a stack of {nf:,} frames of {w}x{h}")
    flat = _zeros(nf * fs + _SINK)
    out = flat[: nf * fs].reshape(nf, h, w)
    if n == 0 or fs == 0 or (nf == 0 and not auto):
        return out
    ev = events if events.flags.c_contiguous or events.flags.f_contiguous else np.ascontiguousarray(events)
    nt = _threads(threads, n)
    if nf == 0:
        ok = False
    elif nt == 1:
        ok = _frame_sorted(ev, 0, n, win, x0, y0, w, h, 0, nf, False, flat, flat.size - 1) == 0
    else:
        kb = np.linspace(0, nf, nt + 1).round().astype(np.int64)
        ib = np.searchsorted(t, kb * win)
        ib[0], ib[-1] = 0, n
        with ThreadPoolExecutor(nt) as pool:
            res = list(pool.map(lambda j: _frame_sorted(ev, int(ib[j]), int(ib[j + 1]), win, x0, y0, w, h,
                                                        int(kb[j]), int(kb[j + 1]), j < nt - 1, flat,
                                                        nf * fs + j * _LINE),
                                range(nt)))
        ok = all(r == 0 for r in res)
    if not ok:  # not time-sorted: frame in any order
        if auto:
            nf2 = max(int(t.max() // win) + 1, 0)
            memory.check(nf2 * fs + _SINK, f"a stack of {nf2:,} frames of {w}x{h}")
            if nf2 != nf:
                nf = nf2
                del out, flat       # the stack sized by the last event is given back before the new one
                flat = _zeros(nf * fs + _SINK)
                out = flat[: nf * fs].reshape(nf, h, w)
            else:
                flat[:] = False
        else:
            flat[:] = False
        _frame_any(ev, win, x0, y0, w, h, nf, flat)
    return out


# --------------------------------------------------------------------------------- streaming
class FrameStream:
    """Frames from a stream of event chunks, incrementally, with bounded memory.

    Feed time-sorted chunks (structured event arrays; chunk boundaries anywhere, including inside
    a frame or between events of the same timestamp) with :meth:`push`, then call :meth:`finish`;
    each returns the list of frame blocks completed so far, ``(start, frames)`` with ``frames`` a
    ``(n, h, w)`` bool array (or its Andpool/Orpool with ``pool=b``, ``(n, h//b, w//b)``) and
    ``start`` the index of its first frame. Concatenated in order, the blocks are exactly
    ``bin_events(all_events, sensor_size, window_us, roi=roi, num_frames=num_frames)`` (pooled
    if asked): empty frames for gaps included, frame k covering ``[k*window_us, (k+1)*window_us)``.

    A frame is emitted as soon as an event of a later frame arrives (so the last frame of a chunk
    waits for the next chunk). With ``skip_empty=True`` the empty frames of a gap past the pending
    ones are not emitted (the next block's ``start`` jumps over them), so gaps cost nothing. Memory: at most ``block_frames`` frames are pending; a block never
    exceeds ``block_frames`` frames (gaps are emitted as blocks of empty frames). An event earlier
    than an emitted frame raises :class:`UserError` (time went backwards); order within the pending
    frames does not matter.

    :meth:`push` and :meth:`finish` return all the blocks a chunk completes at once: a chunk that
    spans many frames (1 M events of a recording in ns span 30,000 40 ms frames) returns them all,
    copies of its frames held together. :meth:`iter_push`, :meth:`iter_finish` and :meth:`blocks`
    (what :func:`iter_frame_blocks`, :func:`iter_frames` and :mod:`neuromap.preprocess` use) hand
    over one block at a time, so that at most the pending frames and the block taken are held.
    """

    def __init__(self, sensor_size: tuple[int, int], window_us: int = 40_000,
                 roi: tuple[int, int, int, int] | None = None, *, num_frames: int | None = None,
                 pool: int | None = None, pool_op: str = "and", block_frames: int = 32,
                 source: str = "events", skip_empty: bool = False):
        self.window_us = _check_window(window_us)
        self.roi = _check_region(sensor_size, roi)
        self.num_frames = None if num_frames is None else int(num_frames)
        if self.num_frames is not None and self.num_frames < 0:
            raise UserError(f"number of frames must be >= 0, got {num_frames}")
        if pool is not None and int(pool) < 1:
            raise UserError(f"pool block size must be >= 1, got {pool}")
        if pool_op not in ("and", "or"):
            raise UserError(f"pool_op must be 'and' or 'or', got {pool_op!r}")
        self.pool = None if pool is None else int(pool)
        self.pool_op = pool_op
        self.block_frames = max(1, int(block_frames))
        self.source = source
        self.skip_empty = bool(skip_empty)
        _, _, w, h = self.roi
        self._fs = w * h

        memory.check(2 * self.block_frames * self._fs, f"{source}: a block of {self.block_frames} frames of {w}x{h}")
        self._flat = np.zeros(self.block_frames * self._fs + _SINK, dtype=bool)
        self._kbase = 0             # index of the first pending frame
        self._last = np.zeros(1, dtype=np.int64)
        self._done = False
        self.n_events = 0
        self.n_emitted = 0

    # -- internals
    @property
    def _kstop(self) -> int:
        return self.num_frames if self.num_frames is not None else np.iinfo(np.int64).max // 2

    def _frames(self, n: int) -> np.ndarray:
        _, _, w, h = self.roi
        return self._flat[: n * self._fs].reshape(n, h, w)

    def _out(self, frames: np.ndarray) -> np.ndarray:
        if self.pool is None:
            return frames.copy()
        from neuromap.pooling import andpool, orpool

        return (andpool if self.pool_op == "and" else orpool)(frames, self.pool)

    def _touched(self) -> int:
        """Pending frames that may hold events: those up to the frame of the latest timestamp."""
        kcur = min(int(self._last[0]) // self.window_us, self._kstop)
        return int(min(max(kcur - self._kbase + 1, 0), self.block_frames))

    def _emit(self, n: int):
        """Emit the first ``n`` pending frames (returned as one block, or None for n <= 0) and slide
        the touched rest down to the front."""
        if n <= 0:
            return None
        block = (self._kbase, self._out(self._frames(n)))
        fs = self._fs
        touched = self._touched()
        m = max(touched - n, 0)
        if m:
            self._flat[: m * fs] = self._flat[n * fs: (n + m) * fs]
        if touched > m:
            self._flat[m * fs: touched * fs] = False
        self._kbase += n
        self.n_emitted += n
        return block

    def _emit_upto(self, k: int) -> Iterator[tuple[int, np.ndarray]]:
        """Emit every frame before frame ``k`` (pending ones, then empty ones past the buffer)."""
        block = self._emit(min(k - self._kbase, self.block_frames))
        if block is not None:
            yield block
            del block               # (held by the taker, if at all: not while the next one is made)
        yield from self._emit_empty(k)

    def _emit_empty(self, upto: int) -> Iterator[tuple[int, np.ndarray]]:
        """Emit empty frames from the (empty) pending base up to frame ``upto`` (exclusive); with
        ``skip_empty`` they are only counted (a gap costs nothing)."""
        _, _, w, h = self.roi
        if self.skip_empty and upto > self._kbase:
            self.n_emitted += upto - self._kbase
            self._kbase = upto
            return
        while self._kbase < upto:
            n = min(self.block_frames, upto - self._kbase)
            z = np.zeros((n, h, w), dtype=bool)
            start = self._kbase
            self._kbase += n
            self.n_emitted += n
            yield start, (self._out(z) if self.pool is not None else z)

    # -- API
    def push(self, chunk: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Add a chunk of events; return the frame blocks completed by it, all of them at once (a
        chunk spanning N frames returns N frames: use :meth:`iter_push` to hold one block at a time)."""
        return list(self.iter_push(chunk))

    def iter_push(self, chunk: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
        """:meth:`push` as a generator: each block is framed when the previous one has been taken,
        so at most one block (``block_frames`` frames) is held whatever the chunk's time span (a
        1 M-event chunk of a recording in ns spans 30,000 frames: 10 GB as one list of 600x600
        frames). The stream's state advances as the blocks are taken: consume it fully before the
        next call."""
        if self._done:
            raise UserError(f"{self.source}: frame stream already finished")
        chunk = _check_events(chunk)
        if chunk.size == 0:
            return
        if not (chunk.flags.c_contiguous or chunk.flags.f_contiguous):
            chunk = np.ascontiguousarray(chunk)
        self.n_events += int(chunk.size)
        win = self.window_us
        x0, y0, w, h = self.roi
        i = 0
        while i < chunk.size:
            if _nb is None:  # pragma: no cover
                r = self._push_numpy(chunk, i)
            else:
                r = _frame_chunk(chunk, i, win, x0, y0, w, h, self._kbase, self.block_frames,
                                 self._kstop, self._flat, self._last)
            if r < 0:
                j = -r - 1
                raise UserError(f"{self.source}: timestamps decrease at event {self.n_events - chunk.size + j} "
                                f"(t = {int(chunk['t'][j])} us lies in frame {int(chunk['t'][j]) // win}, "
                                f"already emitted)")
            if r < chunk.size:  # event r belongs to a frame past the pending ones: emit up to it
                yield from self._emit_upto(int(chunk["t"][r]) // win)
            i = r
        # frames before the one holding the latest event are complete
        yield from self._emit_upto(min(int(self._last[0]) // win, self._kstop))

    def _push_numpy(self, chunk, i0):
        """numpy twin of ``_frame_chunk`` (used only where numba is missing; same contract)."""
        win = self.window_us
        x0, y0, w, h = self.roi
        t = chunk["t"][i0:].astype(np.int64)
        k = np.floor_divide(t, win)
        kend = self._kbase + self.block_frames
        back = np.flatnonzero((t >= 0) & (t < self._kbase * win))
        over = np.flatnonzero((k >= kend) & (k < self._kstop))
        stop = int(min(back[0] if back.size else t.size, over[0] if over.size else t.size))
        seen = t[: stop + 1] if over.size and over[0] == stop else t[:stop]
        if seen.size:
            self._last[0] = max(int(self._last[0]), int(seen.max()))
        x = chunk["x"][i0:i0 + stop].astype(np.int64) - x0
        y = chunk["y"][i0:i0 + stop].astype(np.int64) - y0
        kk = k[:stop]
        keep = (x >= 0) & (x < w) & (y >= 0) & (y < h) & (t[:stop] >= 0) & (kk < self._kstop)
        self._flat[((kk[keep] - self._kbase) * h + y[keep]) * w + x[keep]] = True
        if back.size and back[0] == stop:
            return -(i0 + stop + 1)
        return i0 + stop

    def finish(self) -> list[tuple[int, np.ndarray]]:
        """End of the stream: return the remaining frames (up to ``num_frames`` if it was given)."""
        return list(self.iter_finish())

    def iter_finish(self) -> Iterator[tuple[int, np.ndarray]]:
        """:meth:`finish` as a generator (one block at a time, like :meth:`iter_push`)."""
        if self._done:
            return
        self._done = True
        if self.num_frames is not None:
            total = self.num_frames
        else:
            total = int(self._last[0]) // self.window_us + 1 if self.n_events else 0
        yield from self._emit_upto(total)

    def blocks(self, chunks: Iterable[np.ndarray]) -> Iterator[tuple[int, np.ndarray]]:
        """Generator over ``(start, frames)`` blocks for an iterable of chunks (then :meth:`finish`),
        one block held at a time."""
        for chunk in chunks:
            yield from self.iter_push(chunk)
        yield from self.iter_finish()


def iter_frame_blocks(chunks: Iterable[np.ndarray], sensor_size: tuple[int, int], window_us: int = 40_000,
                      roi: tuple[int, int, int, int] | None = None, **kw) -> Iterator[tuple[int, np.ndarray]]:
    """``(start, frames)`` blocks of the frames of a chunked event stream; see :class:`FrameStream`
    for the keyword arguments (``num_frames``, ``pool``, ``pool_op``, ``block_frames``, ``source``)."""
    return FrameStream(sensor_size, window_us, roi, **kw).blocks(chunks)


def iter_frames(chunks: Iterable[np.ndarray], sensor_size: tuple[int, int], window_us: int = 40_000,
                roi: tuple[int, int, int, int] | None = None, **kw) -> Iterator[np.ndarray]:
    """The frames of a chunked event stream one at a time (``(h, w)`` bool, or pooled with
    ``pool=b``), frame 0 first: the same frames as :func:`bin_events` on the concatenation."""
    for _, block in iter_frame_blocks(chunks, sensor_size, window_us, roi, **kw):
        yield from block
