r"""The counts a profile may price beyond the counters: derived with the profile's mapping and logic
parameters (the equations are :mod:`neuromap.energy.account`'s docstring), and which counter an
``io`` component is priced on (:func:`priced_counter`)."""
from __future__ import annotations

import numpy as np

from neuromap.energy.counters import Counters
from neuromap.energy.profile import Component, Profile
from neuromap.errors import UserError


def derived_counts(c: Counters, profile: Profile, power: str = "always-on") -> dict:
    """Per-frame (typical, low, high) arrays of every counter a profile may price."""
    out = {}
    for k, arr in c.per_frame.items():
        a = arr.astype(np.float64)
        out[k] = (a, a, a)
    m = profile.mapping
    msgs = m.snn_cores * c.per_frame["input_spikes"].astype(np.float64)
    out["input_messages"] = (msgs, msgs, msgs)
    out["input_hops_ew"] = (m.hops_ew * msgs,) * 3
    out["input_hops_ns"] = (m.hops_ns * msgs,) * 3
    if profile.andpool_logic is not None:
        lg = profile.andpool_logic
        i0 = c.per_frame["i0_lit"].astype(np.float64)
        i10 = c.per_frame["input_spikes"].astype(np.float64)
        k = c.andpool_k
        out["andpool_gate_toggles"] = tuple(lg.gate_toggles(i0, i10, c.block_inputs, w, k, c.n_blocks)
                                            for w in ("typical", "low", "high"))
        tr = c.n_blocks * lg.gates(c.block_inputs, k) * lg.transistors_per_gate
        if power == "gated":
            st = profile.timing.step_time if profile.timing is not None else None
            if st is None:
                raise UserError(f"{profile.path}: the power-gated scenario needs [timing] step_time")
            ts = tuple(np.full(c.n_frames, tr * st.pick(w)) for w in ("typical", "low", "high"))
        else:
            ts = (np.full(c.n_frames, tr * c.dt),) * 3
        out["andpool_transistor_seconds"] = ts
    pixels = float(c.n_blocks * c.block_inputs)
    out["bitmap_bits"] = (np.full(c.n_frames, pixels),) * 3
    out["bitmap_bit_seconds"] = (np.full(c.n_frames, pixels * c.dt),) * 3   # it holds the frame being accumulated
    ticks = 1.0 if m.timestep_s is None else c.dt / m.timestep_s
    out["neuron_ticks"] = (np.full(c.n_frames, c.n_neurons * ticks),) * 3
    if m.axons_per_core is not None:
        parts = -(-c.n_inputs // m.axons_per_core)
        i10 = c.per_frame["input_spikes"].astype(np.float64)
        # the neurons the inputs reach (all n when an imported network's structure is unknown: an upper bound)
        fed = c.n_neurons if c.network is None else c.network.input_neurons
        me = fed * np.minimum(i10, parts) if parts > 1 else np.zeros(c.n_frames)
        out["merge_events"] = (me,) * 3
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
