r"""Decoding one Prophesee DAT file with two decoder processes at once, in stripes.

expelliarmus decodes on one core. A file of at least two stripes (two chunks each) that is in the
page cache is decoded by two workers of :mod:`neuromap.events.io._sandbox` side by side: worker
:math:`i` decodes stripes :math:`i, i + 2, \ldots` (:func:`decode_stripes`, in the worker) and
steps over the other's, and the parent takes the stripes in turn (:func:`striped`), so in file
order. Each stripe starts where expelliarmus' sequential decoding has its
:math:`(j \cdot \mathrm{size})`-th event, with the decoder's state there, so the batches (and the
errors) are the sequential ones. Measurements: ``benchmarks/README.md`` ("two decoders side by
side").
"""
from __future__ import annotations

import inspect
import os
from typing import Iterator, Optional, Union

import numpy as np

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.io import _sandbox
from neuromap.events.io._lend import Batch
from neuromap.events.io._threads import in_page_cache


# ------------------------------------------------------------------------- the parent's side
#: Striped decoding (:func:`striped`): stripes of at least this many events, and at least two
#: chunks; files of fewer than two stripes are decoded by one worker. (Measured on 20 M-event
#: files, 1 M-event chunks, median ms per million events: DAT 3.00 with two-chunk stripes, 3.25
#: with four, 3.66 with one worker; EVT 2.0 2.71, 2.84 and 3.27.)
STRIPE_MIN_EVENTS = 2_000_000


def stripe_events(chunk_events: int, events: int, path=None) -> Optional[int]:
    """Events per stripe for :func:`striped` decoding of a file of about ``events`` events read in
    ``chunk_events`` chunks (a multiple of it), or None when one worker should decode it: a file
    of fewer than two stripes, chunks larger than a slot (the decoder's batches must be the
    chunks), or a file ``path`` not in the page cache (:func:`neuromap.events.io._threads.in_page_cache`)."""
    n = int(chunk_events)
    if n < 1 or n * EVENT_DTYPE.itemsize > _sandbox.SLOT_BYTES:
        return None
    size = n * max(2, -(-STRIPE_MIN_EVENTS // n))
    if events < 2 * size or (path is not None and not in_page_cache(path)):
        return None
    return size


def striped(kind: str, path, chunk_events: int, size: int, *, source: str, label: str,
            wraps32: bool = False, check=None) -> Iterator[Union[dict, np.ndarray, tuple, Batch]]:
    r"""What :func:`~neuromap.events.io._sandbox.stream` yields, decoded by two workers side by
    side: worker :math:`i` decodes stripes :math:`i, i + 2, \ldots` of ``size`` events
    (:func:`decode_stripes` says how each finds its stripes and the decoder's state at their
    start), and the stripes are yielded in turn, so in file order. With ``wraps32`` (DAT), t of
    stripe :math:`j > 0` comes decoded from zero 32-bit wraps and
    :math:`2^{32} \lfloor t_{\mathrm{prev}} / 2^{32} \rfloor` is added in place
    (:math:`t_{\mathrm{prev}}`: the last timestamp before the stripe). ``check`` = (W, H,
    max_gap): each decoder also checks its batches' records where they lie, while they are in its
    cache (:func:`neuromap.events.io._lend.check_batch`; ``Batch.checked`` says it passed), so that
    the registry looks only at their first and last timestamps. Why: expelliarmus decodes on one
    core; two decoders on a 2-core machine cut the read's wall time (benchmarks/README.md)."""
    workers = [_sandbox._acquire()]
    try:
        workers.append(_sandbox._acquire())
    except BaseException:
        _sandbox._release(workers[0])
        raise
    if any(w.shm is None for w in workers):      # no shared memory here: one worker
        for w in workers:
            _sandbox._release(w)
        yield from _sandbox.stream(kind, path, chunk_events, source=source, label=label)
        return
    gens, peers = [], list(workers)
    try:
        for i, w in enumerate(workers):
            _sandbox._request(w, {"kind": kind, "path": str(path), "chunk": int(chunk_events),
                                  "stripes": [i, len(workers), int(size)],
                                  **({"check": [int(check[0]), int(check[1]), int(check[2] or 0)]} if check else {})},
                              source, label)
            gens.append(_sandbox._replies(w, source, label, peers=peers))
        j, last_t = 0, None
        while True:
            base = (last_t >> 32) << 32 if wraps32 and j and last_t else 0
            for item in gens[j % 2]:
                if isinstance(item, dict) and "stripe" in item:
                    if item["stripe"] != j:
                        raise UserError(f"{source}: internal: the {label} decoders' stripes came out of order")
                    break
                if wraps32:             # (only DAT needs the timestamps here)
                    t = _times(item)
                    if t is not None and len(t):
                        if base:
                            t += base
                        last_t = int(t[-1])
                    del t
                yield item
                del item
            else:
                break                   # the end of the file: this decoder has no stripe j
            j += 1
        for _ in gens[(j + 1) % 2]:     # the other one has none after it either: read its end
            raise UserError(f"{source}: internal: a {label} decoder went on past the end of the file")
    finally:
        for k, w in enumerate(workers):
            if k >= len(gens) or inspect.getgeneratorstate(gens[k]) == inspect.GEN_CREATED:
                w.kill()                # (its generator never ran, so it would not)
            else:
                gens[k].close()


def _times(item) -> Optional[np.ndarray]:
    if isinstance(item, Batch):
        return item.cols[0]
    if isinstance(item, tuple):
        return item[0]
    if isinstance(item, np.ndarray):
        return item["t"]
    return None


# ------------------------------------------------------------------------- the worker's side
def decode_stripes(encoding: str, read, rec, cargo, fpath, fd, batches, first: int, step: int, size: int,
                   check=None):
    r"""Decode stripes ``first``, ``first + step``, ... of a DAT file, each ``size`` events (the
    last one shorter), and step over the others' stripes: ``step`` decoder processes, each given
    another ``first``, decode one file side by side (the parent takes their stripes in turn,
    :func:`striped`). ``batches(k)`` decodes k events from ``cargo``'s position into the slots.
    Yields each stripe's batches, then ``{"stripe": j}``; returns at the end of the file.

    A stripe starts where expelliarmus' sequential decoding would have its ``(j * size)``-th event
    and with its state there, so the batches are the ones it decodes (``size`` is a multiple of
    the batch size), errors included: events are 8-byte words, so stripe :math:`j` starts at byte
    :math:`b_0 + 8 j \cdot \mathrm{size}`, with ``last_t`` = the low 32 bits of the word before;
    the count of 32-bit wraps of t before it is not known here, so t is decoded from zero wraps
    and the parent adds :math:`2^{32} \lfloor t_{\mathrm{prev}} / 2^{32} \rfloor`, with
    :math:`t_{\mathrm{prev}}` the previous stripe's last timestamp (what expelliarmus' wrap count
    is at that event). (EVT 2.0 is decoded in neuromap's process: :mod:`neuromap.events.io._evt2_kernel`.)

    ``check``: run on each batch before it is handed over
    (:func:`neuromap.events.io._worker._batch_check`).
    """
    import ctypes

    if encoding != "dat":
        raise ValueError(f"internal: {encoding} is not decoded in stripes")
    info = cargo.events_info
    info.start_byte, info.dim = 0, 0      # a call for 0 events: skips the header, as expelliarmus does
    status = read(fpath, np.empty(1, rec), ctypes.byref(cargo), ctypes.c_size_t(1))
    if status != 0:
        raise ValueError(f"the {encoding.upper()} decoder cannot read the file's header")
    if fd is None:
        raise ValueError("cannot open the file to decode it in stripes")
    pos = int(info.start_byte)
    end = os.fstat(fd).st_size
    end = pos + (end - pos) // 8 * 8
    j = 0
    while pos < end:
        if j % step == first:
            info.start_byte, info.finished = pos, 0
            prev = os.pread(fd, 8, pos - 8) if j else b"\0" * 8
            cargo.last_t, cargo.time_ovfs = int.from_bytes(prev[:4], "little"), 0
            n = 0
            for b in batches(size):
                n += b.n
                if check is not None:
                    check(b)
                yield b
            yield {"stripe": j}
            if n < size:
                return
            pos = int(info.start_byte)
        else:
            pos += 8 * size
        j += 1
