"""AEDAT4 recordings (iniVation DV), decoded by the ``aedat`` package, written by ``dv-processing``.

Reading: the ``aedat`` Rust decoder runs in a sandboxed child process (it can abort the process on
damaged files, see :mod:`neuromap.events.io._worker`). The first event stream of the file is read (its
packets in file order); its ``width``/``height`` from the stream info give the sensor size (else
the camera its ``source`` names, :mod:`neuromap.events.io.cameras`, else the events). A
``neuromapDurationUs`` attribute in the stream's info node (written by :func:`write`) restores the
recording's duration, and ``neuromapEvents`` (the event count) reveals a file cut at a packet
boundary. A file of two stripes or more (:data:`STRIPE_BYTES`) that is in the page cache is decoded
by two decoder processes at once, each fed every other group of packets (:func:`stripes`,
:class:`StripeFeed`).

Writing: ``dv_processing.io.MonoCameraWriter`` with an event-only configuration (LZ4 compression),
camera name ``neuromap``, resolution = sensor size. dv-processing 2.0 offers no numpy -> EventStore
conversion, so events are pushed one by one (about 1 M events/s).
"""
from __future__ import annotations

import os
import re
import signal
import struct
from pathlib import Path

from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, Recording
from neuromap.events.io import DEFAULT_CHUNK_EVENTS, Format, Source, register
from neuromap.events.io import _sandbox, _striped, cameras

MAGIC = b"#!AER-DAT4.0\r\n"
def _attr_re(key: str):
    return re.compile(rb'<attr key="' + key.encode() + rb'" type="string">(\d{1,19})</attr>')


_DURATION = _attr_re("neuromapDurationUs")
_COUNT = _attr_re("neuromapEvents")
#: Events per EventStore handed to the dv-processing writer.
WRITE_BATCH = 20_000


def sniff(head: bytes) -> bool:
    return head.startswith(MAGIC)


def _stored(path: Path):
    """(duration_us, n_events) that neuromap's writer put in the stream info, or None each."""
    with open(path, "rb") as f:
        head = f.read(1 << 20)
    d, n = _DURATION.search(head), _COUNT.search(head)
    return (int(d.group(1)) if d else None), (int(n.group(1)) if n else None)


_LZ4_MAGIC = b"\x04\x22\x4d\x18"


def _header(path: Path):
    """(compression, dataTablePosition, header length, byte offset of dataTablePosition) from
    the IOHeader, or None when it cannot be read.

    aedat does not expose where the packet table starts; neuromap needs it to tell a file cut at a
    packet boundary from a complete one. The IOHeader is a flatbuffer table (field 0 compression
    int32, field 1 dataTablePosition int64); it is read here with bounds checks and nothing else.
    A damaged header is left to aedat to report."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC) + 4)
            (n,) = struct.unpack_from("<i", head, len(MAGIC))
            if not 8 <= n <= 1 << 20:
                return None
            hb = f.read(n)
        if len(hb) != n:
            return None
        (root,) = struct.unpack_from("<I", hb, 0)
        if not 0 < root <= n - 4:
            return None
        vt = root - struct.unpack_from("<i", hb, root)[0]
        if not 0 <= vt <= n - 4:
            return None
        vsize, _ = struct.unpack_from("<HH", hb, vt)
        nfields = (vsize - 4) // 2
        if vsize < 4 or vt + vsize > n or nfields < 2:
            return None
        offs = struct.unpack_from(f"<{nfields}H", hb, vt + 4)
        compression = struct.unpack_from("<i", hb, root + offs[0])[0] if offs[0] and root + offs[0] + 4 <= n else 0
        if not offs[1] or root + offs[1] + 8 > n:
            return None
        (table,) = struct.unpack_from("<q", hb, root + offs[1])
        return compression, table, len(MAGIC) + 4 + n, len(MAGIC) + 4 + root + offs[1]
    except (struct.error, OSError):
        return None


def _check_complete(path: Path, size: int, fields) -> None:
    """Refuse a file cut short; ``fields``: its :func:`_header` (None: unreadable, left to aedat)."""
    if fields is None:
        return
    compression, table = fields[:2]
    if table <= 0:          # a recording that was never closed has no packet table
        return
    if size < table:
        raise UserError(f"{path}: truncated AEDAT4 file: it ends at byte {size}, but its packets run to "
                        f"byte {table}")
    if compression in (1, 2) and size - table <= 1 << 24:
        # LZ4: the table is one LZ4 frame; walk its block sizes (not its data) to the end mark
        with open(path, "rb") as f:
            f.seek(table)
            frame = f.read()
        if frame[:4] == _LZ4_MAGIC and len(frame) >= 7 and _lz4_frame_end(frame) != len(frame):
            raise UserError(f"{path}: truncated or damaged AEDAT4 file: its packet table (at byte {table}) "
                            f"does not end where the file does")


def _lz4_frame_end(frame: bytes):
    """Offset just past an LZ4 frame (magic, FLG, BD, [content size], HC, blocks, end mark,
    [content checksum]), or None when the frame is cut short."""
    flg = frame[4]
    pos = 7 + (8 if flg & 0x08 else 0)
    block_checksum = 4 if flg & 0x10 else 0
    while True:
        if pos + 4 > len(frame):
            return None
        (size,) = struct.unpack_from("<I", frame, pos)
        pos += 4
        if size == 0:
            return pos + (4 if flg & 0x04 else 0)
        pos += (size & 0x7FFFFFFF) + block_checksum


#: Striped decoding (two decoder processes, :func:`stripes`): packets are grouped into stripes of
#: at least this many bytes of the file, and a file of fewer than two stripes is decoded by one.
STRIPE_BYTES = 16 << 20
#: A file of more packets than this is decoded by one decoder (walking their headers would cost
#: more than striping gains).
STRIPE_MAX_PACKETS = 200_000


def stripes(path: Path, size: int, fields=()):
    """How two decoder processes split ``path``: ``{"header": [header length, offset of its
    dataTablePosition], "stripes": [[start byte, end byte, packets], ...]}``, consecutive groups
    of whole packets of at least :data:`STRIPE_BYTES` from the header to the packet table; or None
    when the file should be decoded by one: smaller than two stripes, never closed, not in the page
    cache (:func:`neuromap.events.io._striped.in_page_cache`: walking the packet headers of a file
    read from disk took 0.09-0.13 s for the benchmark's 182 MB file, 3 ms from the cache; the
    sequential decoder reads it in order meanwhile), or its packet headers do not lead exactly to
    its packet table (a damaged file is left to the sequential decoder, whose errors are the ones
    reported).

    Why: aedat decodes on one core and cannot seek; but it reads its file strictly in order, so a
    decoder fed (through a pipe, :class:`StripeFeed`) the header and every other stripe
    decodes exactly those packets, and the parent takes the two decoders' stripes in turn
    (:func:`neuromap.events.io._striped.striped`). Measurements: benchmarks/README.md."""
    if fields == ():    # (not given: read here; open_aedat4 passes the header it already read)
        fields = _header(path)
    if fields is None or size < 2 * STRIPE_BYTES:
        return None
    _, table, hlen, field = fields
    if not hlen < table <= size or not _striped.in_page_cache(path):
        return None
    out, start, count, pos, total = [], hlen, 0, hlen, 0
    fd = os.open(path, os.O_RDONLY)
    try:
        while pos < table:
            total += 1
            if pos + 8 > table or total > STRIPE_MAX_PACKETS:
                return None
            head = os.pread(fd, 8, pos)
            if len(head) != 8:
                return None
            pos += 8 + struct.unpack_from("<I", head, 4)[0]
            count += 1
            if pos - start >= STRIPE_BYTES:
                out.append([start, pos, count])
                start, count = pos, 0
    finally:
        os.close(fd)
    if pos != table:
        return None
    if count:
        out.append([start, pos, count])
    return {"header": [hlen, field], "stripes": out} if len(out) >= 2 else None


class StripeFeed:
    """The decoder process's side of striped decoding (:func:`stripes`): stripes ``first``,
    ``first + step``, ... of ``plan``. A forked feeder process writes the file's header (its
    dataTablePosition set to the end of what is fed, so that the stream is a well-formed file of
    those packets) and those stripes' bytes (``os.splice``: no copy through user space) into a pipe; the
    decoder reads the pipe (:meth:`open`), and :meth:`packets` yields its packets with
    ``{"stripe": j}`` after stripe j's. (A process, not a thread: aedat holds the GIL while it
    waits for the pipe.)"""

    def __init__(self, path: str, first: int, step: int, plan: dict):
        self.hlen, self.field = (int(v) for v in plan["header"])
        self.mine = [(j, int(a), int(b), int(k)) for j, (a, b, k) in enumerate(plan["stripes"])
                     if j % step == first]
        fd = os.open(path, os.O_RDONLY)
        try:
            self.r, w = os.pipe()
            self.pid = os.fork()
            if self.pid == 0:           # the feeder: nothing but system calls, then _exit
                code = 1
                try:
                    os.close(self.r)
                    self._feed(fd, w)
                    code = 0
                finally:
                    os._exit(code)
            os.close(w)
            try:        # a handle that cannot name another process once this one is reaped
                self.pidfd = os.pidfd_open(self.pid)
            except (AttributeError, OSError):
                self.pidfd = None   # (already gone, or no pidfd here: then it is not signalled)
        finally:
            os.close(fd)

    def _feed(self, fd: int, w: int) -> None:
        head = bytearray(os.pread(fd, self.hlen, 0))
        struct.pack_into("<q", head, self.field, self.hlen + sum(b - a for _, a, b, _ in self.mine))
        view = memoryview(head)
        while view:
            view = view[os.write(w, view):]
        for _, a, b, _ in self.mine:
            while a < b:
                k = os.splice(fd, w, b - a, offset_src=a)
                if k <= 0:          # the file is shorter than when it was planned: the decoder
                    return          # then reports the pipe's early end
                a += k

    def open(self, decoder):
        """``decoder`` (``aedat.Decoder``) on the pipe."""
        try:
            return decoder(f"/proc/self/fd/{self.r}")
        finally:
            os.close(self.r)    # (the decoder has its own descriptor of the pipe)
            self.r = None

    def packets(self, dec):
        for j, _, _, k in self.mine:
            for _ in range(k):
                packet = next(dec, None)
                if packet is None:
                    raise ValueError("the AEDAT4 decoder ended before the end of its stripe")
                yield packet
            yield {"stripe": j}

    def close(self) -> None:
        """Once the decoder is gone (its end of the pipe closed): the feeder is stopped."""
        if self.r is not None:
            os.close(self.r)
            self.r = None
        if self.pidfd is not None:     # done, or blocked on a pipe nobody reads any more
            try:
                signal.pidfd_send_signal(self.pidfd, signal.SIGKILL)
            except OSError:
                pass
            os.close(self.pidfd)
            self.pidfd = None
        try:    # (reaped by the kernel where the decoder process ignores SIGCHLD, as its zygote does)
            os.waitpid(self.pid, os.WNOHANG)
        except ChildProcessError:
            pass


def open_aedat4(path: Path) -> Source:
    size = path.stat().st_size
    if size < len(MAGIC) + 4:
        raise UserError(f"{path}: truncated AEDAT4 file ({size} bytes)")
    fields = _header(path)
    _check_complete(path, size, fields)
    plan = stripes(path, size, fields)
    if plan is not None:
        gen = _striped.striped("aedat4", path, DEFAULT_CHUNK_EVENTS, plan, source=str(path), label="AEDAT4")
    else:
        gen = _sandbox.stream("aedat4", path, DEFAULT_CHUNK_EVENTS, source=str(path), label="AEDAT4")
    try:
        first = next(gen)
    except StopIteration:
        raise UserError(f"{path}: the AEDAT4 decoder returned nothing") from None
    if not isinstance(first, dict) or "streams" not in first:
        gen.close()
        raise UserError(f"{path}: internal: AEDAT4 decoder sent no stream table")
    streams = first["streams"]
    events = [(int(k), v) for k, v in streams.items() if v.get("type") == "events"]
    if not events:
        gen.close()
        raise UserError(f"{path}: the AEDAT4 file has no event stream (streams: "
                        f"{', '.join(sorted({v.get('type', '?') for v in streams.values()})) or 'none'})")
    sid, info = min(events)
    meta = {"source": str(path), "encoding": "aedat4", "stream_id": sid}
    try:
        sensor, from_file = (int(info["width"]), int(info["height"])), True
    except (KeyError, TypeError, ValueError):
        sensor, from_file = CELEX5_SENSOR, False
        cam = cameras.from_inivation_name(info.get("source", "")) if isinstance(info, dict) else None
        if cam is not None:   # no resolution, but the camera's name (DVXplorer_..., DAVIS346_...)
            sensor, from_file = cam[1], True
            meta["sensor_note"] = f"{cam[0]}, named by the stream's source"
    duration, count = _stored(path)

    def chunks(n: int):
        for item in gen:
            if not isinstance(item, dict):
                yield item

    return Source("aedat4", path, sensor, chunks, sensor_from_file=from_file, duration_us=duration,
                  meta=meta, close=gen.close,
                  n_events_stored=count)


def _dv():
    try:
        import dv_processing as dv
    except ImportError:  # pragma: no cover
        raise UserError("writing AEDAT4 needs the dv-processing package (pip install dv-processing)") from None
    return dv


def _writer(path: Path, sensor_size, duration_us, n_events=None):
    dv = _dv()
    cfg = dv.io.MonoCameraWriter.EventOnlyConfig("neuromap", (int(sensor_size[0]), int(sensor_size[1])))
    if duration_us is not None:
        cfg.addStreamMetadata("events", ("neuromapDurationUs", str(int(duration_us))))
    if n_events is not None:
        cfg.addStreamMetadata("events", ("neuromapEvents", str(int(n_events))))
    return dv, dv.io.MonoCameraWriter(str(path), cfg)


def _push(dv, writer, ev) -> None:
    for i in range(0, ev.size, WRITE_BATCH):
        part = ev[i:i + WRITE_BATCH]
        store = dv.EventStore()
        push = store.push_back
        for t, x, y, p in zip(part["t"].tolist(), part["x"].tolist(), part["y"].tolist(), part["p"].tolist()):
            push(t, x, y, p == 1)
        writer.writeEvents(store)


def write(rec: Recording, path: Path) -> None:
    write_stream(path, [rec.events], rec.sensor_size, rec.duration_us, n_events=len(rec))


def write_stream(path: Path, chunks, sensor_size, duration_us, n_events=None) -> None:
    dv, writer = _writer(path, sensor_size, duration_us, n_events)
    try:
        for ch in chunks:
            _push(dv, writer, ch)
    finally:
        del writer  # closes the file (flushes the writer thread and writes the index table)


register(Format("aedat4", (".aedat4",), open_aedat4, write, sniff=sniff, write_stream=write_stream,
                description="AEDAT 4.0 (#!AER-DAT4.0)"))
