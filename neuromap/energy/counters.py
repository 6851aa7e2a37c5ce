r"""Activity counters of one run directory: what happened, counted the same way for every backend.

A run directory (``neuromap imitate`` for the test phase, ``neuromap train`` for the training phase;
docs/design.md sec. 5) holds ``summary.json``, ``activity.npz`` (per-frame ``events_per_frame``,
``i0_lit_per_frame``, ``i10_lit_per_frame``), ``spikes.csv`` (``step,time_s,neuron``) and, for a test
run, ``input_spikes.npz`` (``s``: bool (T, N), the I10 frames fed to the SNN). :func:`collect` reads
them (through :func:`neuromap.rundir.read_run_dir`, which owns the schema) into :class:`Counters`
by :func:`count`, which also counts a run held in memory (the population benchmark); nothing here depends on a hardware profile (the profile's mapping and
logic parameters turn these into priced quantities in :mod:`neuromap.energy.account`).

Activity model (per frame k of dt, 40 ms by default; N inputs, n neurons, B Andpool blocks of b x b pixels):

* ``frames``              = 1
* ``andpool_applications`` = 1 (the Andpool runs on every frame; the paper's arithmetic runs it once per
  leg movement: :mod:`neuromap.energy.scenarios`)
* ``events``              = DVS events inside the region of interest
* ``i0_lit``              = :math:`L_0[k]`, lit pixels of the cropped binary frame I0
* ``andpool_block_evals`` = B (every block's b*b-input AND, or k-of-b*b threshold, is evaluated every
  frame; k = ``block_threshold``, the run's ``and_threshold``, b*b for the paper's AND)
* ``andpool_input_toggles`` = :math:`2 L_0[k]`: the AND inputs are loaded with frame k and cleared
  after it (return-to-zero), so each lit pixel rises once and falls once and dark pixels never move.
  This is also the upper bound of a hold-last-frame buffer (|I0[k] xor I0[k-1]| <= L0[k] + L0[k-1]).
* ``andpool_synaptic_ops`` = :math:`L_0[k]` and ``andpool_neuron_updates`` = B: the Andpool run as
  neurons instead (one neuron per block, weight 1 from each of its pixels, docs/design.md sec. 2).
* ``input_spikes``        = :math:`L_{10}[k]`, lit I10 pixels = the SNN's input spikes
* ``synaptic_ops``        = :math:`n\,L_{10}[k]` (dense fan-out: every input reaches all n neurons,
  zero weights included, as a dense synapse memory processes them)
* ``synaptic_ops_nonzero`` = :math:`\sum_i s_i[k]\,|\{j: m_{ji} > 0\}|`: only the synapses with a
  non-zero (quantized) weight, what a binary crossbar (TrueNorth) turns into events; when the model
  is found but Loihi 1 cannot hold it (no quantized weights), its float weights' non-zero synapses
  (``weights.npz``: the only weights there are; a weight below half a mantissa step would count here
  and not on the chip); = ``synaptic_ops`` when the run's model is not found
* ``neuron_updates_active`` = :math:`\sum_j [L_{10}[k] > 0 \lor v_j[k-1] \ne 0]` with v the Loihi
  fixed-point state of the run's model (:mod:`neuromap.energy.activity`; SANA-FE's rule, measured);
  when the run's model is not found, :math:`\sum_j [L_{10}[k] > 0 \lor \mathrm{spike}_j[k]]` (an
  undercount: ``meta['active_updates']`` says which). Every other neuron-step is
  ``neuron_updates_inactive`` (the compartment is still serviced: access only). Their sum is n.
* ``output_spikes``       = spikes of the n neurons at step k

A test run of a network imported from NIR (``neuromap import``; ``network_activity.npz``) counts its
own work instead, by the same rules (:mod:`neuromap.energy.network`): ``synaptic_ops`` and
``synaptic_ops_nonzero`` over every projection (input and population spikes, recurrent ones
included), ``neuron_updates`` = all its neurons (n = ``n_neurons``: every population), ``neuron_updates_active``
by SANA-FE's rule on the network's Loihi scale, ``output_spikes`` = the spikes of every population
(each is routed on the chip); the Andpool counters are the same as above. When the network has
neurons outside its output population, ``robot_spikes`` = the output population's spikes
(``spikes.csv``: what the student's CPG controller receives, the only spikes that leave the chip)
and ``n_output`` its neurons (the legs); the paper's network has neither (its one population is the
output: ``robot_spikes`` = ``output_spikes``). The network's structure (synapses held, neurons per
population) comes from the run's model directory (:func:`neuromap.energy.network.network_of`), as
``network``; ``meta['network']`` says where it came from or why it is unknown.

Run-level (not per frame): ``synapse_updates`` (training: each learning step rewrites the labelled
neuron's N weights, ``summary.json`` ``weight_updates`` x N), ``movements`` (ground-truth leg
movements, when known) and ``gait_cycles`` = movements / legs (the output population's neurons; each leg
moves once per cycle in the train, tripod, wave and ripple gaits).

A training directory's ``activity.npz`` covers one pass over the training recording; the pass ran
``loops`` times, so the per-frame arrays are tiled ``loops`` times (its ``spikes.csv`` already spans
every pass).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.rundir import model_dir_of, read_run_dir

#: Per-frame counters, in the order they are reported.
FRAME_COUNTERS = ("frames", "andpool_applications", "events", "i0_lit", "andpool_block_evals", "andpool_input_toggles",
                  "andpool_synaptic_ops", "andpool_neuron_updates", "input_spikes", "synaptic_ops", "synaptic_ops_nonzero",
                  "neuron_updates_active", "neuron_updates_inactive", "neuron_updates", "output_spikes")
#: Run-level counters (no per-frame breakdown).
RUN_COUNTERS = ("synapse_updates", "weight_updates")
#: Per-frame counters only a run of a network with neurons outside its output population has.
LAYER_COUNTERS = ("robot_spikes",)


@dataclass
class Counters:
    """Counted activity of one phase of one run (see the module docstring for each counter)."""

    run_dir: Path
    phase: str                      # "test" or "train"
    dt: float
    n_frames: int                   # frames in the phase (training: frames_per_loop * loops)
    n_neurons: int
    n_inputs: int
    n_blocks: int
    block_inputs: int               # b*b inputs of one Andpool AND
    roi: tuple
    loops: int
    movements: int | None
    gait: str | None
    block_threshold: int | None = None              # k: lit pixels that light a block; None = block_inputs (AND)
    per_frame: dict = field(default_factory=dict)   # name -> (n_frames,) int64
    run_level: dict = field(default_factory=dict)   # name -> int
    output_spikes: np.ndarray | None = None         # (n_frames, output neurons) bool: spikes.csv
    meta: dict = field(default_factory=dict)
    n_output: int | None = None     # neurons of the output population (the legs); None: all n_neurons
    network: object | None = None   # neuromap.energy.network.NetworkShape of an imported network, when known

    @property
    def duration_s(self) -> float:
        return self.n_frames * self.dt

    @property
    def andpool_k(self) -> int:
        """k of the run's Andpool (block_inputs: the paper's AND)."""
        return self.block_inputs if self.block_threshold is None else int(self.block_threshold)

    @property
    def n_output_neurons(self) -> int:
        """Neurons of the output population: one per leg, the ones whose spikes go to the robot."""
        return self.n_neurons if self.n_output is None else self.n_output

    @property
    def imported(self) -> bool:
        """A run of a network imported from NIR (``network_activity.npz``)."""
        return "network" in self.meta

    @property
    def gait_cycles(self) -> float | None:
        return None if self.movements is None else self.movements / self.n_output_neurons

    def total(self, name: str) -> int:
        """Run total of counter ``name`` (per-frame or run-level)."""
        if name in self.per_frame:
            return int(self.per_frame[name].sum())
        if name in self.run_level:
            return int(self.run_level[name])
        raise KeyError(name)

    def totals(self) -> dict:
        d = {k: self.total(k) for k in FRAME_COUNTERS + LAYER_COUNTERS if k in FRAME_COUNTERS or k in self.per_frame}
        d.update({k: int(v) for k, v in self.run_level.items()})
        d["movements"] = self.movements
        d["gait_cycles"] = self.gait_cycles
        return d

    def to_dict(self) -> dict:
        d = {"run_dir": str(self.run_dir), "phase": self.phase, "dt": self.dt, "n_frames": self.n_frames,
             "duration_s": self.duration_s, "n_neurons": self.n_neurons, "n_inputs": self.n_inputs,
             "n_blocks": self.n_blocks, "block_inputs": self.block_inputs, "block_threshold": self.andpool_k,
             "roi": list(self.roi),
             "loops": self.loops, "gait": self.gait, "totals": self.totals()}
        if self.imported:   # a network imported from NIR: its populations (the paper's run has one)
            d["n_output_neurons"] = self.n_output_neurons
            d["network"] = {"source": self.meta["network"],
                            **(self.network.to_dict() if self.network is not None else {})}
        return d


def collect(run_dir: str | Path) -> Counters:
    """Count the activity of ``run_dir`` (a test run or a training directory), read and validated
    by :func:`neuromap.rundir.read_run_dir` (whose one-line UserErrors it passes on)."""
    r = read_run_dir(run_dir)
    n_frames, n_neurons, loops = r.n_frames, r.n_neurons, r.loops
    meta = {"summary": r.summary}
    if r.input_spikes_file is not None:
        meta["input_spikes_file"] = str(r.input_spikes_file)
    spikes = r.spikes

    tile = (lambda a: np.tile(a, loops))
    i0, i10, ev = (tile(r.activity[k]) for k in ("i0_lit_per_frame", "i10_lit_per_frame", "events_per_frame"))
    inp = chip_v = mant = nonzero = None
    active_rule = ""
    if r.phase == "test" and r.input_spikes_file is not None and r.network_activity is None:
        from neuromap.energy.activity import fixed_point_run, model_of
        from neuromap.errors import UserError
        from neuromap.rundir import input_spikes

        inp = input_spikes(r.path).reshape(n_frames, -1)
        try:
            cfg, w, mdir = model_of(r.path)
            if w.shape != (n_neurons, r.n_inputs):
                raise UserError(f"model {mdir} has weights {w.shape}, the run ({n_neurons}, {r.n_inputs})")
        except UserError as exc:
            active_rule = f"; {exc}"
        else:
            _model_meta(meta, cfg, w, mdir)
            try:
                fx = fixed_point_run(inp, cfg, w, mdir)
            except UserError as exc:   # no Loihi mapping: the float weights say which synapses are non-zero
                active_rule = f"; {exc}"
                nonzero, meta["float_weights"] = w != 0, w
            else:
                chip_v, mant = fx.v, fx.mantissas
                active_rule = (f"Loihi fixed-point state of model {mdir}: input in the step, v != 0 "
                               "entering it, or a spike (neuromap.energy.activity)")
                meta["fixed_point"] = fx
    elif r.phase == "train" and r.network_activity is None:   # a model directory: its own model
        from neuromap.errors import UserError
        from neuromap.rundir import load_trained

        try:
            cfg, w = load_trained(r.path)
        except UserError:
            pass
        else:
            _model_meta(meta, cfg, w, str(r.path))
    c = count(i0_lit=i0, i10_lit=i10, events=ev, spikes=spikes, n_inputs=r.n_inputs, and_block=r.and_block,
              roi=r.roi, dt=r.dt, phase=r.phase, loops=loops, movements=r.movements, gait=r.gait, run_dir=r.path,
              inputs=inp, chip_v=chip_v, mantissas=mant, nonzero_weights=nonzero, active_rule=active_rule,
              meta=meta, weight_updates=r.weight_updates, synapse_updates=r.synapse_updates,
              and_threshold=r.block_threshold)
    if r.network_activity is not None:  # a network imported from NIR: its own per-frame work
        _network_counts(c, r)
    return c


def _model_meta(meta: dict, cfg, w, mdir: str) -> None:
    """Record the run's model in ``meta``: ``model_dir`` and ``loihi1_cannot_hold``
    (:func:`neuromap.energy.activity.loihi1_problems`: what of it Loihi 1 cannot hold; the energy's
    mapping then says it does not fit, :mod:`neuromap.energy.derived`). (A test run whose model has
    no Loihi mapping also keeps its ``float_weights`` (n, N), set by :func:`collect`: the weights
    its synaptic ops and connection sparsity are counted on, :mod:`neuromap.energy.metrics`.)"""
    from neuromap.energy.activity import loihi1_problems

    meta["model_dir"] = str(mdir)
    meta["loihi1_cannot_hold"] = loihi1_problems(cfg, w)


def _network_counts(c: Counters, r) -> None:
    """Turn ``c`` (counted from spikes.csv: the output population) into the counters of the whole
    imported network of run ``r`` (module docstring)."""
    from neuromap.energy.network import network_of
    from neuromap.errors import UserError

    na, pf = r.network_activity, c.per_frame
    try:
        c.network = network_of(r.path, r.summary)
        c.meta["network"] = f"structure from the network model {c.network.model_dir} (neuromap.energy.network)"
    except UserError as exc:
        c.meta["network"] = f"structure unknown (synapses held, neurons per population): {exc}"
    n_all = int(na["neurons"][0]) if len(na["neurons"]) else (
        c.network.n_neurons if c.network is not None else r.n_neurons)
    if c.network is not None and c.network.n_neurons != n_all:
        c.meta["network"] = (f"structure unknown: the network model {c.network.model_dir} has {c.network.n_neurons} "
                             f"neurons, the run {n_all}")
        c.network = None
    if n_all != r.n_neurons:   # neurons outside the output population: only the output's spikes leave the chip
        pf["robot_spikes"] = pf["output_spikes"]
        c.n_output, c.n_neurons = r.n_neurons, n_all
    pf["synaptic_ops"] = na["synaptic_ops"]
    pf["synaptic_ops_nonzero"] = na["synaptic_ops_nonzero"]
    pf["neuron_updates"] = na["neurons"]
    pf["neuron_updates_active"] = na["neuron_updates_active"]
    pf["neuron_updates_inactive"] = na["neurons"] - na["neuron_updates_active"]
    pf["output_spikes"] = na["spikes"]
    c.meta["active_updates"] = ("network_activity.npz (neuromap.energy.network): a synaptic event, v != 0 on "
                                "the chip entering the step, or a spike")
    c.meta.pop("synaptic_ops_nonzero", None)


def count(*, i0_lit, i10_lit, events, spikes, n_inputs: int, and_block: int, roi, dt: float, phase: str = "test",
          loops: int = 1, movements: int | None = None, gait: str | None = None, run_dir="", inputs=None,
          chip_v=None, mantissas=None, nonzero_weights=None, active_rule: str = "", meta: dict | None = None,
          weight_updates: int = 0,
          synapse_updates: int = 0, and_threshold: int | None = None) -> Counters:
    """The counters of the module docstring from one phase's per-frame activity (arrays of T frames).

    ``i0_lit``, ``i10_lit``, ``events``: (T,) lit I0 pixels, lit I10 pixels, DVS events in the ROI;
    ``spikes``: (T, n) bool output spikes; ``n_inputs`` = B Andpool blocks of ``and_block`` ^2 pixels,
    each lit at ``and_threshold`` k of them (None: and_block^2, the paper's AND).
    Given ``inputs`` (T, N) bool input spikes and ``chip_v`` (T, n) the Loihi integer v after each
    step, ``neuron_updates_active`` follows SANA-FE's rule (:func:`neuromap.energy.activity.active_updates`;
    ``active_rule`` says where ``chip_v`` came from); given ``inputs`` and ``mantissas`` (n, N),
    ``synaptic_ops_nonzero`` counts the non-zero ones (without mantissas, the True synapses of
    ``nonzero_weights`` (n, N) bool: the float weights' non-zero ones). Without them, the fallbacks
    of the module docstring (noted in ``meta``). :func:`collect` reads a run directory into this; the population benchmark
    (:mod:`neuromap.workflows.population_energy`) counts its runs in memory."""
    spikes = np.asarray(spikes, dtype=bool)
    n_frames, n_neurons = spikes.shape
    i0, i10, ev = (np.asarray(a, dtype=np.int64) for a in (i0_lit, i10_lit, events))
    meta = dict(meta or {})
    n_out = spikes.sum(axis=1).astype(np.int64)
    if inputs is not None and chip_v is not None:
        from neuromap.energy.activity import active_updates

        active = active_updates(inputs, chip_v, spikes)
        meta["active_updates"] = active_rule
    else:
        active = np.where(i10 > 0, n_neurons, n_out).astype(np.int64)
        meta["active_updates"] = "input or spike in the step (no Loihi state: the run's model was not used)" + active_rule
    held = (np.asarray(mantissas) > 0) if mantissas is not None else nonzero_weights
    if inputs is not None and held is not None:
        nonzero = (np.asarray(inputs).reshape(n_frames, -1).astype(np.int64)
                   @ np.asarray(held, dtype=bool).sum(axis=0).astype(np.int64)).astype(np.int64)
        if mantissas is None:
            meta["synaptic_ops_nonzero"] = "the float weights' non-zero synapses (no Loihi mapping to quantize them)"
    else:
        nonzero = n_neurons * i10
        meta["synaptic_ops_nonzero"] = "weights unknown: every synapse counted"
    n_blocks = int(n_inputs)
    ones = np.ones(n_frames, dtype=np.int64)
    pf = {
        "frames": ones,
        "andpool_applications": ones.copy(),
        "events": ev,
        "i0_lit": i0,
        "andpool_block_evals": ones * n_blocks,
        "andpool_input_toggles": 2 * i0,
        "andpool_synaptic_ops": i0.copy(),
        "andpool_neuron_updates": ones * n_blocks,
        "input_spikes": i10,
        "synaptic_ops": n_neurons * i10,
        "synaptic_ops_nonzero": nonzero,
        "neuron_updates_active": active,
        "neuron_updates_inactive": n_neurons - active,
        "neuron_updates": ones * n_neurons,
        "output_spikes": n_out,
    }
    rl = {"weight_updates": int(weight_updates), "synapse_updates": int(synapse_updates)}
    return Counters(run_dir=Path(run_dir), phase=phase, dt=dt, n_frames=n_frames, n_neurons=n_neurons,
                    n_inputs=int(n_inputs), n_blocks=n_blocks, block_inputs=int(and_block) ** 2, roi=tuple(roi),
                    loops=loops, movements=movements, gait=gait, per_frame=pf, run_level=rl, output_spikes=spikes,
                    meta=meta, block_threshold=None if and_threshold is None else int(and_threshold))


def training_dir_of(counters: Counters) -> Path | None:
    """The trained model directory a test run came from, if it holds training counters."""
    return model_dir_of(counters.run_dir, {**counters.meta.get("summary", {}), "phase": counters.phase})
