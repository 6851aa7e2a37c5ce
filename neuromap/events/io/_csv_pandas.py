"""The last of the ``.csv`` readers (:mod:`neuromap.events.io.csv`): pandas' C parser,
``chunksize`` rows at a time, for what the faster ones do not read plainly (comment lines after
the first, spaces, floats, empty values, extra quoting), with messages that name the row.

A row with more fields than the header is refused, naming its line (:func:`_scan`, before
pandas reads anything). pandas itself would take the first column of a file whose first rows are
longer than the header as its index and shift every value one column to the left, and it cuts a
long row that begins one of its chunks to the header's length without a word (pandas 2.3,
``chunksize`` 1 or 2: measured). An empty last field (a trailing comma) is no field: rows
``t,x,y,p,`` read as ``t,x,y,p`` (pandas reads the header's columns only, ``usecols``, once the
scan has found no row with more values than those).

A value out of range is quoted as the file writes it (:func:`_text_at` reads the row again as
text): pandas has already made a float of it, ``99999999999999999999`` reads as
``1.0000000000000002e+20``.
"""
from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from neuromap.csv_io import read_csv, to_numbers
from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.io import to_events

FIELDS = EVENT_DTYPE.names


def _reader(path: Path, n: int, fields: int, dtype=None):
    try:
        return read_csv(path, comment="#", skipinitialspace=True, chunksize=n, encoding="utf-8",
                           engine="c", low_memory=False, index_col=False, dtype=dtype,
                           usecols=range(fields) if fields > 0 else None)
    except pd.errors.EmptyDataError:
        raise UserError(f"{path}: empty CSV file (expected header t,x,y,p)") from None


def pandas_chunks(path: Path, n: int, skip: int = 0):
    """``to_events`` chunks of about ``n`` rows from data row ``skip`` on (the rows before were
    read by a faster reader)."""
    row = 0
    fields, long = _scan(path)
    if long is not None:    # pandas would shift its values, or cut them at the start of a chunk
        raise UserError(f"{path}: malformed CSV (Expected {fields} fields in line {long[0]}, saw {long[1]})")
    try:
        with _strict():
            reader = _reader(path, n, fields)
        with reader:
            while True:
                with _strict():     # (not held across a yield: the filters are global)
                    df = next(reader, None)
                if df is None:
                    return
                cols = _columns(path, df, row, lambda c, i: _text_at(path, n, fields, c, i))
                if row + len(df) > skip:
                    k = max(skip - row, 0)
                    yield to_events(*(a[k:] for a in cols), source=f"{path} (rows {row + k + 1}..{row + len(df)})")
                row += len(df)
    except pd.errors.ParserWarning:       # (not expected after _scan)
        raise UserError(f"{path}: malformed CSV (a row has more fields than the header)") from None
    except pd.errors.EmptyDataError:
        raise UserError(f"{path}: empty CSV file (expected header t,x,y,p)") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: malformed CSV ({str(exc).strip().splitlines()[0][:160]})") from None


@contextlib.contextmanager
def _strict():
    """pandas' warning that a row is longer than the header, as an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", pd.errors.ParserWarning)
        yield


def _names(df) -> list:
    return [str(c).strip().lstrip("\ufeff") for c in df.columns]


def _text_at(path: Path, n: int, fields: int, column: str, index: int) -> str | None:
    """The text the file holds for data row ``index`` (from 0) in ``column``, read again as
    strings the way :func:`pandas_chunks` read it; None if it cannot be read."""
    try:
        with _strict():
            reader = _reader(path, n, fields, dtype=str)
        row = 0
        with reader:
            for df in reader:
                if row + len(df) > index:
                    v = df.iloc[index - row, _names(df).index(column)]
                    return None if pd.isna(v) else str(v)
                row += len(df)
    except Exception:   # (an error path: the caller still names the row)
        return None
    return None


def _quoted(text: str | None, fallback) -> str:
    if text is None:
        return repr(fallback)
    return text if len(text) <= 40 else text[:40] + "..."


def _columns(path: Path, df, row: int, text_at=None) -> list:
    """The t, x, y, p columns of chunk ``df`` (its first data row is ``row``), checked;
    ``text_at(column, index)`` gives a value's text as the file holds it (for messages)."""
    text_at = text_at or (lambda c, i: None)
    df.columns = _names(df)
    if row == 0:
        missing = [c for c in FIELDS if c not in df.columns]
        if missing:
            got = ",".join(df.columns[:6])
            raise UserError(f"{path}: CSV header must name columns t,x,y,p "
                            f"(missing {','.join(missing)}; got {got})")
    cols = []
    for c in FIELDS:
        col = df[c]
        if col.dtype.kind not in "biuf":
            num = pd.Series(to_numbers(col.to_numpy()), index=col.index)
            bad = num.isna().to_numpy()
            if bad.any():
                i = int(np.argmax(bad))
                v = col.iloc[i]
                what = "missing value" if pd.isna(v) else f"non-numeric value {str(v)[:40]!r}"
                raise UserError(f"{path}: {what} in column {c} at data row {row + i + 1}")
            col = num
        a = col.to_numpy()
        if a.dtype.kind == "f":
            bad = ~np.isfinite(a) | (np.abs(np.nan_to_num(a)) > 2.0 ** 62)
            if bad.any():
                i = int(np.argmax(bad))
                what = "missing value" if np.isnan(a[i]) else \
                    f"value {_quoted(text_at(c, row + i), a[i])} out of range"
                raise UserError(f"{path}: {what} in column {c} at data row {row + i + 1}")
        elif a.dtype.kind == "u" and a.size and int(a.max()) > 2 ** 62:
            i = int(np.argmax(a > 2 ** 62))
            raise UserError(f"{path}: value {_quoted(text_at(c, row + i), int(a[i]))} out of range in column {c} "
                            f"at data row {row + i + 1}")
        cols.append(a)
    return cols


#: Bytes of the file :func:`_scan` reads at a time.
SCAN_BLOCK = 8 << 20


def _scan(path: Path):
    """``(the header's fields, (line, fields) of the first line with more or None)``
    (:func:`_field_kernel`, over the file in blocks; 0 fields: no header)."""
    kernel, state = _field_kernel(), np.array([1, -1, 0, 0, 0, 0], dtype=np.int64)
    with open(path, "rb") as f:
        while True:
            block = np.frombuffer(f.read(SCAN_BLOCK), dtype=np.uint8)
            found = kernel(block, state, block.size == 0)
            if found or block.size == 0:
                return max(int(state[1]), 0), ((int(state[0]), int(state[3])) if found else None)


_KERNEL = []


def _field_kernel():
    r"""A numba kernel: the first line holding more fields than the header, as pandas' C parser
    reads the file here (``comment="#"``: a ``#`` outside quotes ends the line's data; ``"``
    quotes, ``""`` inside them; blank lines skipped; a line's empty last fields not counted, so
    ``t,x,y,p,`` is four). True when found, with
    ``state`` = (line counted from 1, the header's fields, -, its fields, ...)."""
    if not _KERNEL:
        import numba as nb

        @nb.njit(cache=True, nogil=True)
        def first_long(buf, state, final):  # pragma: no cover - compiled
            # state: line, header fields, commas, fields, in quotes, in a comment (kept across blocks)
            line, header, commas, fields, quoted, comment = state[0], state[1], state[2], state[3], state[4], state[5]
            n = buf.shape[0]
            for i in range(n + 1 if final else n):
                c = buf[i] if i < n else 10
                if quoted:
                    if c == 34:
                        quoted = 0
                    continue
                if c == 10:
                    if fields:
                        if header < 0:
                            header = fields
                        elif fields > header:
                            state[0], state[1], state[3] = line, header, fields
                            return True
                    line += 1
                    commas, fields, comment = 0, 0, 0
                elif comment:
                    continue
                elif c == 35:
                    comment = 1
                elif c == 44:
                    commas += 1
                elif c != 32 and c != 9 and c != 13:
                    fields = commas + 1
                    if c == 34:
                        quoted = 1
            state[0], state[1], state[2], state[3], state[4], state[5] = line, header, commas, fields, quoted, comment
            return False

        _KERNEL.append(first_long)
    return _KERNEL[0]
