"""The decoder side of :mod:`neuromap.events.io._sandbox`: runs in a child process, never in neuromap's.

Over 400 lines because the whole worker side lives here: the zygote, the request loop, the
shared-memory slot protocol and every native decoder's adapter; the zygote imports only this
module, so splitting it would only move imports into the sandboxed interpreter.

Measured on damaged files (random byte mutations of small valid files): ``aedat`` 2.3 aborts the
interpreter on about 1 in 100 ("panic in a destructor during cleanup", SIGABRT) and raises a Rust
``PanicException`` (a BaseException) on about 1 in 10; ``dv-processing`` 2.0.4 loops forever on
some; HDF5 2.0.0 (in h5py 3.16) loops forever, holding the GIL, on a file with three bytes shifted.
So each decoder runs here, with stdout/stderr sent to /dev/null and an address-space limit, and
talks to the parent over a socket. Workers are forked from a *zygote* (:func:`zygote_main`): one
clean interpreter per neuromap process that has imported numpy and the decoders, so a new worker
costs one fork (tens of ms) instead of an interpreter start (seconds), and nothing of the user's
program (its ``__main__``) is re-imported.

Protocol (see :func:`serve`): the parent sends a JSON request; the worker answers with records:
``b"K"`` (the decoder's own records or four columns, as it produced them, in a shared-memory slot:
the parent packs them into EVENT_DTYPE and validates them in one pass straight out of the slot,
then acknowledges it, while the worker decodes the next batch into another slot; HDF5 writes
straight into the slot, aedat's records are copied in, each batch to its place in the slot, never
joined first), ``b"S"`` (EVENT_DTYPE events in a slot),
``b"C"`` + raw EVENT_DTYPE bytes, or ``b"J"`` + json
(a header dict, then ``{"end": true}`` or ``{"error": "..."}``), then waits for the next request.
"""
from __future__ import annotations

import json
import os
import struct

import numpy as np

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.io._sandbox import N_SLOTS, SLOT_BYTES

try:  # imported here so that the zygote has them loaded once
    import aedat as _aedat
except Exception:  # pragma: no cover - reported when used
    _aedat = None
try:
    import h5py as _h5py  # noqa: F401  (preloaded for neuromap.io.hdf5's decoder side)
except Exception:  # pragma: no cover
    _h5py = None

#: Address-space cap for the decoder process (bytes).
ADDRESS_SPACE_LIMIT = 16 * 2 ** 30
def zygote_main(ctl_fd: int, expected: str = "") -> None:
    """The zygote: a clean interpreter with numpy, the decoders and every module a worker runs
    imported, that forks one worker per request. A request is one byte plus a socket (and
    optionally a shared-memory file descriptor) passed with SCM_RIGHTS; the reply is the worker's
    pid (8 bytes), or :data:`~neuromap.events.io._sandbox.STALE` when the reader sources on disk are
    not the ones the parent imported (``expected``, :data:`neuromap.events.io.CODE_FINGERPRINT`).
    Exits when the control socket closes (its parent is gone)."""
    import signal
    import socket
    import struct
    from multiprocessing.connection import Connection

    from neuromap.events.io import CODE_FINGERPRINT, hdf5  # noqa: F401  (workers never import later code)
    from neuromap.events.io._sandbox import STALE

    stale = bool(expected and CODE_FINGERPRINT and expected != CODE_FINGERPRINT)
    _quiet()
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # workers are reaped automatically
    ctl = socket.socket(fileno=ctl_fd)
    while True:
        try:
            msg, fds, _, _ = socket.recv_fds(ctl, 16, 4)
        except (OSError, InterruptedError):
            os._exit(0)
        if not msg:
            os._exit(0)
        if not fds:
            continue
        if stale:
            for fd in fds:
                os.close(fd)
            try:
                ctl.sendall(STALE)
            except OSError:
                os._exit(0)
            continue
        pid = os.fork()
        if pid == 0:
            try:
                ctl.close()
                for fd in fds[2:]:
                    os.close(fd)
                signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                serve(Connection(fds[0]), fds[1] if len(fds) > 1 else None)
            finally:
                os._exit(0)
        for fd in fds:
            os.close(fd)
        try:
            ctl.sendall(struct.pack("<q", pid))
        except OSError:
            os._exit(0)


#: Smaller arrays go through the socket with the rest of the reply (one message for a small file).
SHM_MIN_BYTES = 1 << 20


def serve(conn, shm_fd=None) -> None:
    """Worker main loop.

    Requests are JSON ``{"kind", "path", "chunk"}`` messages; ``b"A" + slot`` messages from the
    parent free a shared-memory slot. Replies are batched: one ``send_bytes`` carries several
    records ``tag (1 byte) + length (8 bytes, little endian) + payload``, flushed at
    :data:`FLUSH_BYTES` and at the end of each file, so a small file costs one round trip. With a
    shared-memory file (``shm_fd``), the events go through its slots (:class:`Slots`): decoders
    that can write into a buffer decode straight into a slot (:class:`InSlot`), the others' arrays
    are copied in (:class:`_Filler`, or record ``b"S"`` for EVENT_DTYPE arrays); without it, or
    for arrays too big for a slot, as ``b"C"`` records.
    """
    _quiet()
    _limit_memory()
    shm = None
    if shm_fd is not None:
        try:
            import mmap

            shm = mmap.mmap(shm_fd, SLOT_BYTES * N_SLOTS)
        except (OSError, ValueError):
            shm = None
        os.close(shm_fd)
    slots = Slots(conn, shm) if shm is not None else None
    while True:
        try:
            msg = conn.recv_bytes()
        except (EOFError, OSError):
            return
        if msg[:1] == b"A":
            if slots is not None:
                slots.acked(msg[1])
            continue
        try:
            req = json.loads(msg.decode())
            kind, path, chunk = req["kind"], req["path"], int(req["chunk"])
        except (ValueError, KeyError, TypeError):
            continue
        out = _Out(conn)
        chunk = max(64, chunk)
        if slots is not None:
            slots.begin(out)
        filler = _Filler(slots, chunk) if slots is not None else None
        try:
            decoder = _DECODERS[kind]
            items = (decoder(path, chunk, slots=slots) if getattr(decoder, "direct", False)
                     else decoder(path, chunk))
            for item in _batched(items, chunk, keep_columns=slots is not None):
                if isinstance(item, InSlot):
                    if filler is not None:
                        filler.flush()
                    slots.send(item)
                    continue
                if isinstance(item, Struct):
                    if filler is not None:
                        filler.add(item)
                        continue
                    a = item.arr
                    item = tuple(a[nm] for nm in item.names)
                elif isinstance(item, tuple) and filler is not None:
                    filler.add_columns(item)     # columns: copied into the slots as they come
                    continue
                elif filler is not None:
                    filler.flush()
                if isinstance(item, tuple):   # small columns (or no shared memory): packed here
                    item = _to_events(*item)
                if not isinstance(item, np.ndarray):
                    out.add(b"J", json.dumps(item).encode())
                    continue
                item = np.ascontiguousarray(item)
                if slots is not None and SHM_MIN_BYTES <= item.nbytes <= SLOT_BYTES:
                    slot = slots.take()
                    slots.bytes(slot, item.nbytes)[:] = item.view(np.uint8)
                    out.add(b"S", struct.pack("<BQ", slot, item.size))
                    out.flush()
                    slots.sent(slot)
                else:
                    out.add(b"C", memoryview(item.view(np.uint8)))
            if filler is not None:
                filler.flush()
            out.add(b"J", b'{"end": true}')
            out.flush()
        except (KeyboardInterrupt, SystemExit):
            return
        except UserError as exc:   # a reader's own diagnosis, passed on word for word
            try:
                out.add(b"J", json.dumps({"user_error": str(exc)}).encode())
                out.flush()
            except Exception:
                return
        except (EOFError, OSError) as exc:
            if isinstance(exc, OSError) and not isinstance(exc, (BrokenPipeError, ConnectionError)):
                try:   # a decoder's OSError (a damaged file), not the socket's
                    out.add(b"J", json.dumps({"error": _describe(exc)}).encode())
                    out.flush()
                    continue
                except Exception:
                    return
            return
        except BaseException as exc:  # noqa: B902 - Rust panics are BaseExceptions
            try:
                out.add(b"J", json.dumps({"error": _describe(exc)}).encode())
                out.flush()
            except Exception:
                return
        finally:
            if slots is not None:
                slots.end()


class Slots:
    """The worker's side of the shared-memory slots: which are free, and writable views of them.

    A slot is taken (:meth:`take`, waiting for the parent's ``b"A"`` acknowledgements while none
    is free), filled, then handed over (:meth:`send`, record ``b"K"``); the parent acknowledges it
    once it has packed the events out. Slots taken during a request but never handed over (the
    decoder failed) are free again at its end (:meth:`end`)."""

    def __init__(self, conn, shm):
        self.conn, self.shm = conn, shm
        self.pending: set[int] = set()     # handed over, not yet acknowledged
        self.free = list(range(N_SLOTS))
        self.out = None

    def begin(self, out) -> None:
        self.out = out

    def end(self) -> None:
        self.free = [s for s in range(N_SLOTS) if s not in self.pending]
        self.out = None

    def acked(self, slot: int) -> None:
        self.pending.discard(slot)
        if slot < N_SLOTS and slot not in self.free:
            self.free.append(slot)

    def take(self) -> int:
        while not self.free:          # the parent frees slots as it packs them
            self.out.flush()
            ack = self.conn.recv_bytes()
            if ack[:1] == b"A":
                self.acked(ack[1])
        return self.free.pop(0)

    def give_back(self, slot: int) -> None:
        if slot not in self.free:
            self.free.insert(0, slot)

    def bytes(self, slot: int, nbytes: int) -> np.ndarray:
        return np.frombuffer(self.shm, dtype=np.uint8, count=nbytes, offset=slot * SLOT_BYTES)

    def view(self, slot: int, dtype, n: int) -> np.ndarray:
        """A writable array of ``n`` elements of ``dtype`` at the start of ``slot``."""
        return np.frombuffer(self.shm, dtype=dtype, count=n, offset=slot * SLOT_BYTES)

    def columns(self, slot: int, dtypes, n: int) -> list:
        """Writable views for ``n`` rows of columns of ``dtypes``, one after the other in ``slot``."""
        off, views = slot * SLOT_BYTES, []
        for d in dtypes:
            d = np.dtype(d)
            views.append(np.frombuffer(self.shm, dtype=d, count=n, offset=off))
            off += n * d.itemsize
        return views

    def sent(self, slot: int) -> None:
        self.pending.add(slot)

    #: bytes per slot
    slot_bytes = SLOT_BYTES

    @staticmethod
    def filled(slot: int, n: int, dtype=None, names=None, columns=None, cap=None) -> "InSlot":
        """What a decoder yields after writing ``n`` events into ``slot`` (see :class:`InSlot`)."""
        return InSlot(slot, n, dtype, names, columns, cap)

    def send(self, item: "InSlot") -> None:
        """Hand a filled slot over (record ``b"K"``)."""
        if item.columns is not None:
            msg = {"slot": item.slot, "n": item.n, "dtypes": [np.dtype(d).str for d in item.columns]}
            if item.cap is not None and item.cap != item.n:
                msg["cap"] = item.cap    # the columns lie ``cap`` rows apart
        else:
            dt = item.dtype
            descr = {"names": list(dt.names), "formats": [dt[f].str for f in dt.names],
                     "offsets": [dt.fields[f][1] for f in dt.names], "itemsize": dt.itemsize}
            msg = {"slot": item.slot, "n": item.n, "struct": descr, "fields": list(item.names)}
        self.out.add(b"K", json.dumps(msg).encode())
        self.out.flush()
        self.sent(item.slot)


class InSlot:
    """``n`` events a decoder wrote straight into a slot: records of ``dtype`` whose t, x, y, p
    fields are ``names``, or ``columns`` (dtypes of t, x, y, p, one after the other, each ``cap``
    rows long: ``n`` when not given)."""

    __slots__ = ("slot", "n", "dtype", "names", "columns", "cap")

    def __init__(self, slot: int, n: int, dtype=None, names=None, columns=None, cap=None):
        self.slot, self.n, self.columns = int(slot), int(n), columns
        self.cap = None if cap is None else int(cap)
        self.dtype = None if dtype is None else np.dtype(dtype)
        self.names = None if names is None else tuple(names)


class Struct:
    """A decoder's own structured array and the names of its t, x, y, p fields: the worker copies
    it into a shared-memory slot as it is (one contiguous copy, batches of exactly ``chunk``
    events), and the parent packs the fields into EVENT_DTYPE straight out of the slot."""

    __slots__ = ("arr", "names")

    def __init__(self, arr: np.ndarray, names):
        self.arr, self.names = arr, tuple(names)


class _Filler:
    """Fills shared-memory slots with Struct arrays (record ``b"K"`` with the dtype and names), or
    with column tuples (:meth:`add_columns`: each column copied to its place in the slot, so that
    a decoder's batches of any size fill slots of ``chunk`` events without being joined first)."""

    def __init__(self, slots: Slots, chunk: int):
        self.slots, self.chunk = slots, chunk
        self.slot, self.n, self.dtype, self.names = None, 0, None, None
        self.columns, self.cap, self.views = None, 0, None

    def add_columns(self, cols: tuple) -> None:
        dts = tuple(np.dtype(a.dtype) for a in cols)
        if self.slot is not None and self.columns != dts:
            self.flush()
        cap = max(1, min(self.chunk, SLOT_BYTES // sum(d.itemsize for d in dts)))
        size, k = len(cols[0]), 0
        while k < size:
            if self.slot is None:
                self.slot, self.n, self.dtype, self.names = self.slots.take(), 0, None, None
                self.columns, self.cap = dts, cap
                self.views = self.slots.columns(self.slot, dts, cap)
            m = min(size - k, self.cap - self.n)
            for dst, a in zip(self.views, cols):
                dst[self.n:self.n + m] = a[k:k + m]
            self.n += m
            k += m
            if self.n >= self.cap:
                self.flush()

    def add(self, item: "Struct") -> None:
        arr = np.ascontiguousarray(item.arr)
        if self.slot is not None and (self.columns is not None or arr.dtype != self.dtype or item.names != self.names):
            self.flush()
        size = arr.dtype.itemsize
        cap = min(self.chunk, SLOT_BYTES // size)
        src = arr.view(np.uint8).reshape(-1) if arr.size else arr.view(np.uint8)
        k = 0
        while k < arr.size:
            if self.slot is None:
                self.slot, self.n, self.dtype, self.names = self.slots.take(), 0, arr.dtype, item.names
                self.buf = self.slots.bytes(self.slot, cap * size)
            m = min(arr.size - k, cap - self.n)
            self.buf[self.n * size:(self.n + m) * size] = src[k * size:(k + m) * size]
            self.n += m
            k += m
            if self.n >= cap:
                self.flush()

    def flush(self) -> None:
        if self.slot is None:
            return
        if self.columns is not None:
            self.slots.send(InSlot(self.slot, self.n, columns=self.columns, cap=self.cap))
        else:
            self.slots.send(InSlot(self.slot, self.n, self.dtype, self.names))
        self.slot = self.buf = self.views = self.columns = None


#: Flush the reply buffer when it holds this many bytes.
FLUSH_BYTES = 4 << 20


class _Out:
    def __init__(self, conn):
        self.conn = conn
        self.parts: list = []
        self.size = 0

    def add(self, tag: bytes, payload) -> None:
        n = len(payload) if not isinstance(payload, memoryview) else payload.nbytes
        self.parts.append(tag + struct.pack("<Q", n))
        self.parts.append(payload)
        self.size += 9 + n
        if self.size >= FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        if self.parts:
            self.conn.send_bytes(b"".join(self.parts))
            self.parts, self.size = [], 0


def _quiet() -> None:
    fd = os.open(os.devnull, os.O_WRONLY)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _limit_memory() -> None:
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        cap = ADDRESS_SPACE_LIMIT if hard == resource.RLIM_INFINITY else min(ADDRESS_SPACE_LIMIT, hard)
        if soft == resource.RLIM_INFINITY or soft > cap:
            resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    except Exception:  # pragma: no cover - best effort
        pass


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    name = type(exc).__name__
    if isinstance(exc, MemoryError):
        return "MemoryError: the file's sizes are implausible"
    return (f"{name}: {text[:200]}" if text else name)


def _cat(parts):
    if len(parts) == 1:
        return parts[0]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))
    return _concat(parts)


def _concat(parts):
    """``np.concatenate`` of record arrays of one dtype as bytes (numpy copies a padded structured
    dtype field by field: 4-6x slower, :func:`neuromap.events.copy_events`)."""
    dt = parts[0].dtype
    if dt.names and all(p.dtype == dt for p in parts):
        raw = np.dtype((np.void, dt.itemsize))
        return np.concatenate([p.view(raw) for p in parts]).view(dt)
    return np.concatenate(parts)


def _cut(item, a: int, b: int):
    return tuple(c[a:b] for c in item) if isinstance(item, tuple) else item[a:b]


def _size(item) -> int:
    return len(item[0]) if isinstance(item, tuple) else item.size


def _batched(items, n: int, keep_columns: bool = False):
    """Pass dicts through; re-cut event arrays (or ``(t, x, y, p)`` column tuples, unless
    ``keep_columns``: the slot filler batches those) into pieces of exactly ``n`` events (the last
    one shorter), so that the parent's re-batching has nothing left to copy."""
    pending, size = [], 0
    for item in items:
        if isinstance(item, (Struct, InSlot)) or (keep_columns and isinstance(item, tuple)):
            # batched by the slot filler / the decoder
            if pending:
                yield _cat(pending)
                pending, size = [], 0
            yield item
            continue
        if isinstance(item, tuple):
            if pending and not isinstance(pending[0], tuple) or (pending and
                                                                 [c.dtype for c in pending[0]] != [c.dtype for c in item]):
                yield _cat(pending)
                pending, size = [], 0
            if not _size(item):
                continue
            pending.append(item)
            size += _size(item)
            if size >= n:
                buf = _cat(pending)
                k = 0
                while size - k >= n:
                    yield _cut(buf, k, k + n)
                    k += n
                pending = [_cut(buf, k, size)] if size > k else []
                size -= k
            continue
        if pending and isinstance(pending[0], tuple):
            yield _cat(pending)
            pending, size = [], 0
        if not isinstance(item, np.ndarray):
            if pending:
                yield _concat(pending) if len(pending) > 1 else pending[0]
                pending, size = [], 0
            yield item
            continue
        if not item.size:
            continue
        pending.append(item)
        size += item.size
        if size >= n:
            buf = _concat(pending) if len(pending) > 1 else pending[0]
            k = 0
            while buf.size - k >= n:
                yield buf[k:k + n]
                k += n
            pending = [buf[k:]] if buf.size > k else []
            size = buf.size - k
    if pending:
        yield _cat(pending)


def _to_events(t, x, y, p) -> np.ndarray:
    out = np.empty(len(t), dtype=EVENT_DTYPE)
    out["t"] = t          # uint64 -> int64 wraps: huge values come out negative and are refused
    out["x"] = x          # int16 -> uint16 wraps: negative values land outside any sensor
    out["y"] = y
    out["p"] = p          # uint8 -> int8: anything but 0/1 is refused by the parent
    return out


def _decode_aedat4(path: str, chunk: int, slots=None):
    """aedat's packets of the file's first event stream (for the files neuromap's own kernels do not
    read: :mod:`neuromap.events.io.aedat4`)."""
    if _aedat is None:
        raise RuntimeError("the 'aedat' package is not installed (pip install aedat)")
    decoder = None
    try:
        decoder = _aedat.Decoder(path)
        streams = decoder.id_to_stream()
        info = {str(k): {str(a): (b if isinstance(b, (int, float, str, bool)) else str(b)) for a, b in v.items()}
                for k, v in streams.items()}
        yield {"streams": info}
        ids = sorted(k for k, v in streams.items() if v.get("type") == "events")
        if not ids:
            raise ValueError("the file has no event stream")
        sid = ids[0]
        for packet in decoder:
            if packet.get("stream_id") != sid:
                continue
            ev = packet.get("events")
            if ev is None or not len(ev):
                continue
            pol = "on" if "on" in ev.dtype.names else "p"
            yield Struct(ev, ("t", "x", "y", pol))
    finally:
        decoder = None


_decode_aedat4.direct = True


def _selftest(kind: str):
    """Decoders that misbehave on purpose, so that the tests can check the sandbox itself."""
    def decode(path: str, chunk: int):
        if kind == "abort":
            os.abort()
        if kind == "hang":
            import time

            time.sleep(3600)
        if kind == "panic":  # what a Rust panic looks like from Python: a BaseException
            raise type("PanicException", (BaseException,), {})("decoder panicked")
        yield {"hello": True}
        yield _to_events(np.arange(5), np.zeros(5), np.zeros(5), np.ones(5))

    return decode


def _decode_hdf5(path: str, chunk: int, slots=None):
    from neuromap.events.io import hdf5

    return hdf5.decode(path, chunk, slots=slots)


_decode_hdf5.direct = True


_DECODERS = {
    "hdf5": _decode_hdf5,
    "selftest-abort": _selftest("abort"),
    "selftest-hang": _selftest("hang"),
    "selftest-panic": _selftest("panic"),
    "selftest-ok": _selftest("ok"),
    "aedat4": _decode_aedat4,
}
