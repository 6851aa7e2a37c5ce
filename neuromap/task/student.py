r"""The student hexapod: each output spike of neuron k runs one CPG cycle of leg k.

Each leg has two servos, hip swing :math:`\phi` and lift :math:`\lambda`. A spike of neuron k at
time :math:`t_s` starts one oscillation cycle of period :math:`P` (``cycle_s``) if leg k is idle
(a spike that arrives while its leg is still cycling is counted as ``dropped``); the leg then
waits for the next spike (paper Sec. IV-A). With phase :math:`u = (t - t_s)/P \in [0, 1)`:

.. math::

    \phi(t) = A_{hip}\,\sin(2\pi u), \qquad
    \lambda(t) = A_{lift}\,\max(0, \sin(2\pi u))

so the leg swings forward lifted during the first half cycle (swing) and pushes back on the
ground in the second (stance, lift 0). Outside a cycle both servos rest at 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StudentRun:
    t: np.ndarray         # (S,) seconds
    hip: np.ndarray       # (S, 6) rad
    lift: np.ndarray      # (S, 6) rad
    cycles: list          # (leg, start_s, end_s) for every cycle run
    dropped: int          # spikes that arrived while their leg was busy

    def swing(self) -> np.ndarray:
        """(S, 6) bool: leg is in its swing (lifted) half cycle."""
        return self.lift > 0


def simulate(spikes: np.ndarray, dt: float, *, cycle_s: float = 1.2, hip_amp: float = np.deg2rad(25),
             lift_amp: float = np.deg2rad(30), sample_dt: float = 0.01) -> StudentRun:
    """Student joint trajectories driven by output ``spikes`` (T, 6) bool on steps of ``dt``."""
    T, n = spikes.shape
    t = np.arange(0, T * dt + cycle_s, sample_dt)
    hip = np.zeros((len(t), n))
    lift = np.zeros((len(t), n))
    cycles, dropped = [], 0
    for leg in range(n):
        busy_until = -np.inf
        for k in np.flatnonzero(spikes[:, leg]):
            ts = (k + 1) * dt  # the spike is known at the end of its step
            if ts < busy_until - 1e-12:
                dropped += 1
                continue
            busy_until = ts + cycle_s
            cycles.append((leg + 1, ts, busy_until))
            sel = (t >= ts) & (t < busy_until)
            u = (t[sel] - ts) / cycle_s
            hip[sel, leg] = hip_amp * np.sin(2 * np.pi * u)
            lift[sel, leg] = lift_amp * np.maximum(0.0, np.sin(2 * np.pi * u))
    cycles.sort(key=lambda c: (c[1], c[0]))
    return StudentRun(t, hip, lift, cycles, dropped)


def write_csv(run: StudentRun, path) -> None:
    """Joint trajectories: time_s, hip_1..hip_6, lift_1..lift_6 (radians)."""
    import pandas as pd

    cols = {"time_s": np.round(run.t, 6)}
    for leg in range(run.hip.shape[1]):
        cols[f"hip_{leg + 1}"] = np.round(run.hip[:, leg], 6)
    for leg in range(run.lift.shape[1]):
        cols[f"lift_{leg + 1}"] = np.round(run.lift[:, leg], 6)
    pd.DataFrame(cols).to_csv(path, index=False)
