"""What a backend is: the :class:`Backend` protocol, the registry, and the checks every backend shares.

A backend runs the six-neuron SNN of :mod:`neuromap.snn.model` over input frames:

* ``run(frames, w, cfg, state=None, **options) -> SnnRun``: fixed weights ``w`` (n, N) over
  ``frames`` (T, N) bool (or (T, H, W)); a given ``state`` is advanced in place to the state
  after the last frame.
* ``train_pass(frames, labels, w, cfg, *, state=None, step0=0, **options) -> (SnnRun, state)``:
  one pass of Algorithm 1 with leg ``labels`` (T,) int (0 = none); ``w`` (float64) is updated in
  place; ``step0`` is the global step of frames[0] (it sets the decay of p and m).
* ``describe(cfg, w) -> dict``: what the backend runs (``backend``, ``arithmetic``, and for the
  Lava backends ``mapping``: the Loihi parameters, quantization and resources; float ``lava``,
  which runs without one, gives ``{"available": False, "reason": ...}`` for a model the
  fixed-point mapping cannot represent, and ``lava-fixed`` refuses such a model in ``run``).

``arithmetic`` is ``"float"`` for backends that reproduce the numpy reference to the spike and
``"fixed"`` for the Loihi fixed-point mapping, which reproduces its integer twin
(:mod:`neuromap.loihi`) bit for bit instead. ``options`` are backend specific (Brian2's ``target``,
the Lava backends' ``deadline_s``).

:func:`get_backend` returns a :class:`ModuleBackend`: it checks the shapes of frames, weights and
labels once, for every backend alike (one :class:`~neuromap.errors.UserError` message per bad
input), then calls the backend module's ``run``/``train_pass``/``describe``. To add a backend,
write a module with those three functions and add it to :data:`REGISTRY`; the conformance suite
(``tests/test_backend_conformance.py``) then runs it: a backend that does not pass it is not
registered.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from neuromap.errors import UserError


@dataclass
class SnnRun:
    """What one run produced: per step ``spikes`` (T, n) bool, membrane ``v`` (V) and
    conductance ``g`` (T, n); ``raw`` holds a fixed-point backend's integer state (lava-fixed:
    ``u``, ``v``, ``mapping``, and ``rule`` for a training pass), empty otherwise."""

    spikes: np.ndarray
    v: np.ndarray
    g: np.ndarray
    raw: dict = field(default_factory=dict)

    @property
    def spike_steps(self) -> list[np.ndarray]:
        """For each neuron (0-based), the steps at which it spiked."""
        return [np.flatnonzero(self.spikes[:, j]) for j in range(self.spikes.shape[1])]


class Backend(Protocol):
    """The interface every backend offers (see the module docstring)."""

    name: str
    arithmetic: str

    def run(self, frames, w, cfg, state=None, **options) -> SnnRun: ...

    def train_pass(self, frames, labels, w, cfg, *, state=None, step0: int = 0, **options): ...

    def describe(self, cfg, w) -> dict: ...


# ---- the checks every backend shares ---------------------------------------------------------
def as_frames(frames, cfg) -> np.ndarray:
    """Frames as a (T, N) bool array; (T, H, W) is flattened. Bad shape -> UserError."""
    s = np.asarray(frames)
    if s.ndim < 1 or len(s) == 0:
        return np.zeros((0, cfg.n_inputs), dtype=bool)
    s = s.reshape(len(s), -1)
    if s.shape[1] != cfg.n_inputs:
        raise UserError(f"frames have {s.shape[1]} pixels, the model expects {cfg.n_inputs}")
    return s.astype(bool, copy=False)


def as_weights(w, cfg, n_inputs: int | None = None) -> np.ndarray:
    """Weights as a float64 (n, N) array; bad shape or non-finite values -> UserError."""
    w = np.asarray(w, dtype=np.float64)
    N = cfg.n_inputs if n_inputs is None else n_inputs
    if w.shape != (cfg.n_neurons, N):
        raise UserError(f"weights have shape {w.shape}, the model expects ({cfg.n_neurons}, {N})")
    if not np.isfinite(w).all():
        raise UserError("weights contain NaN or infinite values")
    return w


def as_labels(labels, T: int) -> np.ndarray:
    """Leg labels as (T,) int64; a wrong length -> UserError."""
    lab = np.asarray(labels).reshape(-1)
    if lab.shape != (T,):
        raise UserError(f"labels have {lab.size} entries for {T} frames")
    return lab.astype(np.int64)


def as_trainable_weights(w, cfg) -> np.ndarray:
    """``w`` for a training pass: a float64 numpy array (updated in place) of the model's shape."""
    if not isinstance(w, np.ndarray) or w.dtype != np.float64:
        raise UserError("train_pass needs the weights as a float64 numpy array (updated in place)")
    as_weights(w, cfg)
    return w


# ---- the registry ----------------------------------------------------------------------------
@dataclass(frozen=True)
class BackendSpec:
    """A registered backend: its module and its arithmetic."""

    name: str
    module: str
    arithmetic: str          # "float": equals the numpy reference; "fixed": equals the integer twin


#: Every backend, in the order the commands list them (the first is the reference).
REGISTRY = {
    "numpy": BackendSpec("numpy", "neuromap.snn.reference", "float"),
    "brian2": BackendSpec("brian2", "neuromap.snn.brian2_backend", "float"),
    "lava": BackendSpec("lava", "neuromap.snn.lava_float", "float"),
    "lava-fixed": BackendSpec("lava-fixed", "neuromap.snn.lava_fixed", "fixed"),
}
BACKENDS = tuple(REGISTRY)


class ModuleBackend:
    """A :class:`Backend` made of a module's ``run``/``train_pass``/``describe``, with the shared
    input checks in front."""

    def __init__(self, spec: BackendSpec, module):
        self.name = spec.name
        self.arithmetic = spec.arithmetic
        self.module = module

    def run(self, frames, w, cfg, state=None, **options) -> SnnRun:
        s = as_frames(frames, cfg)
        return self.module.run(s, as_weights(w, cfg), cfg, state, **options)

    def train_pass(self, frames, labels, w, cfg, *, state=None, step0: int = 0, **options):
        s = as_frames(frames, cfg)
        as_trainable_weights(w, cfg)
        lab = as_labels(labels, len(s))
        return self.module.train_pass(s, lab, w, cfg, state=state, step0=int(step0), **options)

    def describe(self, cfg, w) -> dict:
        return self.module.describe(cfg, as_weights(w, cfg))

    def __repr__(self) -> str:
        return f"<backend {self.name} ({self.module.__name__})>"


def get_backend(name: str) -> Backend:
    """The backend registered as ``name``; unknown or not installed -> UserError."""
    if name not in REGISTRY:
        raise UserError(f"unknown backend {name!r} (choose from {', '.join(BACKENDS)})")
    spec = REGISTRY[name]
    if name.startswith("lava") and not lava_installed():
        raise UserError(lava_missing_message(name))
    try:
        module = importlib.import_module(spec.module)
    except ModuleNotFoundError as exc:
        if exc.name == spec.module:
            raise UserError(f"backend {name!r} is not built yet in this version of neuromap") from None
        raise UserError(f"backend {name!r} needs the package {exc.name!r}, which is not installed") from None
    return ModuleBackend(spec, module)


#: what installs lava-nc 0.10.0 where its metadata refuses (Python 3.11+): its own requirements
#: first, then lava-nc itself without its Python pin (neuromap._compat patches the one 3.11 fix)
LAVA_ON_NEW_PYTHON = ("pip install 'networkx<=2.8.7' 'asteval>=0.9.31,<0.10' 'scikit-learn>=1.5,<2' "
                      "&& pip install --no-deps --ignore-requires-python lava-nc==0.10.0")


def lava_installed() -> bool:
    """Whether lava-nc can be imported (checked before a Lava backend is used: Lava is imported
    lazily, so a missing Lava would otherwise surface as a traceback mid-run)."""
    import importlib.util

    try:
        return importlib.util.find_spec("lava") is not None and importlib.util.find_spec("lava.magma") is not None
    except (ImportError, ValueError):
        return False


def lava_missing_message(backend: str, version=None) -> str:
    """One line saying exactly how to get the Lava backends on this Python (``version``: a
    ``sys.version_info``-like tuple, default this interpreter's)."""
    import sys

    version = tuple(version or sys.version_info)
    v = f"{version[0]}.{version[1]}"
    if version[:2] >= (3, 11):
        return (f"backend {backend!r} needs lava-nc 0.10.0, which declares Python < 3.11 and so was not installed "
                f"with neuromap on Python {v}; install it with: {LAVA_ON_NEW_PYTHON} (neuromap patches its one "
                f"Python 3.11 incompatibility), or use Python 3.10; the numpy and brian2 backends work without it")
    return f"backend {backend!r} needs lava-nc 0.10.0, which is not installed; install it with: pip install lava-nc==0.10.0"
