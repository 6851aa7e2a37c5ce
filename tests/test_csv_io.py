"""neuromap.csv_io: pandas' CSV reading without the parser that crashes the interpreter on an
exponent of many digits (pandas-dev/pandas#63089, pandas 2.3.3)."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np

from neuromap.csv_io import to_numbers

HUGE = "1e30029571461243"


def test_read_csv_reads_a_huge_exponent_as_text(tmp_path):
    """In a child process, so that a crash fails this test instead of ending the suite: neuromap's
    read_csv reads the file, the value as text, where pandas 2.3.3's own read_csv dies by SIGSEGV
    (measured 2026-12-25; a later pandas may not, and the workaround then costs only speed)."""
    p = tmp_path / "huge.csv"
    p.write_text(f"a,b\n10,1\n{HUGE},2\n")
    ours = subprocess.run([sys.executable, "-c", "from neuromap.csv_io import read_csv; "
                           f"df = read_csv({str(p)!r}, comment='#'); print(df['a'].tolist())"],
                          capture_output=True, text=True)
    assert ours.returncode == 0, ours.stderr
    assert ours.stdout.strip() == f"['10', '{HUGE}']"


def test_to_numbers_is_to_numeric_without_pandas_parser():
    got = to_numbers(np.array(["10", " 2.5", HUGE, "-1e-3", "x", "", "1_000", "nan", None, 7], dtype=object))
    assert got[0] == 10 and got[1] == 2.5 and math.isinf(got[2]) and got[3] == -1e-3 and got[9] == 7
    assert all(math.isnan(v) for v in got[4:9])


def test_a_recording_with_a_huge_exponent_is_one_error_line(tmp_path):
    from nm_cli import run_main

    p = tmp_path / "huge.csv"
    p.write_text(f"# sensor_size=64,48\nt,x,y,p\n10,1,2,1\n{HUGE},1,2,1\n")
    r = run_main("info", str(p), "--check")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("error:") and f"value {HUGE} out of range in column t" in r.stderr, r.stderr
