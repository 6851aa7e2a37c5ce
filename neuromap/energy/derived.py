r"""The counts a profile may price beyond the counters: derived with the profile's mapping and logic
parameters (the equations are :mod:`neuromap.energy.account`'s docstring), where this run's network
sits on the chip (:func:`network_mapping`), and which counter an ``io`` component is priced on
(:func:`priced_counter`).

Cores, from the run's sizes (N inputs, B Andpool blocks of b*b pixels, n neurons of which the inputs
feed n_in) and the profile's per-core capacities (``axons_per_core`` A, ``neurons_per_core`` K;
absent: unlimited):

* the inputs are split over :math:`P = \lceil N / A \rceil` cores; P = 1: the n neurons take
  :math:`\lceil n / K \rceil` cores and each input spike reaches the :math:`\lceil n_{in} / K \rceil` of
  them that hold the neurons it feeds; P > 1 (TrueNorth's 256 axons): P groups of
  :math:`\lceil n_{in} / K \rceil` partial-sum cores, each input spike reaching the group that holds
  its axon, plus :math:`\lceil n / K \rceil` cores for the neurons proper, which merge the partial
  sums (``merge_events``);
* with ``andpool_on_chip`` (the Andpool as one neuron per block), a core holds
  :math:`\min(\lfloor A / b^2 \rfloor, K)` blocks, so the blocks take
  :math:`\lceil B / \min(\lfloor A / b^2 \rfloor, K) \rceil` cores (a block wider than a core's axons:
  :math:`\lceil b^2 / A \rceil` cores each).

A profile without capacities keeps its documented ``cores`` / ``snn_cores`` (those of the default
network), and :class:`ChipMapping` says that they are not derived. Tile hops per input spike are the
profile's placement assumption (``hops_ew``, ``hops_ns``, or ``--hops-ew`` / ``--hops-ns``).

Fitting the chip is more than its cores: a profile whose capacities are Loihi 1's
(:func:`loihi1_chip`) maps onto a Loihi 1 chip, which cannot hold a model ``lava-fixed`` refuses
(its refractory clamp beyond the chip's, a decay beyond 12 bits: the run's model's
``meta['loihi1_cannot_hold']``, :func:`neuromap.energy.activity.loihi1_problems`, one definition
with the refusal); such a run does not fit however few cores it takes, and the mapping says which
limit fails (:meth:`ChipMapping.fit_text`).

A network imported from NIR (:func:`imported_limits`) is held to its own limits, not the default
network's: on a Loihi 1 chip what ``lava-fixed`` refuses it by (a refractory period beyond 63
steps, a weight exponent beyond 7: ``NetworkShape.loihi1_cannot_hold``, the one definition of
:func:`neuromap.loihi.graph_mapping.loihi1_problems`) and its synapses beyond the whole chip's
synaptic memory (at least ``weight_mantissa_bits`` bits per synapse held, a lower bound of
NengoLoihi's count) make it not fit. Where the cores above are not enough to tell, the verdict is
unknown (``fits`` None, :attr:`ChipMapping.unknown` says why), never "fits": the network's
structure is unknown (its model directory not found); the profile's core count is the default
network's; the synapses need more cores' synaptic memory than the cores derived; or the axons of
its own populations (hidden and recurrent spikes) with the input's exceed a core's, which the
derivation, placing only the input's axons, does not split. A derived count already beyond the
chip is a lower bound: it does not fit either way."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuromap.energy.counters import Counters
from neuromap.energy.profile import Component, Profile
from neuromap.errors import UserError


@dataclass(frozen=True)
class ChipMapping:
    """Where one run's network sits on the chip (:func:`network_mapping`)."""

    cores: int              # all cores the network takes
    snn_cores: int          # cores holding the neurons the inputs feed (P > 1: the partial-sum cores)
    input_fanout: int       # cores each input spike reaches: one message each
    input_parts: int        # P: cores the inputs are split over
    merge_cores: int        # P > 1: cores of the neurons that merge the partial sums
    andpool_cores: int      # the Andpool's block neurons (andpool_on_chip)
    hops_ew: int
    hops_ns: int
    cores_per_chip: int | None
    derived: bool           # from the run's sizes and the profile's capacities (False: the profile's count)
    how: str                # the derivation, in words
    cannot_hold: tuple = () # what of the run's model the chip cannot hold, one phrase each (module docstring)
    unknown: tuple = ()     # why the cores do not tell whether it fits, one phrase each (module docstring)

    @property
    def fits(self) -> bool | None:
        """The network on one chip: its cores within the chip's and nothing the chip cannot hold
        (None: the chip's size is unknown, or :attr:`unknown` says why the cores cannot tell, and
        no limit is known to fail)."""
        if self.cannot_hold:
            return False
        over = self.cores_per_chip is not None and self.derived and self.cores > self.cores_per_chip
        if self.unknown:
            return False if over else None
        return None if self.cores_per_chip is None else self.cores <= self.cores_per_chip

    def fit_text(self) -> str:
        """Whether it fits, in words, with the limit that fails (or why that is unknown)."""
        per = "chip size unknown" if self.cores_per_chip is None else f"{self.cores_per_chip} per chip"
        if self.cannot_hold:
            cores = ("" if self.cores_per_chip is None or self.cores > self.cores_per_chip
                     else f"; its {self.cores} core(s) alone would fit, {per}")
            return f"does NOT fit: {'; '.join(self.cannot_hold)}{cores}"
        if self.unknown and self.fits is None:
            return f"unknown whether it fits ({per}): {'; '.join(self.unknown)}"
        return {None: "chip size unknown", True: f"fits ({per})", False: f"does NOT fit ({per})"}[self.fits]

    def to_dict(self) -> dict:
        return {"cores": self.cores, "snn_cores": self.snn_cores, "input_fanout": self.input_fanout,
                "input_parts": self.input_parts, "merge_cores": self.merge_cores, "andpool_cores": self.andpool_cores,
                "hops_ew": self.hops_ew, "hops_ns": self.hops_ns, "cores_per_chip": self.cores_per_chip,
                "fits": self.fits, "cannot_hold": list(self.cannot_hold), "fit_unknown": list(self.unknown),
                "fit": self.fit_text(),
                "derived": self.derived, "derivation": self.how}


def loihi1_chip(profile: Profile) -> bool:
    """Whether ``profile`` maps onto a Loihi 1 chip: its per-core and per-chip capacities are Loihi 1's
    (:data:`neuromap.loihi.mapping.LOIHI1`, which the shipped loihi1 profiles cite), so Loihi 1's
    limits on the model apply too."""
    from neuromap.loihi.mapping import LOIHI1

    m = profile.mapping
    return (m.axons_per_core, m.neurons_per_core, m.cores_per_chip) == (
        LOIHI1["fan_in_axons_per_core"], LOIHI1["compartments_per_core"], LOIHI1["cores_per_chip"])


def _cannot_hold(c: Counters, profile: Profile) -> tuple:
    """What of ``c``'s model ``profile``'s chip cannot hold (module docstring; () when unknown)."""
    if not loihi1_chip(profile):
        return ()
    return tuple(f"Loihi 1 cannot hold this run's model ({p})" for p in c.meta.get("loihi1_cannot_hold", ()))


def imported_limits(c: Counters, profile: Profile, parts: int, cores: int | None) -> tuple[tuple, tuple]:
    """(what ``profile``'s chip cannot hold of ``c``'s imported network, why the ``cores`` derived
    (None: the profile's count, not derived) cannot tell whether it fits), one phrase each
    (module docstring); ((), ()) for the default network. ``parts``: P, the cores the inputs are split over."""
    if not c.imported:
        return (), ()
    from neuromap.loihi.mapping import LOIHI1

    net, m = c.network, profile.mapping
    if net is None:
        return (), (f"the imported network's structure is unknown, so its limits on the chip cannot be checked "
                    f"({c.meta.get('network', 'no network model')})",)
    holds, unknown = [], []
    if cores is None:
        unknown.append(f"the profile gives no per-core capacity, and its {m.cores} core(s) are the default "
                       f"network's, not this imported network's")
    if loihi1_chip(profile):
        holds += [f"Loihi 1 cannot hold this run's network ({p})" for p in net.loihi1_cannot_hold]
        bits, per = net.synapses * LOIHI1["weight_mantissa_bits"], LOIHI1["synaptic_memory_bits_per_core"]
        need = math.ceil(bits / per)
        what = (f"its {net.synapses} synapses held need at least {bits} bits of synaptic memory "
                f"({LOIHI1['weight_mantissa_bits']}-bit weights), at least {need} core(s) of {per} bits")
        if need > m.cores_per_chip:
            holds.append(f"{what}, more than the chip's {m.cores_per_chip}")
        elif cores is not None and need > cores:
            unknown.append(f"{what}, more than the {cores} its neurons and axons take: neuromap does not place "
                           f"the synapses")
    A = m.axons_per_core
    axons = net.population_axons + (c.n_inputs if parts == 1 else 0)
    if cores is not None and A is not None and net.population_axons and axons > A:
        unknown.append(f"{net.population_axons} neurons of its own populations send spikes to populations: with "
                       + (f"the {c.n_inputs} inputs " if parts == 1 else "")
                       + f"a core would take {axons} input axons, more than a core's {A}, and the derivation "
                         f"places only the input's axons")
    return tuple(holds), tuple(unknown)


def _cores(items: int, per_core) -> int:
    """Cores ``items`` take at ``per_core`` each (None or inf: unlimited, one core)."""
    return 1 if per_core is None or per_core == math.inf else max(1, math.ceil(items / per_core))


def network_mapping(c: Counters, profile: Profile) -> ChipMapping:
    """The cores this run's network takes on ``profile``'s chip (module docstring)."""
    m = profile.mapping
    hops = (m.hops_ew, m.hops_ns, m.cores_per_chip)
    limits = _cannot_hold(c, profile)
    if m.axons_per_core is None and m.neurons_per_core is None:
        holds, unknown = imported_limits(c, profile, 1, None)
        return ChipMapping(m.cores, m.snn_cores, m.snn_cores, 1, 0, 0, *hops, False,
                           f"the profile's count for the default network, not derived from this run's sizes (the "
                           f"profile gives no per-core capacity): {m.cores_source or 'not stated'}", limits + holds,
                           unknown)
    A, K = m.axons_per_core, m.neurons_per_core
    cap = " and ".join(f"{x} {w}" for x, w in ((A, "input axons"), (K, "neurons")) if x is not None) + " per core"
    n, N = c.n_neurons, c.n_inputs
    fed = n if c.network is None else c.network.input_neurons
    per, P, own = _cores(fed, K), _cores(N, A), _cores(n, K)
    if P == 1:
        snn, merge = own, 0
        how = f"the SNN: {N} inputs on one core's axons, {n} neurons on {own} core(s)"
    else:
        snn, merge = P * per, own
        how = (f"the SNN: {N} inputs split over ceil({N} / {A}) = {P} partial-sum groups of {per} core(s) ({fed} "
               f"partial neurons each), each input spike reaching the one holding its axon, + {own} merge core(s) "
               f"for the {n} neurons")
    ap = 0
    if m.andpool_on_chip:
        b2, B = c.block_inputs, c.n_blocks
        per_core = min(math.inf if A is None else A // b2, math.inf if K is None else K)
        if per_core >= 1:
            ap = _cores(B, per_core)
            how = (f"the Andpool: {B} blocks of {b2} pixels, one neuron each; a core holds {per_core:g} blocks ("
                   + " and ".join(x for x in (A and f"{A} // {b2} axons", K and f"at most {K} neurons") if x)
                   + f"): ceil({B} / {per_core:g}) = {ap} cores; " + how)
        else:
            ap = B * _cores(b2, A)
            how = (f"the Andpool: {B} blocks of {b2} pixels, wider than a core's {A} axons: {_cores(b2, A)} cores "
                   f"each (split blocks: an approximation), {ap} cores; " + how)
    total = ap + snn + merge
    how = (f"derived from this run's sizes with {cap}: {how}; {total} in all "
           f"(the profile's {m.cores} is the default network's: {m.cores_source or 'not stated'})")
    holds, unknown = imported_limits(c, profile, P, total)
    return ChipMapping(total, snn, per, P, merge, ap, *hops, True, how, limits + holds, unknown)


def derived_counts(c: Counters, profile: Profile, power: str = "always-on") -> dict:
    """Per-frame (typical, low, high) arrays of every counter a profile may price."""
    out = {}
    for k, arr in c.per_frame.items():
        a = arr.astype(np.float64)
        out[k] = (a, a, a)
    m = profile.mapping
    cm = network_mapping(c, profile)
    msgs = cm.input_fanout * c.per_frame["input_spikes"].astype(np.float64)
    out["input_messages"] = (msgs, msgs, msgs)
    out["input_hops_ew"] = (cm.hops_ew * msgs,) * 3
    out["input_hops_ns"] = (cm.hops_ns * msgs,) * 3
    if profile.andpool_logic is not None:
        lg = profile.andpool_logic
        i0 = c.per_frame["i0_lit"].astype(np.float64)
        i10 = c.per_frame["input_spikes"].astype(np.float64)
        k = c.andpool_k
        out["andpool_gate_toggles"] = tuple(lg.gate_toggles(i0, i10, c.block_inputs, w, k, c.n_blocks)
                                            for w in ("typical", "low", "high"))
        tr = c.n_blocks * lg.gates(c.block_inputs, k) * lg.transistors_per_gate
        if power == "gated":   # the block is powered for its own busy time, whichever chip runs the SNN
            if lg.step_time is None:
                raise UserError(f"{profile.path}: the power-gated scenario needs the Andpool logic's own busy time "
                                f"([timing] step_time of profile {lg.profile})")
            ts = tuple(np.full(c.n_frames, tr * lg.step_time.pick(w)) for w in ("typical", "low", "high"))
        else:
            ts = (np.full(c.n_frames, tr * c.dt),) * 3
        out["andpool_transistor_seconds"] = ts
    pixels = float(c.n_blocks * c.block_inputs)
    out["bitmap_bits"] = (np.full(c.n_frames, pixels),) * 3
    out["bitmap_bit_seconds"] = (np.full(c.n_frames, pixels * c.dt),) * 3   # it holds the frame being accumulated
    ticks = 1.0 if m.timestep_s is None else c.dt / m.timestep_s
    out["neuron_ticks"] = (np.full(c.n_frames, c.n_neurons * ticks),) * 3
    parts = cm.input_parts
    if parts > 1:
        i10 = c.per_frame["input_spikes"].astype(np.float64)
        # the neurons the inputs reach (all n when an imported network's structure is unknown: an upper bound)
        fed = c.n_neurons if c.network is None else c.network.input_neurons
        out["merge_events"] = (fed * np.minimum(i10, parts),) * 3
    else:
        out["merge_events"] = (np.zeros(c.n_frames),) * 3
    rs = c.per_frame.get("robot_spikes", c.per_frame["output_spikes"]).astype(np.float64)
    out["robot_spikes"] = (rs, rs, rs)
    return out


def priced_counter(c: Counters, comp: Component) -> str:
    """The counter ``comp`` is priced on: its own, but ``robot_spikes`` for an ``io`` component naming
    ``output_spikes`` in a run whose network has neurons outside its output population: the spikes that
    leave the chip for the robot (:mod:`neuromap.energy.account`, "Spikes")."""
    off_chip = comp.group == "io" and comp.counter == "output_spikes" and "robot_spikes" in c.per_frame
    return "robot_spikes" if off_chip else comp.counter
