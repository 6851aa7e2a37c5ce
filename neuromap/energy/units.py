"""Formatting of energies for tables and messages."""
from __future__ import annotations

import math


def fmt_j(x: float | None) -> str:
    """``x`` joules with an SI prefix and three significant digits (``'—'`` for None / NaN)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if x == 0:
        return "0 J"
    a = abs(x)
    for unit, f in (("J", 1), ("mJ", 1e-3), ("µJ", 1e-6), ("nJ", 1e-9), ("pJ", 1e-12), ("fJ", 1e-15)):
        if a >= f or unit == "fJ":
            return f"{x / f:.3g} {unit}"
    return f"{x:.3g} J"

