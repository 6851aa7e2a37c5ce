"""AEDAT4 recordings (iniVation DV): read by neuromap's own kernels, or the ``aedat`` package; written by ``dv-processing``.

Reading: the header (an IOHeader flatbuffer: compression, where the packet table starts, and an
XML description of the streams) is read here. A closed file (one with a packet table) whose
packets are LZ4 frames or uncompressed, and whose description this module reads, is decoded in
neuromap's process by numba kernels (:mod:`neuromap.events.io._aedat4_kernel` says how and why).
Any other file (Zstandard packets, a recording never closed, a description this module does not
read) is decoded by the ``aedat`` Rust decoder in a sandboxed child process (it can abort the
process on damaged files, see :mod:`neuromap.events.io._worker`), whose errors are then the ones
reported. Either way the first event stream of the file is read (its packets in file order); its
``sizeX``/``sizeY`` from the stream info give the sensor size (else the camera its ``source``
names, :mod:`neuromap.events.io.cameras`, else the events). A ``neuromapDurationUs`` attribute in
the stream's info node (written by :func:`write`) restores the recording's duration, and
``neuromapEvents`` (the event count) reveals a file cut at a packet boundary.

Writing: ``dv_processing.io.MonoCameraWriter`` with an event-only configuration (LZ4 compression),
camera name ``neuromap``, resolution = sensor size. dv-processing 2.0 offers no numpy -> EventStore
conversion, so events are pushed one by one (about 1 M events/s).
"""
from __future__ import annotations

import re
import struct
from pathlib import Path

from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, Recording
from neuromap.events.io import DEFAULT_CHUNK_EVENTS, Format, Source, register
from neuromap.events.io import _aedat4_kernel, _sandbox, cameras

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
    """(compression, dataTablePosition, header length, description) from the IOHeader, or None
    when it cannot be read; the description (the XML of the streams) is None where it is missing
    or not UTF-8.

    aedat does not expose where the packet table starts; neuromap needs it to tell a file cut at a
    packet boundary from a complete one, and its own kernels need where the packets end. The
    IOHeader is a flatbuffer table (field 0 compression int32, field 1 dataTablePosition int64,
    field 2 description string); it is read here with bounds checks and nothing else. A damaged
    header is left to aedat to report."""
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
        description = None
        if nfields >= 3 and offs[2] and root + offs[2] + 4 <= n:
            at = root + offs[2] + struct.unpack_from("<I", hb, root + offs[2])[0]
            if at + 4 <= n:
                (length,) = struct.unpack_from("<I", hb, at)
                if at + 4 + length <= n:
                    try:
                        description = hb[at + 4:at + 4 + length].decode("utf-8")
                    except UnicodeDecodeError:
                        pass
        return compression, table, len(MAGIC) + 4 + n, description
    except (struct.error, OSError):
        return None


_TYPES = {"EVTS": "events", "FRME": "frame", "IMUS": "imus", "TRIG": "triggers"}
_UINT = re.compile(r"\+?[0-9]+")


def _streams(description):
    """The streams of an AEDAT4 description as ``aedat``'s ``id_to_stream`` gives them (id ->
    type, and width and height for events and frames), or None where ``aedat`` would refuse the
    description or this reading of it is not sure to agree (the file is then left to ``aedat``).
    The rules are ``aedat``'s (its ``aedat_core.rs``): a ``dv`` root, its ``outInfo`` node, one
    child node per stream named by its id, a ``typeIdentifier`` attribute, and ``sizeX`` / ``sizeY``
    in the ``info`` node of event and frame streams."""
    import xml.etree.ElementTree as ET

    if description is None or "<!" in description:     # (no DTDs, entities or comments here)
        return None
    try:
        root = ET.fromstring(description)
    except ET.ParseError:
        return None
    outs = [c for c in root if c.tag == "node" and c.get("name") == "outInfo"] if root.tag == "dv" else []
    if not outs:
        return None
    found = {}
    for node in outs[0]:
        if node.tag != "node":
            continue
        name = node.get("name", "")
        kind = [a.text for a in node if a.tag == "attr" and a.get("key") == "typeIdentifier"]
        if not _UINT.fullmatch(name) or int(name) >= 1 << 32 or int(name) in found or not kind \
                or kind[0] not in _TYPES:
            return None
        stream = {"type": _TYPES[kind[0]]}
        if kind[0] in ("EVTS", "FRME"):
            info = [c for c in node if c.tag == "node" and c.get("name") == "info"]
            if not info:
                return None
            for key, field in (("sizeX", "width"), ("sizeY", "height")):
                v = [a.text for a in info[0] if a.tag == "attr" and a.get("key") == key]
                if not v or v[0] is None or not _UINT.fullmatch(v[0]) or int(v[0]) > 0xFFFF:
                    return None
                stream[field] = int(v[0])
            source = [a.text for a in info[0] if a.tag == "attr" and a.get("key") == "source"]
            if source and source[0]:
                stream["source"] = source[0]
        found[int(name)] = stream
    return found or None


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


def open_aedat4(path: Path) -> Source:
    size = path.stat().st_size
    if size < len(MAGIC) + 4:
        raise UserError(f"{path}: truncated AEDAT4 file ({size} bytes)")
    fields = _header(path)
    _check_complete(path, size, fields)
    streams = None
    if fields is not None and fields[0] in (0, 1, 2) and fields[2] <= fields[1] <= size:
        streams = _streams(fields[3])
    gen = None
    if streams is None:     # left to aedat, in the sandbox
        gen = _sandbox.stream("aedat4", path, DEFAULT_CHUNK_EVENTS, source=str(path), label="AEDAT4")
        try:
            first = next(gen)
        except StopIteration:
            raise UserError(f"{path}: the AEDAT4 decoder returned nothing") from None
        if not isinstance(first, dict) or "streams" not in first:
            gen.close()
            raise UserError(f"{path}: internal: AEDAT4 decoder sent no stream table")
        streams = {int(k): v for k, v in first["streams"].items()}
    events = [(k, v) for k, v in streams.items() if v.get("type") == "events"]
    if not events:
        if gen is not None:
            gen.close()
        raise UserError(f"{path}: the AEDAT4 file has no event stream (streams: "
                        f"{', '.join(sorted({v.get('type', '?') for v in streams.values()})) or 'none'})")
    sid, info = min(events)
    meta = {"source": str(path), "encoding": "aedat4", "stream_id": sid,
            "decoder": "aedat (sandboxed)" if gen is not None else "neuromap"}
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
        if gen is None:
            yield from _aedat4_kernel.chunks(path, fields[2], fields[1], sid, list(streams), fields[0], n,
                                             lambda: src.sensor_size)
            return
        for item in gen:
            if not isinstance(item, dict):
                yield item

    src = Source("aedat4", path, sensor, chunks, sensor_from_file=from_file, duration_us=duration,
                 meta=meta, close=gen.close if gen is not None else (lambda: None), n_events_stored=count)
    return src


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
