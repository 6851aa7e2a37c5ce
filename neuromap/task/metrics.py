"""Gait accuracy: does each expert leg movement make its own neuron spike, and nothing else?

Matching rule (one definition used by training convergence, imitate summaries and the report):
a movement of leg L spanning frames [s, e] (s = start_us // frame, e = end_us // frame) is *hit*
when neuron L spikes in the window [s, e + latency_steps]; the first such spike is its match.
Every output spike that is not the match of some movement is *false* (wrong neuron, a second
spike in one movement, or a spike outside every movement). Latency = match time - movement start.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from neuromap.config import window_us

#: Default allowance after a movement ends, in seconds (3 frames of 40 ms).
LATENCY_S = 0.12


@dataclass
class GaitScore:
    movements: int
    hits: int
    spikes: int
    false_spikes: int
    latency_median_s: float | None
    latency_max_s: float | None
    per_leg_hits: list
    per_leg_movements: list

    @property
    def hit_rate(self) -> float:
        return self.hits / self.movements if self.movements else float("nan")

    @property
    def false_rate(self) -> float:
        return self.false_spikes / self.spikes if self.spikes else 0.0

    @property
    def perfect(self) -> bool:
        return self.hits == self.movements and self.false_spikes == 0

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(hit_rate=self.hit_rate, false_rate=self.false_rate)
        return d


def movement_steps(movements: np.ndarray, dt: float) -> np.ndarray:
    """(M, 3) int: leg, first step, last step of each movement (MOVEMENT_DTYPE rows)."""
    win = window_us(dt)
    return np.column_stack([movements["leg"].astype(np.int64), movements["start_us"] // win,
                            movements["end_us"] // win]) if len(movements) else np.zeros((0, 3), np.int64)


def scoring_windows(movements: np.ndarray, dt: float, T: int, latency_s: float = LATENCY_S):
    """``(leg, first step, step after the last)`` of each movement's scoring window in a run of T
    steps: its frames plus ``latency_s``. A re-cut can start a movement up to half a frame before
    t = 0 (step -1): its window starts at step 0 (a negative start would index from the end)."""
    lat = int(round(latency_s / dt))
    for leg, s, e in movement_steps(movements, dt):
        yield int(leg), max(int(s), 0), min(int(e) + lat, T - 1) + 1


def score(spikes: np.ndarray, movements: np.ndarray, dt: float, *, latency_s: float = LATENCY_S,
          n_legs: int = 6) -> GaitScore:
    """Score output ``spikes`` (T, n) bool against ground-truth ``movements`` (MOVEMENT_DTYPE)."""
    mv = movement_steps(movements, dt)
    used = np.zeros_like(spikes, dtype=bool)
    latencies = []
    per_hits = [0] * n_legs
    per_mv = [0] * n_legs
    T = len(spikes)
    for (leg, s0, b), s in zip(scoring_windows(movements, dt, T, latency_s), mv[:, 1]):
        per_mv[leg - 1] += 1
        col = spikes[s0:b, leg - 1] & ~used[s0:b, leg - 1]
        hit = np.flatnonzero(col)
        if hit.size:
            used[s0 + hit[0], leg - 1] = True
            latencies.append((s0 + hit[0] - s) * dt)
            per_hits[leg - 1] += 1
    n_spikes = int(spikes.sum())
    lat = np.array(latencies)
    return GaitScore(movements=len(mv), hits=int(len(latencies)), spikes=n_spikes,
                     false_spikes=n_spikes - int(used.sum()),
                     latency_median_s=float(np.median(lat)) if lat.size else None,
                     latency_max_s=float(lat.max()) if lat.size else None,
                     per_leg_hits=per_hits, per_leg_movements=per_mv)
