"""Cross-validation of every population of a network imported from NIR, not only its output.

:func:`layer_agreement` takes ``{backend: GraphRun}`` (:mod:`neuromap.snn.graph`) of the same
frames and says, per population, how many spikes each backend fired, whether they are identical to
the first backend's, and the share matched one-to-one within +-1 step
(:func:`neuromap.crossval.compare.match_within`), with the extra spikes, as fractions of the first
backend's spikes (the rule of a pair's output comparison, :func:`neuromap.crossval.compare.agreement`:
a silent first backend against one that fired is no agreement); ``v_unit`` is the network's unit of v
(``Network.meta``: "V" for a graph neuromap exported, None for a foreign one's own units). Every
population is judged against its backends' target (:func:`neuromap.crossval.verdict.judge`) and
shown in ``neuromap validate``'s lines and report, hidden ones as the output.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from neuromap.crossval.compare import agreement, match_within


def layer_agreement(layers: Mapping, net) -> dict:
    """Per population of ``net``: spikes per backend, identity to the first backend and +-1-step agreement."""
    names = list(layers)
    first = names[0] if names else "none"
    out = {"output": net.output, "reference": first, "v_unit": net.meta.get("v_unit", "V"), "populations": {}}
    for p in net.populations:
        ref = layers[first].spikes[p.name] if names else None
        out["populations"][p.name] = {
            "kind": p.kind, "n": p.n,
            "spikes": {b: int(g.spikes[p.name].sum()) for b, g in layers.items()},
            f"identical_to_{first}": {b: bool(np.array_equal(ref, g.spikes[p.name])) for b, g in layers.items()},
            f"within_1_step_of_{first}": {b: within_one_step(ref, g.spikes[p.name]) for b, g in layers.items()},
        }
    return out


def within_one_step(a: np.ndarray, b: np.ndarray) -> dict:
    """Spikes of ``b`` (T, n) matched one-to-one to ``a``'s within +-1 step, per neuron; recall and
    extra as fractions of a's spikes."""
    m = sum(match_within(np.flatnonzero(a[:, j]), np.flatnonzero(b[:, j]), 1) for j in range(a.shape[1]))
    return agreement(int(m), int(a.sum()), int(b.sum()))
