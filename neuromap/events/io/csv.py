"""``.csv`` recordings: header ``t,x,y,p`` (t in microseconds, p 0/1 or -1/+1).

An optional first comment line ``# sensor_size=W,H duration_us=D events=N`` carries the geometry,
the duration and the event count (so that a file cut at a line end is caught); without it the
sensor comes from the events, with a warning (``neuromap.events.io``). Columns may come in any order; other columns
are ignored. Fields are separated by commas: a file separated by tabs, semicolons or spaces, or a
sensor line that is not whole pixels (``640.5,480``, ``640x480``), is refused saying so.

Three readers, each taking over from the first row the one before it cannot read plainly, so that
the events are the same whichever reads them and errors name the row:

1. neuromap's own files (header exactly ``t,x,y,p``, rows of plain decimal integers, ``\n`` or
   ``\r\n`` line ends): a numba parser (:func:`~neuromap.events.io._csv_kernel.parse_kernel`)
   straight into EVENT_DTYPE, 8 MB blocks (the kernel's own read-ahead: a ``posix_fadvise(WILLNEED)``
   for the next block made the cold read of 20 M events 477-567 ms against 400-437 without). It stops at
   the first row it cannot store exactly (another byte, an empty field, a timestamp of 19 digits or
   more, x or y above 65535, a polarity other than 0, 1, -1); measured 20 ms per million events on
   one core, where pyarrow's reader takes 75 (4 M events, this project's 2-core machine, by CPU
   time). Where the block holds :data:`~neuromap.events.io._csv_kernel.ROOM` bytes after a row's
   start, the row is read without end checks: 20.2-20.7 against 26.4-27.2 ns a row for the loop
   with them (3.8 M rows of neuromap's CSV in memory, one core, side by side, 2026-12-25).
2. pyarrow's streaming CSV reader (``pyarrow.csv.open_csv``, 16 MB blocks, int64 columns packed
   and validated by the registry in one pass): other column orders and extra columns.
3. pandas' C parser, ``chunksize`` rows at a time (:mod:`neuromap.events.io._csv_pandas`): comment
   lines after the first, spaces, floats, empty values, extra quoting; its messages name the row.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, EVENT_DTYPE, Recording, copy_events
from neuromap.events.io import Format, Source, register
from neuromap.events.io import _buffers
from neuromap.events.io._csv_pandas import pandas_chunks as _pandas_chunks
from neuromap.events.io._threads import second_thread

_META = re.compile(r"#\s*sensor_size=(\d+),(\d+)(?:\s+duration_us=(\d+))?(?:\s+events=(\d+))?")
FIELDS = ("t", "x", "y", "p")


def sniff(head: bytes) -> bool:
    """Text (UTF-8, no NUL bytes) whose first line is a comment or holds a comma."""
    if b"\x00" in head:
        return False
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:  # a multi-byte character cut at the end of the head is fine
        if exc.start < len(head) - 4:
            return False
        text = head[:exc.start].decode("utf-8")
    first = text.lstrip("\ufeff").lstrip().split("\n", 1)[0]
    return first.startswith("#") or "," in first


#: Separators people use in place of the comma, by name (a message says which one a file uses).
_OTHER_SEPARATORS = (("\t", "tabs"), (";", "semicolons"), ("|", "vertical bars"), (" ", "spaces"))


def why_not(head: bytes):
    """Why text that :func:`sniff` refused is no CSV recording (the registry's message), or None
    for what is not text at all: neuromap's CSV separates fields by commas."""
    if b"\x00" in head:
        return None
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff").lstrip()
    return _no_commas(text.split("\n", 1)[0].rstrip("\r"))


def _no_commas(line: str, which: str = "first line") -> str:
    """The message for a header line without a comma: the separator it uses, where it shows one."""
    seen = next((name for sep, name in _OTHER_SEPARATORS if sep in line.strip()), None)
    how = f"is separated by {seen}" if seen else "holds no comma"
    return (f"not a valid csv file: fields must be separated by commas (a header t,x,y,p, after an optional "
            f"'# sensor_size=W,H' line); its {which} {line[:40]!r} {how}")


def _first_lines(path: Path) -> tuple[str, str]:
    """The file's first line and the one after it (the header, after a comment line)."""
    try:
        with open(path, "rb") as f:
            raw, second = f.readline(4096), f.readline(4096)
        return raw.decode("utf-8").lstrip("\ufeff"), second.decode("utf-8", errors="replace")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a UTF-8 text CSV file") from None


#: pyarrow's CSV reader block (bytes): about 1 M rows of neuromap's CSV.
ARROW_BLOCK = 16 << 20


#: Block of the file the numba parser reads at a time (bytes), and the longest row it takes.
FAST_BLOCK = 8 << 20
FAST_MAX_ROW = 4096
#: A block of at least this many bytes is parsed as two halves at once, the second in a thread of
#: its own (the parser holds no GIL), where the process may use two cores.
SPLIT_MIN_BYTES = 1 << 20
def _fast_chunks(path: Path, n: int, skip_rows: int, state: dict):
    """Reader 1: EVENT_DTYPE arrays of ``n`` events (the last one shorter) parsed by
    :func:`~neuromap.events.io._csv_kernel.parse_kernel`; returns True at the end of the file, False at the first row it does not
    read (``state["rows"]`` says how many data rows it yielded) or when the header is not
    ``t,x,y,p`` (then it reads nothing). A block is parsed in two halves at once (split after the
    first line end past its middle; :data:`SPLIT_MIN_BYTES`), the second's rows taken only when the
    first was read to its end: the rows, and the row it stops at, are those of one pass."""
    with open(path, "rb") as f:
        for _ in range(skip_rows):
            f.readline(FAST_MAX_ROW)
        header = f.readline(FAST_MAX_ROW)
        if header.rstrip(b"\r\n") != b"t,x,y,p" or not header.endswith(b"\n"):
            return False
        from neuromap.events.io._csv_kernel import parse_kernel

        parse = parse_kernel()
        buf = _buffers.empty(FAST_BLOCK + FAST_MAX_ROW, np.uint8)
        have, final, status = 0, False, 0
        pool = _buffers.ChunkPool(n)
        out = [pool.take(), 0]      # the chunk being filled, and its rows

        def emit(rows: np.ndarray):
            """Copy ``rows`` into the chunks, yielding each one filled."""
            j = 0
            while j < len(rows):
                c = min(n - out[1], len(rows) - j)
                copy_events(out[0][out[1]:out[1] + c], rows[j:j + c])
                out[1] += c
                j += c
                if out[1] == n:
                    state["rows"] += n
                    yield out[0]
                    out[:] = [pool.take(), 0]

        halves = None
        with second_thread("csv") as ex:
            while not final:
                got = f.readinto(memoryview(buf)[have:have + FAST_BLOCK])
                final = got == 0
                end = have + got
                pos, one_pass = 0, True
                mid = _line_after(buf, end // 2, end) if ex is not None and end >= SPLIT_MIN_BYTES else -1
                if mid > 0:
                    if halves is None:     # (8 bytes the shortest row, "0,0,0,0\n")
                        halves = [_buffers.empty((len(buf) // 2 + FAST_MAX_ROW) // 8 + 2, EVENT_DTYPE) for _ in "12"]
                    second = ex.submit(parse, buf, mid, end, final, halves[1], 0)
                    p1, k1, s1 = parse(buf, 0, mid, False, halves[0], 0)
                    p2, k2, s2 = second.result()
                    yield from emit(halves[0][:k1])
                    pos = p1
                    if s1 == 0 and p1 == mid and s2 != 1:   # the first half read to its end
                        yield from emit(halves[1][:k2])
                        pos, status, one_pass = p2, s2, False
                    elif s1 == 2:                           # a row it does not read, in the first half
                        status, one_pass = 2, False
                if one_pass:                                # (else on from p1, as one pass would)
                    while True:
                        pos, k, status = parse(buf, pos, end, final, out[0], out[1])
                        out[1] = k
                        if status == 1:
                            state["rows"] += k
                            yield out[0]
                            out[:] = [pool.take(), 0]
                            continue
                        break
                if status == 2 or end - pos > FAST_MAX_ROW:
                    status = 2
                    break
                buf[:end - pos] = buf[pos:end]     # the row cut at the block's end comes first next time
                have = end - pos
    spare = [buf] + (halves or [])
    del buf, halves
    _buffers.recycle(spare)
    if out[1]:
        state["rows"] += out[1]
        yield out[0][:out[1]]
    return status != 2


def _line_after(buf: np.ndarray, a: int, end: int) -> int:
    """The index just after the first line end in ``buf[a:min(end, a + FAST_MAX_ROW)]``, or -1."""
    hit = np.flatnonzero(buf[a:min(end, a + FAST_MAX_ROW)] == 10)
    return a + int(hit[0]) + 1 if hit.size else -1


def _arrow_chunks(path: Path, skip_rows: int, state: dict):
    """Fast path: pyarrow's streaming CSV reader (multi-threaded parse, int64 columns), yielding
    ``(t, x, y, p)`` column tuples. Raises ``_Fallback`` on anything it does not read plainly
    (comment lines, spaces, floats, empty values, other header names): the pandas reader then
    re-reads the file and says what is wrong, with the row."""
    import pyarrow as pa
    from pyarrow import csv as pacsv

    try:
        reader = pacsv.open_csv(
            path, read_options=pacsv.ReadOptions(skip_rows=skip_rows, skip_rows_after_names=state["rows"],
                                                 block_size=ARROW_BLOCK, use_threads=True),
            parse_options=pacsv.ParseOptions(newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(column_types={c: pa.int64() for c in FIELDS},
                                                 include_columns=list(FIELDS), strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowKeyError, KeyError, ValueError, OSError) as exc:
        raise _Fallback(str(exc)) from None
    with reader:
        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                return
            except (pa.ArrowInvalid, pa.ArrowKeyError, ValueError, OSError) as exc:
                raise _Fallback(str(exc)) from None
            if batch.num_rows == 0:
                continue
            cols = []
            for c in FIELDS:
                a = batch.column(c)
                if a.null_count:
                    raise _Fallback("empty value")
                cols.append(a.to_numpy(zero_copy_only=True))
            yield tuple(cols)
            state["rows"] += batch.num_rows


class _Fallback(Exception):
    pass


def _chunks(path: Path, n: int, skip_rows: int = 0):
    """Rows of the CSV: the numba parser where it can, then pyarrow's reader, then pandas (and
    its messages), each from the first row the one before could not read plainly."""
    state = {"rows": 0}
    if (yield from _fast_chunks(path, n, skip_rows, state)):
        return
    try:
        yield from _arrow_chunks(path, skip_rows, state)
        return
    except _Fallback:
        pass
    yield from _pandas_chunks(path, n, skip=state["rows"])


def open_csv(path: Path) -> Source:
    first, second = _first_lines(path)
    sensor, duration, from_file = CELEX5_SENSOR, None, False
    m = _META.match(first)
    if m and first[m.end():m.end() + 1].strip():
        m = None     # "640.5,480", "640x480": not the W,H of whole pixels
    if m is None and re.match(r"#\s*sensor_size\s*=", first):
        raise UserError(f"{path}: its first line {first.strip()[:60]!r} must read '# sensor_size=W,H' (whole "
                        f"pixels, e.g. 640,480), optionally followed by 'duration_us=D events=N' (whole numbers)")
    skip = 1 if first.lstrip().startswith("#") else 0
    header = (second if skip else first).rstrip("\r\n")
    if header.strip() and not header.lstrip().startswith("#") and "," not in header:
        raise UserError(f"{path}: {_no_commas(header, 'header line' if skip else 'first line')}")
    if m:
        sensor, from_file = (int(m.group(1)), int(m.group(2))), True
        duration = int(m.group(3)) if m.group(3) else None
    count = int(m.group(4)) if m and m.group(4) else None
    return Source("csv", path, sensor, lambda n: _chunks(path, n, skip), sensor_from_file=from_file,
                  duration_us=duration, meta={"source": str(path)}, n_events_stored=count)


def _header(sensor_size, duration_us, n_events=None) -> str:
    d = f" duration_us={int(duration_us)}" if duration_us is not None else ""
    c = f" events={int(n_events)}" if n_events is not None else ""
    return f"# sensor_size={sensor_size[0]},{sensor_size[1]}{d}{c}\nt,x,y,p\n"


def _write_rows(f, ev: np.ndarray) -> None:
    for i in range(0, ev.size, 1 << 20):   # pandas' writer, in 1 M-row pieces (bounded memory)
        part = ev[i:i + (1 << 20)]
        pd.DataFrame({k: part[k] for k in FIELDS}).to_csv(f, header=False, index=False, lineterminator="\n")


def write(rec: Recording, path: Path) -> None:
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(_header(rec.sensor_size, rec.duration_us, len(rec)))
        _write_rows(f, rec.events)


def write_stream(path: Path, chunks, sensor_size, duration_us) -> None:
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(_header(sensor_size, duration_us))
        for ch in chunks:
            _write_rows(f, ch)


register(Format("csv", (".csv",), open_csv, write, sniff=sniff, why_not=why_not, write_stream=write_stream,
                description="CSV text with a t,x,y,p header"))
