r"""Baselines: the same pipeline on a microcontroller, the robot's single-board computer and a GPU
(``energy/baselines.toml``, every figure with its source or marked an estimate).

Per frame (of the run's dt, 40 ms by default) with E DVS events, P = W x H bitmap pixels, B blocks
of b x b, L lit I10 pixels, n neurons (the run's counters):

.. math::

    \text{cycles} = c_{ev} E + \tfrac{P}{32} + B\,b\,(c_{ld} + 1) + n L\,(c_{ld} + c_{mac}) + c_{nu} n,
    \qquad E_{mcu} = \text{cycles}\cdot e_{cycle}

(event-driven C code: set a bit per event, clear the bitmap in 32-bit words, test each block's b
row-slices, add one weight per lit input and neuron, update n neurons; for a network imported from
NIR, n L is its counted synaptic ops per frame, every projection's, and n all its neurons); the MCU
sleeps for the rest of the frame (sleep power not priced). The single-board computer and the GPU
module are powered for the whole frame: :math:`E = P_{board}\,\Delta t`, whatever the work (their
busy time is far below a frame; what it costs beyond idle is inside the power range).
"""
from __future__ import annotations

from dataclasses import dataclass

from neuromap.energy.counters import Counters
from neuromap.errors import UserError

BASELINES = ("mcu", "sbc", "gpu")


@dataclass(frozen=True)
class Baselines:
    raw: dict
    path: str

    def value(self, key: str, sub: str) -> tuple[float, float, float, str]:
        v = self.raw[key][sub]
        return float(v["typical"]), float(v.get("low", v["typical"])), float(v.get("high", v["typical"])), v["source"]


def load_baselines(path=None) -> Baselines:
    """Read and check ``energy/baselines.toml`` (or ``path``)."""
    import math

    from neuromap.data import data_file
    from neuromap.toml_io import load_toml

    p = data_file("energy", "baselines") if path is None else path
    d = load_toml(p)
    for key, sub in (("mcu", "energy_per_cycle"), ("sbc", "power"), ("gpu", "power")):
        v = d.get(key, {}).get(sub)
        if not isinstance(v, dict) or "source" not in v or "typical" not in v:
            raise UserError(f"{p}: {key}.{sub}: needs typical and source")
        nums = [v.get(k, v["typical"]) for k in ("low", "typical", "high")]
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0 for x in nums):
            raise UserError(f"{p}: {key}.{sub}: low/typical/high must be finite non-negative numbers")
        if not nums[0] <= nums[1] <= nums[2]:
            raise UserError(f"{p}: {key}.{sub}: needs low <= typical <= high")
    return Baselines(d, str(p))


def mcu_cycles(c: Counters, b: Baselines) -> dict:
    """Cycles per frame of the MCU model, by stage (module docstring)."""
    m = b.raw["mcu"]
    T = max(c.n_frames, 1)
    ev = c.total("events") / T
    L = c.total("input_spikes") / T
    P = c.n_blocks * c.block_inputs
    side = int(round(c.block_inputs ** 0.5))
    ld, mac = m["cycles_per_load"], m["cycles_per_mac"]
    return {"ingestion": m["cycles_per_event"] * ev + P / 32.0,
            "andpool": c.n_blocks * side * (ld + 1),
            "snn": (c.total("synaptic_ops") / T if c.imported else c.n_neurons * L) * (ld + mac)
                   + m["cycles_per_neuron_update"] * c.n_neurons,
            "io": 0.0}


def baseline_table(c: Counters, b: Baselines | None = None):
    """Energy per frame and per leg movement (typical, low, high) of each baseline (a DataFrame)."""
    import pandas as pd

    b = b or load_baselines()
    T = max(c.n_frames, 1)
    fpm = c.n_frames / c.movements if c.movements else None
    cyc = mcu_cycles(c, b)
    e, el, eh, src = b.value("mcu", "energy_per_cycle")
    tot = sum(cyc.values())
    rows = [{"baseline": "mcu", "title": b.raw["mcu"]["title"], "cycles_per_frame": tot,
             "busy_s_per_frame": tot / float(b.raw["mcu"]["clock_hz"]),
             "energy_per_frame_j": tot * e, "energy_per_frame_low_j": tot * el, "energy_per_frame_high_j": tot * eh,
             **{f"{k}_j_per_frame": v * e for k, v in cyc.items()},
             "source": f"{src}; {b.raw['mcu']['cycles_source']}; {b.raw['mcu']['ops_source']}"}]
    for key in ("sbc", "gpu"):
        p, pl, ph, s = b.value(key, "power")
        rows.append({"baseline": key, "title": b.raw[key]["title"], "cycles_per_frame": None, "busy_s_per_frame": c.dt,
                     "energy_per_frame_j": p * c.dt, "energy_per_frame_low_j": pl * c.dt,
                     "energy_per_frame_high_j": ph * c.dt, "source": s})
    df = pd.DataFrame(rows)
    for k in ("", "_low", "_high"):
        df[f"energy_per_movement{k}_j"] = df[f"energy_per_frame{k}_j"] * fpm if fpm else None
    df["frames"] = T
    return df
