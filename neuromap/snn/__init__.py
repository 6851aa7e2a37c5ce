"""The six-neuron SNN: :mod:`neuromap.snn.model` defines the neuron step and Algorithm 1,
:mod:`neuromap.snn.backend` what a backend is and which are registered; the backends are the numpy
reference (:mod:`~neuromap.snn.reference`), Brian2 (the independent restatement), Lava float and
Lava fixed point."""
from __future__ import annotations

from neuromap.snn.backend import BACKENDS, get_backend

__all__ = ["BACKENDS", "get_backend"]
