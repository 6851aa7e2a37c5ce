"""neuromap's numba CSV parser reads a row without end checks where the buffer holds at least
:data:`neuromap.events.io._csv_kernel.ROOM` bytes after its start: every odd row of the crafted variants,
followed by enough rows for that room, and digit runs longer than any field, give the same
events or the same error as pyarrow and pandas reading the file without the parser."""
from __future__ import annotations

import re

import numpy as np
import pytest
from test_io import CSV_VARIANTS, SENSOR

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events import io
from neuromap.events.io import csv as nm_csv

PADDING = "".join(f"{1_000_000 + i},1,2,1\n" for i in range(6))       # 6 rows of 14 bytes
ODD = {
    **{f"{case} + rows": text + ("" if text.endswith(("\n", "\r")) else "\n") + PADDING
       for case, text in CSV_VARIANTS.items()},
    "long digit run in t": "t,x,y,p\n1,2,3,1\n" + "7" * 60 + ",1,1,1\n" + PADDING,
    "long digit run in x": "t,x,y,p\n1,2,3,1\n5," + "1" * 50 + ",1,1\n" + PADDING,
    "x of six digits": "t,x,y,p\n1,2,3,1\n5,000001,1,1\n" + PADDING,
    "y of five digits": "t,x,y,p\n1,2,3,1\n5,1,00047,1\n" + PADDING,
    "t of 18 digits": "t,x,y,p\n1,2,3,1\n" + "0" * 17 + "9,1,1,1\n" + PADDING,
    "longest row": "t,x,y,p\n" + "0" * 18 + ",00001,00002,-1\r\n" + PADDING,
    "cr without lf": "t,x,y,p\n1,2,3,1\r5,6,7,0\n" + PADDING,
}


def _read(p, chunk):
    try:
        return np.concatenate(list(io.iter_chunks(p, chunk, sensor=SENSOR, allow_empty=True)) or
                              [np.empty(0, EVENT_DTYPE)])
    except UserError as exc:
        return str(exc)


def _same_message(msg: str) -> str:   # pandas names the rows it was given, make_events the values
    return re.sub(r"found \[.*\]", "found", re.sub(r" \(rows [0-9.]+\)", "", msg))


@pytest.mark.parametrize("block", [nm_csv.FAST_BLOCK, 64])
def test_rows_read_without_end_checks_match_the_other_readers(tmp_path, monkeypatch, block):
    monkeypatch.setattr(nm_csv, "FAST_BLOCK", block)
    fast = {}
    for i, (case, text) in enumerate(ODD.items()):
        p = tmp_path / f"v{i}.csv"
        p.write_text(text, newline="")
        fast[case] = (p, _read(p, 1000), _read(p, 3))

    def bypassed(*args):      # the numba parser reading nothing: pyarrow and pandas read it all
        return False
        yield

    monkeypatch.setattr(nm_csv, "_fast_chunks", bypassed)
    read_fast = 0
    for case, (p, got, got3) in fast.items():
        want = _read(p, 1000)
        for g in (got, got3):
            if isinstance(want, str):
                assert isinstance(g, str) and _same_message(g) == _same_message(want), case
            else:
                assert not isinstance(g, str), (case, g)
                np.testing.assert_array_equal(g, want)
        read_fast += not isinstance(want, str)
    assert read_fast >= 10          # (valid files among them, so not only errors compared)
