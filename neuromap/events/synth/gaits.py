"""Gait schedules: which leg starts its CPG cycle when.

A movement is one CPG cycle of one leg, lasting ``cycle_s`` (default 1.2 s). A gait is either a
*sequence of groups* (legs in a group move together, groups follow one another, the sequence
repeats ``loops`` times) or the overlapping *ripple*:

``train``   ``1|2|3|4|5|6`` - one leg at a time, each finishing its cycle before the next (the
            paper's training video).
``tripod``  ``1,3,5|2,4,6``.
``wave``    ``4|5|6|3|2|1`` - one leg at a time, rear to front on the right side, then on the
            left (the metachronal wave gait).
``ripple``  the textbook ripple: on each side rear -> middle -> front a third of a period apart,
            the left side half a period after the right. With a period of 3 cycles every leg
            starts half a cycle after the previous one, in the order 4, 1, 5, 3, 6, 2, so two
            legs are always moving and each overlaps half of its neighbours' cycles. ``pause_s``
            does not apply.
custom      ``"1,3,5|2,4,6"``: groups separated by ``|``, legs in a group by ``,``.

Timing of a group sequence: every group gets a slot of ``slot = cycle_s + pause_s`` (default
1.2 + 0.8 = 2.0 s, so a ``train`` loop is 12 s like the paper's video) and its legs start
``pause_s / 2`` into the slot, so a recording is ``loops * groups * slot`` long and looping it
keeps the same spacing across the seam. The SNN's refractory period is 2 s, so two movements of
the same leg must start at least ``MIN_SAME_LEG_S`` = 2.1 s apart: when a leg recurs ``g`` groups
later (cyclically), the slot is stretched to at least ``2.1 s / g``, rounded up to a multiple of
80 ms (for ``"1|1"`` or ``"2"``: 2.16 s).
Ripple's spacing is 3 cycles (3.6 s by default); a cycle shorter than 0.7 s is refused.
All times are whole microseconds; with the defaults every start is a multiple of 40 ms, so a
re-cut recording's frames line up with its pieces' frames.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuromap.errors import UserError
from neuromap.events.truth import MOVEMENT_DTYPE

MIN_SAME_LEG_S = 2.1
NAMED = {"train": "1|2|3|4|5|6", "tripod": "1,3,5|2,4,6", "wave": "4|5|6|3|2|1"}
RIPPLE_ORDER = (4, 1, 5, 3, 6, 2)
GAIT_NAMES = ("train", "tripod", "wave", "ripple")


@dataclass(frozen=True)
class Gait:
    name: str                      # "train", "tripod", "wave", "ripple" or the custom spec
    groups: tuple                  # tuple of tuples of legs (ripple: one leg per group)
    overlapping: bool = False      # ripple: groups start every half cycle

    @property
    def spec(self) -> str:
        return "|".join(",".join(str(k) for k in g) for g in self.groups)


def parse_gait(spec) -> Gait:
    """``"train"``, ``"tripod"``, ``"wave"``, ``"ripple"`` or ``"1,3,5|2,4,6"`` -> :class:`Gait`."""
    if isinstance(spec, Gait):
        return spec
    if not isinstance(spec, str):
        try:
            groups = tuple(tuple(int(k) for k in g) for g in spec)
        except (TypeError, ValueError):
            raise UserError(f"gait must be a name or a sequence like '1,3,5|2,4,6', got {spec!r}") from None
        return _check_groups(str(spec), groups)
    s = spec.strip().lower()
    if s == "ripple":
        return Gait("ripple", tuple((k,) for k in RIPPLE_ORDER), overlapping=True)
    name = s if s in NAMED else spec.strip()
    text = NAMED.get(s, s)
    if not text or not all(c.isdigit() or c in ",| " for c in text):
        raise UserError(f"unknown gait {spec!r}: use train, tripod, wave, ripple or a sequence like '1,3,5|2,4,6'")
    groups = []
    for part in text.split("|"):
        items = [p.strip() for p in part.split(",")]
        if any(not p for p in items):
            raise UserError(f"gait {spec!r}: empty leg or group (groups are separated by '|', legs by ',')")
        groups.append(tuple(int(p) for p in items))
    return _check_groups(name, tuple(groups))


def _check_groups(name: str, groups: tuple) -> Gait:
    if not groups:
        raise UserError(f"gait {name!r} has no legs")
    for g in groups:
        if not g:
            raise UserError(f"gait {name!r}: empty group")
        bad = [k for k in g if not 1 <= k <= 6]
        if bad:
            raise UserError(f"gait {name!r}: leg {bad[0]} outside 1..6")
        if len(set(g)) != len(g):
            raise UserError(f"gait {name!r}: a leg appears twice in one group {g}")
    return Gait(name, groups)


def _us(seconds: float, what: str) -> int:
    try:
        v = float(seconds)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a number of seconds, got {seconds!r}") from None
    if not math.isfinite(v) or v < 0:
        raise UserError(f"{what} must be a non-negative number of seconds, got {seconds!r}")
    return int(round(v * 1e6))


def slot_us(gait: Gait, cycle_s: float = 1.2, pause_s: float = 0.8) -> int:
    """Slot length of one group (see module doc); ripple: half a cycle."""
    cycle, pause = _us(cycle_s, "cycle"), _us(pause_s, "pause")
    if gait.overlapping:
        return cycle // 2
    n = len(gait.groups)
    gap = n  # cyclic distance (in groups) between two occurrences of the same leg
    for k in {k for g in gait.groups for k in g}:
        idx = [i for i, g in enumerate(gait.groups) if k in g]
        d = [(idx[(j + 1) % len(idx)] - idx[j]) % n or n for j in range(len(idx))]
        gap = min(gap, min(d))
    need = int(math.ceil(MIN_SAME_LEG_S * 1e6 / gap))
    if need > cycle + pause:   # stretched: keep it a whole number of 2 x 40 ms frames
        return int(math.ceil(need / 80_000)) * 80_000
    return cycle + pause


def schedule(gait, loops: int = 1, cycle_s: float = 1.2, pause_s: float = 0.8):
    """Movements of ``loops`` repetitions of ``gait``: (MOVEMENT_DTYPE array, duration_us)."""
    g = parse_gait(gait)
    try:
        loops_i = int(loops)
    except (TypeError, ValueError):
        raise UserError(f"loops must be a positive integer, got {loops!r}") from None
    if loops_i != loops or loops_i < 1:
        raise UserError(f"loops must be a positive integer, got {loops!r}")
    cycle, pause = _us(cycle_s, "cycle"), _us(pause_s, "pause")
    if cycle <= 0:
        raise UserError("cycle must be longer than 0 s")
    slot = slot_us(g, cycle_s, pause_s)
    rows = []
    if g.overlapping:
        if 3 * cycle < MIN_SAME_LEG_S * 1e6:
            raise UserError(f"ripple needs a cycle of at least {MIN_SAME_LEG_S / 3:.2f} s "
                            f"(same-leg starts are 3 cycles apart), got {cycle / 1e6:g} s")
        lead = pause // 2
        n = loops_i * len(g.groups)
        for i in range(n):
            start = lead + i * slot
            rows.append((g.groups[i % len(g.groups)][0], start, start + cycle))
        duration = lead + (n - 1) * slot + cycle + pause // 2
    else:
        lead = (slot - cycle) // 2
        n = loops_i * len(g.groups)
        for i in range(n):
            start = i * slot + lead
            for k in g.groups[i % len(g.groups)]:
                rows.append((k, start, start + cycle))
        duration = n * slot
    m = np.array(rows, dtype=MOVEMENT_DTYPE)
    m = m[np.lexsort((m["leg"], m["start_us"]))]
    return m, int(duration)


def min_same_leg_spacing_s(movements) -> float:
    """Smallest start-to-start interval of two movements of the same leg (inf if none recurs)."""
    m = np.asarray(movements, dtype=MOVEMENT_DTYPE)
    best = math.inf
    for k in np.unique(m["leg"]):
        s = np.sort(m["start_us"][m["leg"] == k])
        if s.size > 1:
            best = min(best, float(np.diff(s).min()) * 1e-6)
    return best
