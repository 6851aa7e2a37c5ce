r"""Numpy reference of the paper's SNN: the definition every other backend must reproduce.

It runs the neuron step and Algorithm 1 of :mod:`neuromap.snn.model` (where the equations are
stated) over a sequence of frames: :func:`run` with fixed weights, :func:`train_pass` learning.
"""
from __future__ import annotations

import numpy as np

from neuromap.config import ModelConfig
from neuromap.snn.backend import SnnRun
from neuromap.snn.model import Alg1Params, CondLIFParams, NeuronState, alg1_update, neuron_step


def step(state: NeuronState, drive: np.ndarray, cfg) -> np.ndarray:
    """Advance ``state`` in place by one step given the synaptic drive ``W @ s[k]``; return spikes.
    ``cfg``: a :class:`ModelConfig` or :class:`~neuromap.snn.model.CondLIFParams`."""
    p = cfg if isinstance(cfg, CondLIFParams) else CondLIFParams.from_config(cfg)
    state.v, state.g, state.refrac, spikes = neuron_step(state.v, state.g, state.refrac, drive, p)
    return spikes


def run(frames: np.ndarray, w: np.ndarray, cfg: ModelConfig, state: NeuronState | None = None) -> SnnRun:
    """Run the SNN with fixed weights ``w`` (n, N) over ``frames`` (T, N) bool (or (T, H, W))."""
    s = np.asarray(frames)
    s = s.reshape(s.shape[0], int(np.prod(s.shape[1:])))  # (T, N); T = 0 included
    drive = s.astype(np.float64) @ np.asarray(w, dtype=np.float64).T  # (T, n)
    st = state or NeuronState.initial(cfg)
    p = CondLIFParams.from_config(cfg)
    T, n = drive.shape
    spikes = np.zeros((T, n), dtype=bool)
    vs = np.empty((T, n))
    gs = np.empty((T, n))
    for k in range(T):
        spikes[k] = step(st, drive[k], p)
        vs[k] = st.v
        gs[k] = st.g
    return SnnRun(spikes, vs, gs)


def train_pass(frames: np.ndarray, labels: np.ndarray, w: np.ndarray, cfg: ModelConfig, *,
               state: NeuronState | None = None, step0: int = 0) -> tuple[SnnRun, NeuronState]:
    """One pass of Algorithm 1 over ``frames`` (T, N) with leg ``labels`` (T,) int, 0 = none.

    Updates ``w`` in place. ``step0`` is the global step of frames[0] (sets the decay of p, m).
    Returns the run (spikes, traces) and the neuron state at the end, to continue the next loop.
    """
    s = np.asarray(frames)
    s = s.reshape(s.shape[0], int(np.prod(s.shape[1:]))).astype(bool)
    st = state or NeuronState.initial(cfg)
    p, lp = CondLIFParams.from_config(cfg), Alg1Params.from_config(cfg)
    T = len(s)
    n = cfg.n_neurons
    spikes = np.zeros((T, n), dtype=bool)
    vs = np.empty((T, n))
    gs = np.empty((T, n))
    for k in range(T):
        lit = np.flatnonzero(s[k])
        drive = w[:, lit].sum(axis=1)
        spikes[k] = step(st, drive, p)
        vs[k] = st.v
        gs[k] = st.g
        if lit.size and labels[k] > 0:
            alg1_update(w, s[k], int(labels[k]), (step0 + k) * cfg.dt, lp)
    return SnnRun(spikes, vs, gs), st


def describe(cfg: ModelConfig, w: np.ndarray) -> dict:
    """What this backend runs."""
    return {"backend": "numpy (float64 reference: neuromap.snn.model's step and Algorithm 1)", "arithmetic": "float"}
