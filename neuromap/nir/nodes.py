r"""NIR neuron nodes -> :class:`neuromap.snn.graph.Population`, their parameters checked under the
node type's own key names, and the metadata neuromap reads from nodes and graphs.

Each node type's parameters (NIR's names, which every message uses; the Population's own name in
brackets where it differs):

- ``CubaLIF``: ``tau_syn``, ``tau_mem``, ``r``, ``v_leak``, ``v_threshold``, ``v_reset``, ``w_in``;
  ``CubaLI``: the same without ``v_threshold``/``v_reset``;
- ``LIF``: ``tau`` (``tau_mem``), ``r``, ``v_leak``, ``v_threshold``, ``v_reset``; ``LI``: ``tau``,
  ``r``, ``v_leak``;
- ``IF``: ``r``, ``v_threshold``, ``v_reset``.

Refused, naming the node and the key: a parameter missing, not finite or of a shape that does not
fit the node's neurons; a time constant that is not positive, differs between the node's neurons
(Lava's LIF has one decay per population), or is **not longer than the step** dt: neuromap
integrates forward Euler (``v += dt/tau (...)``), which is unstable for dt > tau and forgets the
last state at dt = tau, the rule its own model keeps (``dt`` must be smaller than ``tau`` and
``tau_ge``, :mod:`neuromap.config`); Loihi's 12-bit decays cannot hold more than one step's decay
either (Lava fixed point would clip ``dv`` to 4095). ``IF`` has no time constant and no limit: it
integrates impulses exactly at any dt (``v += r w`` per spike, ``dt r b`` per step for a constant
bias b). A spiking node's ``v_threshold`` must lie above its ``v_reset``. dt and tau are compared
to a relative 1e-6 (a value stored as float32).

Metadata: ``neuromap_refractory_s`` (one number of seconds, >= 0, a whole number of steps of dt to
a relative 1e-6, at most 2^31 - 1 steps: Lava fixed point's register) and ``neuromap_reset_current``
(true/false, CubaLIF only), see ``docs/nir.md``.
"""
from __future__ import annotations

import math

import numpy as np

from neuromap.config import MAX_REFRACTORY_STEPS, whole_steps
from neuromap.config import WHOLE_TOL as REL_TOL   # dt, tau, refractory as float32 values (the loader's rule)
from neuromap.errors import UserError
from neuromap.snn.graph import Population

REFRACTORY_KEY = "neuromap_refractory_s"
RESET_CURRENT_KEY = "neuromap_reset_current"   # the model's reset_conductance on a CubaLIF node

#: node type -> {NIR key: Population field}
KEYS = {"CubaLIF": {"tau_syn": "tau_syn", "tau_mem": "tau_mem", "r": "r", "v_leak": "v_leak",
                    "v_threshold": "v_threshold", "v_reset": "v_reset", "w_in": "w_in"},
        "CubaLI": {"tau_syn": "tau_syn", "tau_mem": "tau_mem", "r": "r", "v_leak": "v_leak", "w_in": "w_in"},
        "LIF": {"tau": "tau_mem", "r": "r", "v_leak": "v_leak", "v_threshold": "v_threshold", "v_reset": "v_reset"},
        "LI": {"tau": "tau_mem", "r": "r", "v_leak": "v_leak"},
        "IF": {"r": "r", "v_threshold": "v_threshold", "v_reset": "v_reset"}}
TAUS = ("tau", "tau_syn", "tau_mem")


def meta(node) -> dict:
    """A node's or graph's metadata with bytes, 0-d arrays and numpy scalars as Python values."""
    out = {}
    for k, v in (getattr(node, "metadata", None) or {}).items():
        if isinstance(v, bytes):
            v = v.decode("utf8", "replace")
        elif isinstance(v, np.ndarray) and v.shape == ():
            v = v.item()
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def seconds(v, what: str) -> float:
    """One number of seconds from metadata: nir reads back what the writer stored (a string, an
    array, a bool), where ``float`` raises or turns ``True`` into 1 s; a real number (or an array
    of exactly one) is a time."""
    if isinstance(v, np.ndarray) and v.size == 1 and v.dtype.kind in "iuf":
        v = v.reshape(-1)[0].item()
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        got = f"an array of shape {v.shape}" if isinstance(v, np.ndarray) else f"{type(v).__name__} {str(v)[:40]!r}"
        raise UserError(f"{what} must be one number of seconds, got {got}")
    return float(v)


def _param(node, key, n, shape, name, t):
    v = getattr(node, key, None)
    if v is None:
        if key == "w_in":
            return np.ones(n)
        raise UserError(f"node {name!r} ({t}): has no {key}")
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"node {name!r} ({t}): {key} is not numbers") from None
    try:
        a = np.broadcast_to(a, shape).reshape(-1).copy() if a.size != n else a.reshape(-1).copy()
    except ValueError:
        raise UserError(f"node {name!r}: {key} of shape {a.shape} does not fit the node's {n} neurons") from None
    if not np.isfinite(a).all():
        raise UserError(f"node {name!r} ({t}): {key} holds NaN or infinite values")
    return a


def _check_tau(a, key, name, t, dt, dt_src):
    def bad(msg):
        raise UserError(f"node {name!r} ({t}): {msg}")

    if np.any(a <= 0):
        bad(f"{key} must be positive, got {float(a.min()):g}")
    if np.ptp(a) > 1e-12 * np.max(a):
        bad(f"{key} differs between neurons ({float(a.min()):g} to {float(a.max()):g} s); Lava's LIF has one "
            "decay per population")
    if dt >= a[0] * (1 - REL_TOL):
        bad(f"{key} = {a[0]:g} s is not longer than the step dt = {dt:g} s ({dt_src}): neuromap integrates "
            f"forward Euler, unstable for dt >= {key} (its own model refuses dt >= tau alike), and Loihi's "
            f"decay cannot exceed one step; the graph needs dt < {key}")


def population(node, name, shape, dt, dt_src: str = "dt") -> Population:
    """The checked :class:`Population` of neuron node ``node`` (``shape``: its neurons) at step ``dt``
    (``dt_src``: where dt came from, for the messages)."""
    t = type(node).__name__
    n = int(np.prod(shape))
    vals = {}
    for key, fld in KEYS[t].items():
        a = _param(node, key, n, shape, name, t)
        if key in TAUS:
            _check_tau(a, key, name, t, dt, dt_src)
        vals[fld] = a
    if "v_threshold" in vals and np.any(vals["v_threshold"] <= vals["v_reset"]):
        raise UserError(f"node {name!r} ({t}): v_threshold must be above v_reset")
    p = Population(name, t, n, **vals)
    md = meta(node)
    if REFRACTORY_KEY in md:
        p.refractory_steps = refractory_steps(md[REFRACTORY_KEY], name, dt)
    if RESET_CURRENT_KEY in md:
        rc = md[RESET_CURRENT_KEY]
        if t != "CubaLIF" or not isinstance(rc, (bool, np.bool_)):
            raise UserError(f"node {name!r}: metadata {RESET_CURRENT_KEY} must be true or false, on a CubaLIF node")
        p.reset_current = bool(rc)
    return p


def refractory_steps(v, name, dt) -> int:
    """The steps of node ``name``'s metadata ``neuromap_refractory_s`` ``v`` at step ``dt``: a whole
    number of steps (to a relative 1e-6), or a UserError naming both numbers."""
    ref = seconds(v, f"node {name!r}: metadata {REFRACTORY_KEY}")
    if not ref >= 0 or not math.isfinite(ref):
        raise UserError(f"node {name!r}: metadata {REFRACTORY_KEY} must be >= 0 seconds")
    steps = ref / dt
    if steps > MAX_REFRACTORY_STEPS:   # Lava fixed counts them in an int32 register (numpy: int64)
        raise UserError(f"node {name!r}: metadata {REFRACTORY_KEY} {ref:g} s is more than "
                        f"{MAX_REFRACTORY_STEPS} steps of {dt:g} s")
    k = whole_steps(ref, dt)
    if k is None:
        raise UserError(f"node {name!r}: metadata {REFRACTORY_KEY} {ref:g} s is not a whole number of steps of "
                        f"dt = {dt:g} s ({steps:.6g} steps); neuromap holds v for whole steps: give a multiple "
                        f"of dt, e.g. {max(round(steps), 1) * dt:g} s")
    return k
