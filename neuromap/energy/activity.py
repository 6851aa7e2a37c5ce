r"""Which neuron-steps a Loihi core updates: the fixed-point (CUBA) twin of a run's model.

A Loihi compartment is serviced every step; it is *updated* (the energy of an active neuron)
when it has state to change. SANA-FE's Loihi soma (``loihi_lif``, sanafe 2.2.9, measured) charges
``energy_update_neuron`` in step k exactly when a synaptic event reaches the neuron in step k (any
weight, zero included), its membrane potential entering the step is non-zero, or it fires (without
the model's ``reset_conductance``, a neuron whose refractory clamp just ended can fire from its
current alone):

.. math::

    A[k] = \sum_j \big[\,L_{10}[k] > 0 \;\lor\; v_j[k-1] \ne 0 \;\lor\; \mathrm{spike}_j[k]\,\big]

(dense fan-out: every input spike reaches all n neurons). With the model's slow membrane
(tau = 4 s) a neuron that received input keeps a non-zero v for hundreds of steps, so counting
only steps with input or a spike (the fallback when the run's model is not found) undercounts.
``v`` is the integer state of :func:`neuromap.loihi.mapping.loihi_run` (bit-exact with the
``lava-fixed`` backend), driven by the run's input spikes with the run's model's weights; on
the chip v decays to exactly 0 by truncation, after a spike it is reset to 0 and held there
for the refractory period.

A model Loihi 1 cannot hold (:func:`neuromap.loihi.mapping.loihi1_limits`: a refractory period
beyond 63 steps) has no Loihi fixed-point state: :func:`fixed_point_run` then raises a one-line
:class:`UserError` saying so, and the counters (:func:`neuromap.energy.counters.collect`) fall back
to counting steps with input or a spike, with that reason in ``meta['active_updates']``; the
SANA-FE check, which simulates the mapped network, is then left out with the same reason.
:func:`loihi1_problems` lists everything of a model that Loihi 1 cannot hold, in the words of the
definitions ``lava-fixed`` refuses it by (the energy report's "fits" says which, not only cores).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuromap.errors import UserError


@dataclass
class FixedPointRun:
    """The run's model on the Loihi fixed-point mapping, driven by the run's input spikes."""

    mapping: object          # neuromap.loihi.mapping.LoihiMapping
    mantissas: np.ndarray    # (n, N) int weight mantissas
    spikes: np.ndarray       # (T, n) bool
    v: np.ndarray            # (T, n) int64, after each step
    model_dir: str
    u: np.ndarray | None = None   # (T, n) int64, after each step

    @property
    def overflowed(self) -> int:
        """Neuron-steps whose 24-bit state wrapped (u or v negative: with excitatory weights only an
        overflow of u past 2^23 makes them so)."""
        if self.u is None:
            return 0
        return int(((self.u < 0) | (self.v < 0)).sum())


def model_of(run_dir) -> tuple[object, np.ndarray, str]:
    """(cfg, w, model_dir) of the model a test run was made with (``summary.json`` ``model``).

    Raises :class:`UserError` when the run names no model or its directory is unreadable."""
    from neuromap.rundir import load_trained

    run_dir = Path(run_dir)
    try:
        m = json.loads((run_dir / "summary.json").read_text()).get("model")
    except (OSError, ValueError):
        m = None
    if not isinstance(m, str):
        raise UserError(f"{run_dir}: summary.json names no model directory ('model')")
    p = Path(m)
    if not p.is_absolute() and not p.exists():
        p = run_dir / m
    cfg, w = load_trained(p)
    return cfg, w, str(p)


def loihi1_problems(cfg, w: np.ndarray | None = None) -> list[str]:
    """What of model ``cfg`` (weights ``w``) Loihi 1 cannot hold, one phrase each (empty: all of it).

    The same definitions ``lava-fixed`` refuses a model by, not restated here: the chip's limits of
    :func:`neuromap.loihi.mapping.loihi1_limits` (the refractory clamp) and whatever else
    :func:`neuromap.loihi.mapping.map_model` cannot put into Loihi 1's integer parameters (12-bit
    decays, a threshold of at least 1)."""
    from neuromap.loihi.mapping import loihi1_limits, map_model

    problems = list(loihi1_limits(cfg))
    try:
        map_model(cfg, w, chip_limits=False)
    except UserError as exc:
        problems.append(str(exc))
    return problems


def fixed_point_run(s: np.ndarray, cfg, w: np.ndarray, model_dir: str = "") -> FixedPointRun:
    """Run the integer twin of ``lava-fixed`` (mapping parameters of :func:`map_model`) on ``s`` (T, N).

    :class:`UserError` when Loihi 1 cannot hold the model (module docstring): nothing to run."""
    from neuromap.loihi.mapping import loihi1_limits, loihi_run, map_model

    problems = loihi1_limits(cfg)
    if problems:
        raise UserError(f"model {model_dir or '(in memory)'}: Loihi 1 cannot hold it ({'; '.join(problems)}), so "
                        f"there is no Loihi fixed-point state to run: active neuron updates are counted as the steps "
                        f"with input or a spike")
    m = map_model(cfg, w)
    mant = m.quantize(w)
    spikes, u, v = loihi_run(np.asarray(s, dtype=bool), mant, m)
    return FixedPointRun(m, mant, spikes, v, model_dir, u)


def active_updates(s: np.ndarray, v: np.ndarray, spikes: np.ndarray | None = None) -> np.ndarray:
    """Per-frame count of updated neurons (module docstring): input this step, v entering it non-zero, or a spike."""
    s = np.asarray(s, dtype=bool).reshape(len(s), -1)
    v = np.asarray(v)
    n = v.shape[1]
    prev_nonzero = np.zeros_like(v, dtype=bool)
    prev_nonzero[1:] = v[:-1] != 0
    if spikes is not None:
        prev_nonzero |= np.asarray(spikes, dtype=bool)
    has_input = s.any(axis=1)
    return np.where(has_input, n, prev_nonzero.sum(axis=1)).astype(np.int64)
