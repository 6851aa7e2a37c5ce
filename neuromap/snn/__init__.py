"""The six-neuron SNN. :mod:`neuromap.snn.reference` is the numpy definition every backend
(Brian2, Lava float, Lava fixed) is checked against; :func:`get_backend` returns a runner."""
from __future__ import annotations

from neuromap.errors import UserError

BACKENDS = ("numpy", "brian2", "lava", "lava-fixed")


def get_backend(name: str):
    """Return the module implementing backend ``name``; it provides ``run(frames, w, cfg)`` and
    ``train(...)`` with the signatures of :mod:`neuromap.snn.reference`."""
    import importlib

    modules = {"numpy": "neuromap.snn.reference", "brian2": "neuromap.snn.brian2_backend",
               "lava": "neuromap.snn.lava_float", "lava-fixed": "neuromap.snn.lava_fixed"}
    if name not in modules:
        raise UserError(f"unknown backend {name!r} (choose from {', '.join(BACKENDS)})")
    try:
        return importlib.import_module(modules[name])
    except ModuleNotFoundError as exc:
        if exc.name == modules[name]:
            raise UserError(f"backend {name!r} is not built yet in this version of neuromap") from None
        raise UserError(f"backend {name!r} needs the package {exc.name!r}, which is not installed") from None
