"""The numba parser of neuromap's own CSV rows ``t,x,y,p`` (reader 1 of :mod:`neuromap.events.io.csv`).

Rows of plain decimal integers, ``\n`` or ``\r\n`` line ends, parsed straight into EVENT_DTYPE. It
stops at the first row it cannot store exactly (another byte, an empty field, a timestamp of 19
digits or more, x or y above 65535, a polarity other than 0, 1, -1), and the next reader takes over
from that row. Compiled on first use (numba, cached on disk). The kernels are module-level
functions: as closures over one another (defined inside a function, so that numba was imported
only when needed), numba's cache missed in every new process and compiled them again, 2-3 s a
process. The CSV reader imports this module when it first parses.
"""
from __future__ import annotations

import numba as nb

#: Bytes left in the buffer from which the parser reads a row without end checks (a row it reads
#: is at most 35 bytes, and it looks at most 36 past the row's start).
ROOM = 40


@nb.njit(cache=True, nogil=True, inline="always")
def field(buf, pos, end, final, max_digits, max_value):  # pragma: no cover - compiled
    """One unsigned decimal field and its comma: (value, position after the comma,
    status: -1 read, 0 ``buf`` ends inside it (2 at the end of the file), 2 not a field
    of at most ``max_digits`` digits and ``max_value``)."""
    v = 0
    nd = 0
    while pos < end:
        c = buf[pos]
        if c < 48 or c > 57:
            break
        v = v * 10 + (c - 48)
        nd += 1
        pos += 1
    if pos >= end:
        return v, pos, 2 if final else 0
    if buf[pos] != 44 or nd == 0 or nd > max_digits or v > max_value:
        return v, pos, 2
    return v, pos + 1, -1

@nb.njit(cache=True, nogil=True, inline="always")
def digits(buf, pos, most):  # pragma: no cover - compiled
    """Up to ``most`` decimal digits from ``pos``, no end check (the caller has room):
    (value, count, position after them)."""
    v = 0
    nd = 0
    d = nb.uint32(buf[pos]) - nb.uint32(48)    # (a byte below "0" wraps to a large value)
    while d <= 9 and nd < most:
        v = v * 10 + nb.int64(d)
        nd += 1
        pos += 1
        d = nb.uint32(buf[pos]) - nb.uint32(48)
    return v, nd, pos

@nb.njit(cache=True, nogil=True, inline="always")
def checked_row(buf, pos, end, final):  # pragma: no cover - compiled
    """One row with an end check at every byte: (t, x, y, p, position, status: -1 read,
    else :func:`parse`'s status for the row)."""
    if pos >= end:
        return 0, 0, 0, 0, pos, 0
    t, pos, st = field(buf, pos, end, final, 18, 999999999999999999)   # t: 1-18 digits
    if st >= 0:
        return 0, 0, 0, 0, pos, st
    x, pos, st = field(buf, pos, end, final, 5, 65535)                 # x: 1-5 digits
    if st >= 0:
        return 0, 0, 0, 0, pos, st
    y, pos, st = field(buf, pos, end, final, 5, 65535)                 # y: 1-5 digits
    if st >= 0:
        return 0, 0, 0, 0, pos, st
    neg = pos < end and buf[pos] == 45      # p: 0, 1 or -1
    if neg:
        pos += 1
    if pos >= end:
        return 0, 0, 0, 0, pos, 2 if final else 0
    c = buf[pos]
    if c == 49:
        pv = 0 if neg else 1       # -1 is stored as 0, as the other readers do
    elif c == 48 and not neg:
        pv = 0
    else:
        return 0, 0, 0, 0, pos, 2
    pos += 1
    if pos < end and buf[pos] == 13:
        pos += 1
    if pos < end:          # the line end (the file's last row may have none)
        if buf[pos] != 10:
            return 0, 0, 0, 0, pos, 2
        pos += 1
    elif not final:
        return 0, 0, 0, 0, pos, 0
    elif buf[pos - 1] == 13:       # a lone carriage return at the end of the file
        return 0, 0, 0, 0, pos, 2
    return t, x, y, pv, pos, -1

@nb.njit(cache=True, nogil=True)
def parse(buf, pos, end, final, out, k):  # pragma: no cover - compiled
    n_out = out.shape[0]
    while k < n_out:
        start = pos
        if pos + ROOM <= end:
            # a row this parser reads is at most 35 bytes (18 + 5 + 5 digits, 3 commas,
            # "-1", "\r\n"), and no loop below looks further than that past its start,
            # so no byte needs an end check: the same rows and statuses as checked_row
            t, nd, pos = digits(buf, pos, 19)
            if buf[pos] != 44 or nd == 0 or nd > 18:
                return start, k, 2
            x, nd, pos = digits(buf, pos + 1, 6)
            if buf[pos] != 44 or nd == 0 or nd > 5 or x > 65535:
                return start, k, 2
            y, nd, pos = digits(buf, pos + 1, 6)
            if buf[pos] != 44 or nd == 0 or nd > 5 or y > 65535:
                return start, k, 2
            pos += 1
            neg = buf[pos] == 45
            if neg:
                pos += 1
            c = buf[pos]
            if c == 49:
                pv = 0 if neg else 1
            elif c == 48 and not neg:
                pv = 0
            else:
                return start, k, 2
            pos += 1
            if buf[pos] == 13:
                pos += 1
            if buf[pos] != 10:
                return start, k, 2
            pos += 1
        else:
            t, x, y, pv, pos, st = checked_row(buf, pos, end, final)
            if st >= 0:
                return start, k, st
        e = out[k]
        e.t = t
        e.x = x
        e.y = y
        e.p = pv
        k += 1
    return pos, k, 1


def parse_kernel():
    """The numba parser of rows ``t,x,y,p``: ``parse(buf, pos, end, final, out, k) -> (pos, k,
    status)`` parses rows from ``buf[pos:end]`` into ``out[k:]``; status 0: ``buf`` ends inside a
    row (``pos`` is its start; at the end of the file, ``final``, a last row without line end is
    taken), 1: ``out`` is full, 2: the row at ``pos`` is not one it reads (the next reader takes
    over there). It only parses: the registry validates the events (order, sensor, span)."""
    return parse
