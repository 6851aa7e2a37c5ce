"""CSV tables read with pandas, safely: :func:`read_csv`, the one place neuromap calls
``pandas.read_csv`` (event recordings' slow path, run directories' spikes and student tables, the
population's robots table), and :func:`to_numbers` instead of ``pandas.to_numeric``.

Why: pandas' own float parser (its default ``float_precision``, "high", and "legacy"'s fast path
alike in 2.3.3, the version this project pins) crashes the interpreter (SIGSEGV) on a number with
an exponent of many digits, ``1e30029571461243``: an ``int`` overflow while it accumulates the
exponent (pandas-dev/pandas#63089, fixed by #63098 after 2.3.3). ``make fuzz`` found it in
neuromap's CSV reader on 2026-12-25 (a mutated recording; tests/fuzz_corpus/). With
``float_precision="round_trip"`` pandas parses floats with Python's own ``PyOS_string_to_double``,
which has no such overflow: such a value comes back as text, which the callers refuse with one
``error:`` line like any other text where a number belongs. ``pandas.to_numeric`` has the same
parser and the same crash on that text, so text columns are converted by :func:`to_numbers`."""
from __future__ import annotations


def read_csv(path, **kwargs):
    """``pandas.read_csv(path, **kwargs)`` with ``float_precision="round_trip"`` (module
    docstring)."""
    import pandas as pd

    kwargs.setdefault("float_precision", "round_trip")
    return pd.read_csv(path, **kwargs)


def to_numbers(values) -> "np.ndarray":
    """float64 values of the texts (or numbers) ``values``, NaN where one is not a decimal number:
    ``pandas.to_numeric(values, errors="coerce")`` without pandas' parser (module docstring), by
    Python's ``float`` (an exponent past the float range gives inf; digit separators ``_``, which
    ``float`` allows and pandas does not, give NaN)."""
    import numpy as np

    out = np.empty(len(values), np.float64)
    for i, v in enumerate(values):
        if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
            out[i] = float(v)
            continue
        try:
            text = str(v)
            out[i] = float("nan") if "_" in text else float(text)
        except (ValueError, TypeError, OverflowError):
            out[i] = float("nan")
    return out
