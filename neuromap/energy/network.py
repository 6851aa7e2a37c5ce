r"""Activity counters of a run of a network imported from NIR (``network_activity.npz``).

The same rules as the paper's network (:mod:`neuromap.energy.counters`,
:mod:`neuromap.energy.activity`), per population of a :class:`neuromap.snn.graph.Network`, per step k:

* ``synaptic_ops``: each input or population spike (recurrent ones a step later) costs its fan-out in
  synapse memory: every target neuron for a dense projection (zero weights included), the non-zero
  weights for a sparse one (:func:`neuromap.snn.graph.is_sparse`);
* ``neuron_updates_active``: SANA-FE's Loihi rule, a neuron is updated in step k when a synaptic
  event reaches it, its membrane potential entering the step is non-zero on the chip, or it fires.
  "Non-zero on the chip" is :math:`|v_L[k-1]|\,64 s \ge 1` with the population's Loihi scale s
  (:mod:`neuromap.loihi.graph_mapping`): exact for a ``lava-fixed`` run (its v is the integer
  state), the float run's v put on that grid otherwise;
* ``synaptic_ops_nonzero``: the same, counting only synapses whose Loihi weight mantissa is non-zero
  (:mod:`neuromap.loihi.graph_mapping`, as :mod:`neuromap.energy.counters` does for the paper's network);
* ``spikes``: every population's spikes; ``neurons``: all neurons of the network.

The output population's spikes (what the student, and the robot, receive) are ``spikes.csv``;
:func:`network_of` reads the structure (:class:`NetworkShape`: neurons per population, synapses
held) from the run's model directory, for the counts that need more than the run's activity.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuromap.errors import UserError


def activity(g, net, s_in) -> dict:
    """(T,) int64 arrays ``synaptic_ops``, ``synaptic_ops_nonzero``, ``neuron_updates_active``,
    ``spikes``, ``neurons``."""
    from neuromap.loihi.graph_mapping import map_network, proj_key
    from neuromap.snn.graph import is_sparse, lava_form

    s_in = np.asarray(s_in).reshape(len(s_in), -1).astype(bool)
    T = len(s_in)
    maps = map_network(net)
    ops = np.zeros(T, np.int64)
    ops_nz = np.zeros(T, np.int64)
    recv = {p.name: np.zeros((T, p.n), bool) for p in net.populations}
    for pr in net.projections:
        src = s_in if pr.src == "input" else g.spikes[pr.src]
        if pr.recurrent:
            src = np.vstack([np.zeros((1, src.shape[1]), bool), src[:-1]])
        nz = pr.weight != 0
        fan = nz if is_sparse(pr.weight) else np.ones_like(nz)
        ops += src.astype(np.int64) @ fan.sum(axis=0).astype(np.int64)
        mant = maps[pr.dst].weights[proj_key(pr)][0]
        ops_nz += src.astype(np.int64) @ (mant != 0).sum(axis=0).astype(np.int64)
        recv[pr.dst] |= (src.astype(np.int64) @ fan.T.astype(np.int64)) > 0
    active = np.zeros(T, np.int64)
    spikes = np.zeros(T, np.int64)
    for p in net.populations:
        f = lava_form(p, net.dt)
        v_l = (np.asarray(g.v[p.name], np.float64) - f.offset) / f.theta
        prev = np.zeros((T, p.n), bool)
        prev[1:] = np.abs(v_l[:-1]) * 64.0 * maps[p.name].scale >= 1.0
        prev[0] = np.abs(f.v0) * 64.0 * maps[p.name].scale >= 1.0
        active += (recv[p.name] | prev | g.spikes[p.name]).sum(axis=1)
        spikes += g.spikes[p.name].sum(axis=1)
    return {"synaptic_ops": ops, "synaptic_ops_nonzero": ops_nz, "neuron_updates_active": active, "spikes": spikes,
            "neurons": np.full(T, net.n_neurons, np.int64)}


@dataclass(frozen=True)
class NetworkShape:
    r"""What the accounting needs of an imported network's structure (from its model directory).

    Synapses *held* follow the fan-out rule of :func:`activity`: every entry of a dense projection
    (zero weights included, as a dense synapse memory holds them), the non-zero weights of a sparse
    one. ``synapses_zero``: held synapses whose Loihi weight mantissa is 0; ``input_neurons``: the
    neurons of the populations the input projects into; ``input_synapses``: the synapses held from
    the input (its fan-out). For whether a chip holds it (:mod:`neuromap.energy.derived`):
    ``population_axons``, the neurons of the network's own populations whose spikes reach a
    population (each needs an input axon on a core besides the input's; recurrent ones included),
    and ``loihi1_cannot_hold``, what of it Loihi 1 cannot hold, one line each
    (:func:`neuromap.loihi.graph_mapping.loihi1_problems`, the refusals of ``lava-fixed``)."""

    populations: dict       # name -> neurons, in the network's order
    output: str
    synapses: int
    synapses_zero: int
    input_neurons: int
    input_synapses: int
    model_dir: str
    population_axons: int = 0
    loihi1_cannot_hold: tuple = ()

    @property
    def n_neurons(self) -> int:
        return sum(self.populations.values())

    def to_dict(self) -> dict:
        return {"model": self.model_dir, "populations": dict(self.populations), "output": self.output,
                "synapses": self.synapses, "synapses_zero_weight": self.synapses_zero,
                "input_neurons": self.input_neurons, "input_synapses": self.input_synapses,
                "population_axons": self.population_axons, "loihi1_cannot_hold": list(self.loihi1_cannot_hold)}


def shape(net, model_dir: str = "") -> NetworkShape:
    """The :class:`NetworkShape` of a :class:`neuromap.snn.graph.Network`."""
    from neuromap.loihi.graph_mapping import loihi1_problems, map_network, proj_key
    from neuromap.snn.graph import is_sparse

    maps = map_network(net)
    held = zero = in_syn = 0
    fed = set()
    sources = {p.name: np.zeros(p.n, bool) for p in net.populations}   # population neurons with a synapse held
    for pr in net.projections:
        fan = (pr.weight != 0) if is_sparse(pr.weight) else np.ones(pr.weight.shape, bool)
        mant = maps[pr.dst].weights[proj_key(pr)][0]
        held += int(fan.sum())
        zero += int((fan & (mant == 0)).sum())
        if pr.src == "input":
            fed.add(pr.dst)
            in_syn += int(fan.sum())
        else:
            sources[pr.src] |= fan.any(axis=0)
    pops = {p.name: int(p.n) for p in net.populations}
    return NetworkShape(pops, net.output, held, zero, sum(pops[n] for n in fed), in_syn, str(model_dir),
                        int(sum(int(m.sum()) for m in sources.values())), tuple(loihi1_problems(maps)))


def network_of(run_dir, summary: dict) -> NetworkShape:
    """The :class:`NetworkShape` of the imported model a test run names (``summary.json`` ``model``),
    checked against the run (inputs, output population); :class:`UserError` when it is not found,
    not readable or not the run's."""
    from neuromap.nir.model import is_network_model, load_network_model

    m = summary.get("model")
    if not isinstance(m, str):
        raise UserError(f"{run_dir}: summary.json names no model directory ('model')")
    p = Path(m)
    if not p.is_absolute() and not p.exists():
        p = Path(run_dir) / m
    if not is_network_model(p):
        raise UserError(f"{p}: not an imported model directory (no network.nir)")
    _, net = load_network_model(p)
    s = shape(net, str(p))
    out = summary.get("network", {}).get("output", s.output) if isinstance(summary.get("network"), dict) else s.output
    if (net.n_inputs, s.output, s.populations[s.output]) != (summary.get("n_inputs"), out, summary.get("n_neurons")):
        raise UserError(f"{p}: the network ({net.n_inputs} inputs, output {s.output!r} of {s.populations[s.output]} "
                        f"neurons) is not the run's ({summary.get('n_inputs')} inputs, output {out!r} of "
                        f"{summary.get('n_neurons')})")
    return s
