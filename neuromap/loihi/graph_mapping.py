r"""Loihi fixed-point mapping of a generic :class:`~neuromap.snn.graph.Network` (one per population).

Each population runs as Lava's bit-accurate LIF (:class:`~neuromap.lava_net.procs.procs.RefractoryLIF`,
``fixed_pt``) on the normalised form of :func:`neuromap.snn.graph.lava_form` (threshold 1,
reset 0). With an integer scale :math:`s` (= the Lava threshold ``vth``):

- :math:`v_{int} = 64 s\, v_L`, :math:`u_{int} = 64 s\, u_L` (spike iff :math:`v_{int} > 64 s`:
  the threshold is exact);
- weights: mantissas :math:`m = \mathrm{round}(s W_L / 2^{e})` in 0..255 (one sign) or even
  -256..254 (mixed signs: Lava truncates the last bit), ``weight_exp`` :math:`e \ge 0` only when
  :math:`s = 1` still leaves a weight too large for 8 bits;
- decays: ``du`` = round(4096 dt/tau_syn) - 1 (Lava adds Loihi's ``ds_offset`` 1; 4095 = no
  synaptic memory for LIF/IF/LI), ``dv`` = round(4096 dt/tau) (0 for IF; at most 4095);
- bias: :math:`\mathrm{round}(64 s\, b_L)` as a 13-bit mantissa times :math:`2^{bias\_exp}`.

**Choosing s.** If the weights already lie on an 8-bit grid, i.e. some integer :math:`s` makes every
:math:`s W_L` an integer (to 1e-9 relative) with the largest at most 255 (254 for mixed signs), neuromap takes
the largest such s: the weights are then represented exactly (a network exported from neuromap's
own Loihi mapping comes back with its own integers). Otherwise :math:`s = \lfloor 255/\max|W_L|\rfloor`
(capped at 17 bits) and the weights are rounded. Either way the remaining differences to the float
model are Loihi's truncating decays (one integer unit per step) and, for rounded weights, the
rounding, reported per population (``exact_weights``, ``max_rel_weight_error``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from neuromap.errors import UserError
from neuromap.loihi.mapping import DECAY_UNITY, LOIHI1, REFRACTORY_SOURCE, SHIFT

VTH_MAX = 2 ** LOIHI1["threshold_bits"] - 1
WEIGHT_EXP_MAX = LOIHI1["weight_exp_max"]
STATE_MAX = 2 ** (LOIHI1["state_bits"] - 1) - 1
REFRACTORY_MAX = LOIHI1["refractory_max_steps"]


@dataclass
class PopMapping:
    name: str
    du: int
    dv: int
    vth: int                 # the Lava threshold register (the scale s; VTH_MAX for non-spiking)
    scale: int               # s: integer units of v_L are 64 s
    bias_mant: np.ndarray
    bias_exp: int
    v0: np.ndarray           # initial integer v
    weights: dict = field(default_factory=dict)     # projection key -> (mantissas int32, weight_exp)
    exact_weights: bool = True
    max_rel_weight_error: float = 0.0
    notes: list = field(default_factory=list)
    refractory_steps: int = 0    # the population's clamped steps after a spike (Loihi 1: at most 63)

    def to_dict(self) -> dict:
        return {"name": self.name, "du": self.du, "dv": self.dv, "vth": self.vth, "scale": self.scale,
                "bias_exp": self.bias_exp, "exact_weights": self.exact_weights,
                "max_rel_weight_error": self.max_rel_weight_error,
                "weight_exp": {k: e for k, (_, e) in self.weights.items()}, "notes": list(self.notes)}


def proj_key(pr) -> str:
    return f"{pr.src}->{pr.dst}"


def _grid_scale(ws: list, limit: int, step: int) -> int | None:
    """Largest s <= VTH_MAX with every s*w an integer multiple of ``step`` and |s*w| <= limit."""
    amax = max((float(np.max(np.abs(w))) for w in ws if w.size), default=0.0)
    if amax == 0:
        return None
    for k in range(limit, 0, -step):
        s = int(round(k / amax))
        if not 1 <= s <= VTH_MAX:
            continue
        ok = True
        for w in ws:
            x = s * w
            r = np.rint(x / step) * step
            if np.any(np.abs(x - r) > 1e-9 * np.maximum(1.0, np.abs(x))) or np.max(np.abs(r), initial=0) > limit:
                ok = False
                break
        if ok:
            return s
    return None


def map_population(p, form, projs: list) -> PopMapping:
    """``projs``: [(key, W_L)] normalised weights into ``p`` (rows already scaled)."""
    notes = []
    if p.cuba:
        du = int(round(DECAY_UNITY * form.du)) - 1
    else:
        du = DECAY_UNITY - 1
    dv = int(round(DECAY_UNITY * form.dv))
    if not 0 <= du < DECAY_UNITY:
        raise UserError(f"node {p.name!r}: dt/tau_syn = {form.du:g} gives a current decay outside Loihi's 12 bits")
    if dv > DECAY_UNITY - 1:
        notes.append(f"dv {dv} clipped to {DECAY_UNITY - 1} (tau = dt: Loihi keeps v/4096 of the last step)")
        dv = DECAY_UNITY - 1
    if dv < 0:
        raise UserError(f"node {p.name!r}: negative voltage decay")
    ws = [w for _, w in projs]
    mixed = any(np.any(w < 0) for w in ws) and any(np.any(w > 0) for w in ws)
    limit, step = (254, 2) if mixed else (255, 1)
    s = _grid_scale(ws, limit, step)
    exact = s is not None
    if s is None:
        amax = max((float(np.max(np.abs(w))) for w in ws if w.size), default=0.0)
        s = VTH_MAX if amax == 0 else max(1, min(VTH_MAX, int(math.floor(limit / amax))))
    weights, rel = {}, 0.0
    for key, w in projs:
        x = s * w
        e = 0
        big = float(np.max(np.abs(np.rint(x / step) * step), initial=0.0))
        if big > limit:
            e = int(math.ceil(math.log2(big / limit)))
            notes.append(f"{key}: weight_exp {e} (weights beyond 8 bits even at threshold 1)"
                         + (f"; beyond Loihi's largest, {WEIGHT_EXP_MAX}: lava-fixed cannot run it" if e > WEIGHT_EXP_MAX else ""))
        m = np.rint(x / (step * 2 ** e)) * step
        m = np.clip(m, -256 if mixed else 0 if np.all(w >= 0) else -255, limit).astype(np.int32)
        nz = w != 0
        if nz.any():
            rel = max(rel, float(np.max(np.abs(m[nz] * 2.0 ** e - x[nz]) / np.abs(x[nz]))))
        weights[key] = (m, e)
    b = np.rint(SHIFT_UNIT * s * form.bias).astype(np.int64)
    bexp = 0
    while np.max(np.abs(b >> bexp), initial=0) > 4095 and bexp < 7:
        bexp += 1
    if np.max(np.abs(b >> bexp), initial=0) > 4095:
        raise UserError(f"node {p.name!r}: bias too large for Loihi's 13-bit bias mantissa")
    if bexp and np.any((b >> bexp) << bexp != b):
        notes.append(f"bias rounded to 2^{bexp} units")
    v0 = np.rint(SHIFT_UNIT * s * form.v0).astype(np.int64)
    if np.max(np.abs(v0), initial=0) > STATE_MAX:
        raise UserError(f"node {p.name!r}: initial v does not fit Loihi's 24-bit state")
    if int(p.refractory_steps) > REFRACTORY_MAX:
        notes.append(f"refractory {int(p.refractory_steps)} steps; beyond Loihi 1's {REFRACTORY_MAX}: lava-fixed "
                     f"cannot run it")
    return PopMapping(name=p.name, du=du, dv=dv, vth=s if p.spiking else VTH_MAX, scale=s,
                      bias_mant=(b >> bexp).astype(np.int32), bias_exp=bexp, v0=v0, weights=weights,
                      exact_weights=exact and rel < 1e-8, max_rel_weight_error=rel, notes=notes,
                      refractory_steps=int(p.refractory_steps))


SHIFT_UNIT = 2 ** SHIFT  # 64: Loihi MSB-aligns a_in and vth by 6 bits


def loihi1_problems(maps: dict) -> list[str]:
    """Every reason Loihi 1 cannot hold the mapping ``maps`` (:func:`map_network`), one line each
    (empty: it holds all of it): a refractory period beyond ``REFRACTORY_MAX`` clamped steps, a
    weight exponent beyond ``WEIGHT_EXP_MAX`` (:func:`check_loihi_weights` says why each matters).
    The one definition of what ``lava-fixed`` refuses a mapped network by, and of what the energy's
    "fits" on a Loihi 1 chip refuses it by (:mod:`neuromap.energy.derived`)."""
    out = []
    for name, m in maps.items():
        if m.refractory_steps > REFRACTORY_MAX:
            out.append(f"node {name!r}: its refractory period is {m.refractory_steps} clamped steps after a "
                       f"spike, and Loihi 1 holds at most {REFRACTORY_MAX} ({REFRACTORY_SOURCE}), so lava-fixed "
                       f"cannot run this network (shorten its refractory period, or use another backend)")
        for key, (w, e) in m.weights.items():
            if e > WEIGHT_EXP_MAX:
                top = float(np.max(np.abs(w))) * 2.0 ** e / m.scale
                out.append(f"node {name!r}: the weights of {key} reach {top:.3g} times its threshold and "
                           f"need weight_exp {e}; Loihi's largest is "
                           f"{WEIGHT_EXP_MAX} (8-bit mantissas x 2^-8..2^7), so lava-fixed cannot run this "
                           f"network (scale its weights down or raise its thresholds)")
    return out


def check_loihi_weights(maps: dict) -> None:
    """UserError unless every weight exponent of the mapping ``maps`` (:func:`map_network`) is one
    Loihi has (at most ``WEIGHT_EXP_MAX``). Why: a larger one is only a number to Lava's CPU
    simulator; on the chip it does not exist, and the weights it would scale are so far above
    the threshold that the 24-bit current wraps (measured: an imported net at 10^5 x threshold,
    weight_exp 10, gave 155 spikes where the float model gives 331). Likewise every population's
    refractory period must fit Loihi 1's (at most ``LOIHI1["refractory_max_steps"]`` = 63 clamped
    steps, :data:`neuromap.loihi.mapping.REFRACTORY_SOURCE`; :func:`neuromap.loihi.mapping.check_loihi1`
    for the paper's network): Lava's simulator runs a longer clamp, the chip has none. The first of
    :func:`loihi1_problems` is the error."""
    if problems := loihi1_problems(maps):
        raise UserError(problems[0])


def map_network(net) -> dict:
    """{population name: PopMapping} for every population of ``net``."""
    from neuromap.snn.graph import lava_form

    out = {}
    for p in net.populations:
        form = lava_form(p, net.dt)
        projs = [(proj_key(pr), pr.weight * form.row_scale[:, None]) for pr in net.into(p.name)]
        out[p.name] = map_population(p, form, projs)
    return out


def describe(net) -> dict:
    """The mapping per population (JSON-able), for summaries and reports."""
    return {name: m.to_dict() for name, m in map_network(net).items()}
