"""Prophesee recordings: ``.dat`` (CD events, 8 bytes each) and ``.raw`` (EVT 2.0 / EVT 3.0),
decoded by neuromap's numba kernels in this process (:mod:`neuromap.events.io._dat_kernel` and
:mod:`neuromap.events.io._evt2_kernel`: expelliarmus' decoders restated, on two cores;
:mod:`neuromap.events.io._evt3_kernel`: Prophesee's decoder as the ``evt3`` package restates it;
each checked against that library on random words). (expelliarmus 1.1 misreads EVT 3.0 as a sensor writes it: it
counts a time-low overflow whenever EVT_TIME_LOW decreases, even right after a new
EVT_TIME_HIGH, adding 4096 us at each such step; Prophesee's decoder reads the same test file
right.)

Both start with text header lines beginning with ``%``; neuromap reads those itself to confirm the
format, pick the RAW encoding (``% evt 2.0`` / ``% evt 3.0`` / ``% format EVT3;...``), and take the
sensor size (``% geometry WxH``, ``% format ...;height=H;width=W``, or DAT's ``% Width`` and
``% Height``), else from the camera the header names (``% plugin_name hal_plugin_gen3_fx3``,
``% generation 4.1``: the table in :mod:`neuromap.events.io.cameras`), else from the events (with a
warning). Before the decoder sees a file, the
header must be complete (a header line without a newline made expelliarmus 1.1 loop forever), a
DAT file must announce 8-byte CD events and hold whole events, and a RAW file whole words.

Writing (through expelliarmus, then neuromap's own header with geometry and duration):

* ``.dat``: sensor up to 16384x16384; the format stores 32-bit timestamps, unwrapped on reading,
  so the first event must be before 2**32 us and no two consecutive events 2**31 us or more apart.
* ``.raw``: always EVT 2.0, sensor up to 2048x2048, timestamps below 2**32 us (expelliarmus 1.1's
  EVT2 writer corrupts later ones; its reader handles them). expelliarmus' EVT3 *writer* corrupts
  timestamps whenever consecutive events are more than 4096 us apart, so EVT3 is read-only here.
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from pathlib import Path

from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, Recording
from neuromap.events.io import Format, Source, register
from neuromap.events.io import _dat_kernel, _evt2_kernel, _evt3_kernel, cameras

HEADER_LIMIT = 1 << 16
_ENCODINGS = {"2.0": "evt2", "3.0": "evt3", "evt2": "evt2", "evt3": "evt3", "2": "evt2", "3": "evt3"}
DAT_EVENT_TYPES = (0x00, 0x0C)   # Event2D / EventCD, both 8 bytes


def _header_lines(head: bytes, *, stop_at_end: bool) -> tuple[list[str], int, bool]:
    """``(lines, body_offset, complete)`` of the ``%`` header at the start of ``head``."""
    lines, pos = [], 0
    while pos < len(head) and head[pos:pos + 1] == b"%":
        j = head.find(b"\n", pos)
        if j < 0:
            return lines, pos, False
        line = head[pos + 1:j].decode("latin-1").strip()
        lines.append(line)
        pos = j + 1
        if stop_at_end and line.lower() == "end":
            break
    return lines, pos, True


def _raw_encoding(lines) -> str | None:
    for line in lines:
        low = line.lower()
        if low.startswith("evt "):
            return _ENCODINGS.get(low[4:].strip(), "evt" + low[4:].strip())
        if low.startswith("format "):
            name = low[7:].split(";")[0].strip()
            return _ENCODINGS.get(name, name)
    return None


def sniff_raw(head: bytes) -> bool:
    lines, _, _ = _header_lines(head, stop_at_end=True)
    return bool(lines) and _raw_encoding(lines) is not None


def sniff_dat(head: bytes) -> bool:
    lines, _, _ = _header_lines(head, stop_at_end=False)
    return bool(lines) and _raw_encoding(lines) is None


def _geometry(lines) -> tuple[int, int] | None:
    w = h = None
    for line in lines:
        low = line.lower()
        m = re.match(r"geometry\s+(\d+)\s*x\s*(\d+)", low)
        if m:
            return int(m.group(1)), int(m.group(2))
        if low.startswith("format "):
            kv = dict(p.split("=", 1) for p in low[7:].split(";")[1:] if "=" in p)
            if kv.get("width", "").strip().isdigit() and kv.get("height", "").strip().isdigit():
                return int(kv["width"]), int(kv["height"])
        m = re.match(r"(width|height)\s+(\d+)\s*$", low)
        if m:
            if m.group(1) == "width":
                w = int(m.group(2))
            else:
                h = int(m.group(2))
    return (w, h) if w is not None and h is not None else None


def _stored(lines, key: str) -> int | None:
    """``% neuromap_<key> N`` header value (neuromap's writers store duration and event count)."""
    for line in lines:
        m = re.match(rf"neuromap_{key}\s+(\d{{1,19}})\s*$", line)
        if m:
            return int(m.group(1))
    return None


def _read_header(path: Path, *, raw: bool):
    with open(path, "rb") as f:
        head = f.read(HEADER_LIMIT)
    lines, body, complete = _header_lines(head, stop_at_end=raw)
    if not complete:
        if len(head) >= HEADER_LIMIT:
            raise UserError(f"{path}: header longer than {HEADER_LIMIT} bytes (not a Prophesee file?)")
        raise UserError(f"{path}: truncated header (a '%' header line has no end of line)")
    return lines, body, head


def _open(path: Path, raw: bool) -> Source:
    lines, body, head = _read_header(path, raw=raw)
    size = path.stat().st_size
    nbody = size - body
    fmt = "raw" if raw else "dat"
    if raw:
        enc = _raw_encoding(lines)
        if enc not in ("evt2", "evt3"):
            raise UserError(f"{path}: RAW encoding {enc!r} is not supported (neuromap reads EVT 2.0 and EVT 3.0)")
        if nbody > 0 and head[body:body + 1] == b"%":
            raise UserError(f"{path}: event data starts with '%' right after the header; the decoder would "
                            f"take it for a header line")
        word = 4 if enc == "evt2" else 2
        if nbody % word:
            raise UserError(f"{path}: truncated {enc.upper()} data ({nbody} bytes is not a whole number of "
                            f"{word}-byte words)")
        max_gap = None
    else:
        enc = "dat"
        if nbody == 1:
            raise UserError(f"{path}: truncated DAT file (event type/size bytes cut short)")
        if nbody >= 2:
            ev_type, ev_size = head[body], head[body + 1]
            if ev_size != 8 or ev_type not in DAT_EVENT_TYPES:
                raise UserError(f"{path}: DAT event type 0x{ev_type:02x} with size {ev_size} is not supported "
                                f"(neuromap reads CD events of 8 bytes)")
            if (nbody - 2) % 8:
                raise UserError(f"{path}: truncated DAT file ({nbody - 2} bytes of events is not a whole "
                                f"number of 8-byte events)")
        max_gap = 2 ** 31
    geometry = _geometry(lines)
    meta = {"source": str(path), "encoding": enc}
    if geometry is None:   # older cameras name their plugin / sensor generation instead
        cam = cameras.from_prophesee_header(lines)
        if cam is not None:
            geometry = cam[1]
            meta["sensor_note"] = f"{cam[0]}, named by the header"
    sensor = geometry or CELEX5_SENSOR

    def chunks(n: int):
        # neuromap's own kernels, in this process (_dat_kernel, _evt2_kernel, _evt3_kernel say why)
        if enc == "dat":
            yield from _dat_kernel.chunks(path, body + 2, n, lambda: src.sensor_size, max_gap)
        else:
            kernel = _evt2_kernel if enc == "evt2" else _evt3_kernel
            yield from kernel.chunks(path, body, n, lambda: src.sensor_size)

    src = Source(fmt, path, sensor, chunks, sensor_from_file=geometry is not None,
                 duration_us=_stored(lines, "duration_us"), meta=meta,
                 max_gap_us=max_gap, n_events_stored=_stored(lines, "events"))
    return src


def open_dat(path: Path) -> Source:
    return _open(path, raw=False)


def open_raw(path: Path) -> Source:
    return _open(path, raw=True)


# ------------------------------------------------------------------------------------ writing
def _wizard(encoding):
    try:
        from expelliarmus import Wizard
    except ImportError:  # pragma: no cover
        raise UserError("writing Prophesee files needs the expelliarmus package (pip install expelliarmus)") from None
    return Wizard(encoding=encoding)


def _write(rec: Recording, path: Path, encoding: str, header: str) -> None:
    ev = rec.events
    with open(path, "wb") as out:
        out.write(header.encode("ascii"))
        if encoding == "dat":
            out.write(bytes([0x00, 0x08]))
        if not ev.size:
            return
        fd, tmp = tempfile.mkstemp(prefix=".neuromap-", suffix=".dat" if encoding == "dat" else ".raw",
                                   dir=path.parent)
        os.close(fd)
        try:
            _wizard(encoding).save(tmp, ev)
            own = _own_header(encoding)
            with open(tmp, "rb") as f:
                if f.read(len(own)) != own:
                    raise UserError(f"{path}: internal: expelliarmus wrote an unexpected header")
                body = len(own) + (2 if encoding == "dat" else 0)  # DAT: its event type/size bytes
                f.seek(body)
                if encoding != "dat" and f.read(1) == b"%":
                    # a first data byte of '%' would be taken for a header line: lead with an
                    # EVT_TIME_HIGH word for t = 0 (type 0x8), which changes no event's time
                    out.write(bytes([0x00, 0x00, 0x00, 0x80]))
                f.seek(body)
                shutil.copyfileobj(f, out, 1 << 20)
        finally:
            os.unlink(tmp)


_OWN_HEADERS: dict[str, bytes] = {}


def _own_header(encoding: str) -> bytes:
    """The fixed header expelliarmus writes, measured once on a one-event file whose data cannot
    start with '%' (the data of a real file may, so its header cannot be found by scanning)."""
    if encoding not in _OWN_HEADERS:
        import numpy as np

        with tempfile.TemporaryDirectory(prefix="neuromap-") as d:
            probe = Path(d) / ("probe.dat" if encoding == "dat" else "probe.raw")
            one = np.zeros(1, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")])
            _wizard(encoding).save(probe, one)
            data = probe.read_bytes()
        _, body, complete = _header_lines(data, stop_at_end=False)
        if not complete or body == 0:
            raise UserError(f"internal: cannot find the header expelliarmus writes for {encoding}")
        _OWN_HEADERS[encoding] = data[:body]
    return _OWN_HEADERS[encoding]


def _date() -> str:
    """The header's date: ``SOURCE_DATE_EPOCH`` (the reproducible-builds convention) if set, else
    1970-01-01, so that the same recording always gives the same bytes (the date a neuromap-written
    file could honestly carry is the data's, which neuromap does not know)."""
    try:
        epoch = int(os.environ.get("SOURCE_DATE_EPOCH", "0"))
    except ValueError:
        epoch = 0
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(epoch))


def write_dat(rec: Recording, path: Path) -> None:
    W, H = rec.sensor_size
    if W > 16384 or H > 16384:
        raise UserError(f"{path}: DAT holds coordinates below 16384; sensor {W}x{H} is too large")
    t = rec.events["t"]
    if t.size:
        if int(t[0]) >= 2 ** 32:
            raise UserError(f"{path}: DAT stores 32-bit timestamps; the first event at {int(t[0])} us is too late")
        gaps = t[1:] - t[:-1]
        if gaps.size and int(gaps.max()) >= 2 ** 31:
            raise UserError(f"{path}: DAT cannot hold two consecutive events 2**31 us or more apart")
    header = (f"% Date {_date()}\n% Version 2\n% Width {W}\n% Height {H}\n% geometry {W}x{H}\n"
              f"% neuromap_duration_us {int(rec.duration_us)}\n% neuromap_events {len(rec)}\n")
    _write(rec, path, "dat", header)


def write_raw(rec: Recording, path: Path) -> None:
    W, H = rec.sensor_size
    if W > 2048 or H > 2048:
        raise UserError(f"{path}: EVT 2.0 holds coordinates below 2048; sensor {W}x{H} is too large")
    t = rec.events["t"]
    if t.size and int(t[-1]) >= 2 ** 32:
        raise UserError(f"{path}: neuromap writes EVT 2.0 timestamps below 2**32 us (71.6 min); the last "
                        f"event is at {int(t[-1])} us")
    header = (f"% Date {_date()}\n% evt 2.0\n% format EVT2;height={H};width={W}\n% geometry {W}x{H}\n"
              f"% integrator_name neuromap\n% neuromap_duration_us {int(rec.duration_us)}\n"
              f"% neuromap_events {len(rec)}\n% end\n")
    _write(rec, path, "evt2", header)


register(Format("dat", (".dat",), open_dat, write_dat, sniff=sniff_dat, description="Prophesee DAT"))
register(Format("raw", (".raw",), open_raw, write_raw, sniff=sniff_raw, description="Prophesee RAW (EVT 2.0/3.0)"))
