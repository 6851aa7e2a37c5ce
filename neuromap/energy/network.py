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
"""
from __future__ import annotations

import numpy as np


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
