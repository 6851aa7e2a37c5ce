r"""NeuroBench metrics of a run, and latency / energy-delay product from the profiles' timing.

Definitions follow NeuroBench (Yik et al., "NeuroBench: A Framework for Benchmarking Neuromorphic
Computing Algorithms and Systems", arXiv:2304.04640, 2023; published as "The neurobench framework
for benchmarking neuromorphic computing algorithms and systems", Nature Communications 16, 2025),
its algorithm-track complexity metrics, with one inference = one frame of the run's dt (one SNN
step; 40 ms in the paper) and also per leg movement:

* **footprint** (bytes): parameters and state buffers as deployed: the synapses held (n x N weights
  for the paper's network; for an imported one, every entry of its dense projections and the non-zero
  weights of its sparse ones, :class:`neuromap.energy.network.NetworkShape`, without sparse index
  storage) at 8-bit mantissas on Loihi, float32 / float64 in software, + all n neurons' state (u, v;
  24-bit on Loihi);
* **connection sparsity**: zero weights / all weights held: of the quantized weights when the run's
  model is found and Loihi 1 holds it, of its float weights (``weights.npz``) when the model is found
  but its Loihi mapping cannot be built (the effective synaptic ops below count the same non-zero
  weights, :mod:`neuromap.energy.counters`), from the counted synaptic ops only when no model is found;
* **activation sparsity** (NeuroBench's ``ActivationSparsity``): the fraction of zero activations,
  1 - (non-zero activations / all activations), where the activations are the outputs of every
  neuron of the network (all n, hidden populations included; non-spiking readouts count as silent)
  at every step: 1 - spikes / (n T). A neuron spikes at most once per step, so it lies in [0, 1]. The
  input layer's (I10) is given beside it;
* **synaptic operations**: *dense* = every synapse held, every step (n N T for the paper's network),
  *effective* = accumulates for a non-zero input and a non-zero weight (``synaptic_ops_nonzero``;
  spiking inputs: accumulates, not multiply-accumulates);
* **neuron updates** per inference: n per step, every population (n x the chip's ticks per frame on
  a chip with its own timestep);
* **latency per frame** (s): the profile's ``[timing] step_time``, and **EDP** = energy per frame x
  latency per frame (J s).
"""
from __future__ import annotations

import numpy as np

from neuromap.energy.counters import Counters


def neurobench_metrics(c: Counters) -> dict:
    """The profile-independent NeuroBench metrics of ``c`` (module docstring)."""
    n, N, T = c.n_neurons, c.n_inputs, c.n_frames
    fx, net = c.meta.get("fixed_point"), c.network
    syn = n * N if not c.imported else net.synapses if net is not None else None
    if fx is not None:
        zero_w = float((fx.mantissas == 0).sum()) / fx.mantissas.size
        wsrc = f"quantized weights of {fx.model_dir}"
    elif net is not None:
        zero_w = net.synapses_zero / net.synapses if net.synapses else float("nan")
        wsrc = f"Loihi weight mantissas of the synapses held by the network model {net.model_dir}"
    elif c.meta.get("float_weights") is not None:
        w = np.asarray(c.meta["float_weights"])
        zero_w = float((w == 0).sum()) / w.size if w.size else float("nan")
        wsrc = (f"float weights of {c.meta.get('model_dir', 'the run model')} (weights.npz): the model's Loihi "
                "mapping could not be built, so there are no quantized weights")
    else:
        nz = c.total("synaptic_ops_nonzero")
        zero_w = 1.0 - nz / c.total("synaptic_ops") if c.total("synaptic_ops") else float("nan")
        wsrc = "weights unknown: from the counted synaptic ops"
    S = c.total("output_spikes")
    M = c.movements
    out = {
        "inference": f"one {c.dt * 1e3:g} ms frame (one SNN step)",
        "footprint_bytes_loihi": syn * 1 + n * 2 * 3 if syn is not None else None,
        "footprint_bytes_float32": syn * 4 + n * 2 * 4 if syn is not None else None,
        "connection_sparsity": zero_w,
        "connection_sparsity_source": wsrc,
        "activation_sparsity": 1.0 - S / (n * T) if T else float("nan"),
        "input_activation_sparsity": 1.0 - c.total("input_spikes") / (N * T) if T else float("nan"),
        "dense_synaptic_ops_per_frame": float(syn) if syn is not None else None,
        "effective_synaptic_ops_per_frame": c.total("synaptic_ops_nonzero") / T if T else float("nan"),
        "neuron_updates_per_frame": float(n),
        "frames_per_movement": T / M if M else None,
        "effective_synaptic_ops_per_movement": c.total("synaptic_ops_nonzero") / M if M else None,
        "dense_synaptic_ops_per_movement": syn * T / M if M and syn is not None else None,
        "neuron_updates_per_movement": n * T / M if M else None,
    }
    if c.imported:   # an imported network: where its structure came from
        out["synapses_source"] = c.meta["network"]
    return out


def timing_metrics(e) -> dict:
    """Latency per frame and energy-delay product of an :class:`~neuromap.energy.account.Energy`."""
    p = e.profile
    c = e.counters
    ticks = 1.0 if p.mapping.timestep_s is None else c.dt / p.mapping.timestep_s
    d = {"profile": p.name, "neuron_updates_per_frame_on_chip": c.n_neurons * ticks}
    if p.timing is None:
        d.update(latency_s=None, latency_low_s=None, latency_high_s=None, edp_js=None, edp_low_js=None,
                 edp_high_js=None, timing_source="profile gives no [timing]")
        return d
    t = p.timing.step_time
    T = max(c.n_frames, 1)
    ef = np.array(e.total) / T
    d.update(latency_s=t.typical, latency_low_s=t.low, latency_high_s=t.high,
             energy_per_frame_j=ef[0], edp_js=ef[0] * t.typical, edp_low_js=ef[1] * t.low,
             edp_high_js=ef[2] * t.high, timing_source=t.source)
    return d


def metrics_table(c: Counters, profiles, *, include_static: bool = False, power: str = "always-on"):
    """One row per profile: the NeuroBench metrics of the run beside each profile's energy per frame,
    latency per frame and EDP (a DataFrame)."""
    import pandas as pd

    from neuromap.energy.account import account

    nb = neurobench_metrics(c)
    rows = []
    for p in profiles:
        e = account(c, p, include_static=include_static, power=power)
        r = {**timing_metrics(e)}
        r["energy_per_frame_j"] = e.total[0] / max(c.n_frames, 1)
        r["energy_per_effective_synop_j"] = (e.snn[0] / c.total("synaptic_ops_nonzero")
                                             if c.total("synaptic_ops_nonzero") else None)
        r.update({k: v for k, v in nb.items() if k not in ("inference", "connection_sparsity_source")})
        rows.append(r)
    return pd.DataFrame(rows)
