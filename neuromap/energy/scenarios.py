r"""Activity scenarios: the same hardware prices applied to the run's activity or to the paper's.

* ``this-run`` -- the run's counters as measured (:func:`neuromap.energy.counters.collect`).
* ``paper-activity`` -- the paper's arithmetic (Sec. IV): per leg movement 1-3 input spikes
  (typical 2; the low / high energies take 1 / 3) in the movement's first frame, one output spike, and **one** Andpool
  application (``andpool_applications``; this run applies it on every frame); neurons update
  only in the frames with input, every other neuron-step is inactive. Everything the paper does
  not count is kept from the run (frames, DVS events, lit I0 pixels, the bitmap and the leakage
  of powered hardware), so the scenarios differ only in what the paper's arithmetic changes.

Sensitivity (:func:`sensitivity_grid`): energy per movement over spikes per movement and lit I0
pixels per frame (both scaled from the run's), for the activity part of the bands.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from neuromap.energy.counters import Counters
from neuromap.errors import UserError

SCENARIOS = ("this-run", "paper-activity")
#: The paper's input spikes per leg movement (Sec. IV: 'The input fires 1~3 spikes'), low / typical / high.
PAPER_SPIKES_PER_MOVEMENT = (1, 2, 3)


def check_scenario(name: str) -> str:
    if name not in SCENARIOS:
        raise UserError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    return name


def _slots(T: int, k: int) -> np.ndarray:
    """k frames spread evenly over T (the first of each of k equal slots)."""
    return (np.arange(k) * T) // max(k, 1)


def with_activity(c: Counters, input_spikes: np.ndarray, output_spikes: np.ndarray,
                  andpool_applications: np.ndarray | None = None, i0_scale: float = 1.0,
                  robot_spikes: np.ndarray | None = None) -> Counters:
    """``c`` with other per-frame input spikes, output spikes (and Andpool applications, lit-pixel scale;
    in a network with hidden populations, other spikes to the robot: None keeps the run's);
    the SNN's derived counters follow (synaptic ops: each input spike reaches its fan-out, the n
    neurons of the paper's network, the synapses held from the input of an imported one when its
    structure is known; active updates in frames with input or a spike)."""
    n = c.n_neurons
    L = np.asarray(input_spikes, dtype=np.int64)
    S = np.asarray(output_spikes, dtype=np.int64)
    pf = dict(c.per_frame)
    frac = (c.per_frame["synaptic_ops_nonzero"].sum() / c.per_frame["synaptic_ops"].sum()
            if c.per_frame["synaptic_ops"].sum() else 1.0)
    active = np.where(L > 0, n, np.minimum(S, n)).astype(np.int64)
    ops = n * L if c.network is None else np.rint(c.network.input_synapses / c.n_inputs * L).astype(np.int64)
    pf.update(input_spikes=L, synaptic_ops=ops, synaptic_ops_nonzero=np.rint(frac * ops).astype(np.int64),
              output_spikes=S, neuron_updates_active=active, neuron_updates_inactive=n - active)
    if "robot_spikes" in pf and robot_spikes is not None:
        pf["robot_spikes"] = np.asarray(robot_spikes, dtype=np.int64)
    if andpool_applications is not None:
        pf["andpool_applications"] = np.asarray(andpool_applications, dtype=np.int64)
    # every lit I10 pixel needs k lit pixels of its block of I0 (k = b*b: a fully lit block)
    i0 = np.maximum(np.rint(c.per_frame["i0_lit"] * i0_scale).astype(np.int64), c.andpool_k * L)
    pf.update(i0_lit=i0, andpool_input_toggles=2 * i0, andpool_synaptic_ops=i0.copy())
    return replace(c, per_frame=pf, output_spikes=None)


def paper_activity(c: Counters, which: str = "typical") -> Counters:
    """The ``paper-activity`` scenario of ``c`` (module docstring); ``which`` picks 1 / 2 / 3 spikes per movement."""
    if not c.movements:
        raise UserError(f"{c.run_dir}: the paper-activity scenario is per leg movement: the run has no movement count")
    k = dict(zip(("low", "typical", "high"), PAPER_SPIKES_PER_MOVEMENT))[which]
    T, M = c.n_frames, c.movements
    starts = _slots(T, M)
    L = np.zeros(T, dtype=np.int64)
    S = np.zeros(T, dtype=np.int64)
    A = np.zeros(T, dtype=np.int64)
    for s0 in starts:
        L[s0] += k                         # k lit I10 pixels in the movement's first frame
        A[s0] += 1                         # one Andpool application per movement
        S[min(s0 + 1, T - 1)] += 1         # one output spike, in the next frame
    return with_activity(c, L, S, A, robot_spikes=S)


def scenario_counters(c: Counters, scenario: str, which: str = "typical") -> Counters:
    check_scenario(scenario)
    return c if scenario == "this-run" else paper_activity(c, which)


def scenario_energy(c: Counters, profile, scenario: str, *, include_static: bool = False, power: str = "always-on"):
    """(typical Energy, {group: (typical, low, high)}) of ``profile`` under ``scenario``; the low / high
    bands take the scenario's low / high activity with the low / high unit energies."""
    from neuromap.energy.account import account
    from neuromap.energy.profile import GROUPS

    check_scenario(scenario)
    es = {w: account(scenario_counters(c, scenario, w), profile, include_static=include_static, power=power)
          for w in ("typical", "low", "high")}
    bands = {}
    for g in list(GROUPS) + ["static", "total"]:
        get = (lambda e: e.static_j) if g == "static" else (lambda e: e.total) if g == "total" else (lambda e: e.group(g))  # noqa: E731
        bands[g] = (get(es["typical"])[0], get(es["low"])[1], get(es["high"])[2])
    return es["typical"], bands


def sensitivity_grid(c: Counters, profile, spikes_per_movement=None, i0_scales=None, *, include_static: bool = False):
    """Energy per movement (typical prices) over input spikes per movement x a scale of the lit I0 pixels
    per frame (a DataFrame: spikes_per_movement, lit_pixels_per_frame, total_j_per_movement, by group)."""
    import pandas as pd

    from neuromap.energy.account import account
    from neuromap.energy.profile import GROUPS

    if not c.movements:
        raise UserError(f"{c.run_dir}: a sensitivity over spikes per movement needs the run's movement count")
    run_spm = c.total("input_spikes") / c.movements
    spm = list(spikes_per_movement or sorted({1, 2, 3, 5, 10, 20, 50, round(run_spm, 1)}))
    scales = list(i0_scales or (0.1, 0.3, 1.0, 3.0))
    T, M = c.n_frames, c.movements
    rows = []
    base = c.per_frame["input_spikes"].astype(np.float64)
    for k in spm:
        total = k * M
        if base.sum() > 0:        # the run's own frames, scaled to k spikes per movement
            L = np.floor(base * total / base.sum()).astype(np.int64)
            rest = int(round(total)) - int(L.sum())
            order = np.argsort(-(base * total / base.sum() - L))
            L[order[:max(rest, 0)]] += 1
        else:
            L = np.zeros(T, dtype=np.int64)
            L[_slots(T, int(round(total)))] += 1
        L = np.minimum(L, c.n_inputs)
        for sc in scales:
            cc = with_activity(c, L, c.per_frame["output_spikes"], None, sc)
            e = account(cc, profile, include_static=include_static)
            r = {"profile": e.profile.name, "spikes_per_movement": float(k),
                 "lit_pixels_per_frame": float(cc.per_frame["i0_lit"].mean()), "i0_scale": sc,
                 "total_j_per_movement": e.total[0] / M}
            for g in GROUPS:
                r[f"{g}_j_per_movement"] = e.group(g)[0] / M
            rows.append(r)
    return pd.DataFrame(rows)
