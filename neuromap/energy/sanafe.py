r"""Cross-check of the energy accounting against SANA-FE (PyPI ``sanafe`` 2.2.9), an independent
architecture simulator, on its shipped Loihi architecture (``sanafe/examples/loihi.yaml``, unmodified).

What is built (the same mapped network as the ``loihi1-sanafe`` profile assumes):

* one SANA-FE input neuron per I10 pixel (N = 3600), each on its own input hardware unit
  ``loihi_inputs[k]`` (a unit holds one spike train), 1024 per core (the core limit), on the cores
  of tile 0; its spike train is the run's ``input_spikes.npz`` column;
* the n = 6 neurons on one ``loihi_lif`` core: for the profile's mapping of (hops_ew, hops_ns)
  tile hops that core is on tile ``4*hops_ew + hops_ns`` (the 8x4 mesh numbers tiles north-south
  first; measured), and for (0, 0) it is core 3 of tile 0, which then also holds the last inputs;
* a dense connection (N x n, ``loihi_dense_synapse``) carrying the model's weights when the run's
  model directory is found (else unit weights: SANA-FE charges a processed synapse the same
  whatever its weight, zero included -- measured).

SANA-FE has no conductance neuron and no refractory period, so its LIF cannot reproduce the run's
spikes. The check is of the *accounting*, so the run's output spikes are replayed: each LIF neuron's
reverse threshold is set to its threshold (hard reverse reset to 0), which empties its potential
every step, the threshold sits above any sum of weights, and for each spike of the run the neuron's
bias is raised above threshold for exactly that step. SANA-FE's soma then counts a neuron as updated
exactly when it received synaptic input or fired -- the ``neuron_updates_active`` rule of
:mod:`neuromap.energy.counters` -- and fires exactly when the run's neuron fired (checked from its spike trace).

SANA-FE integrates a spike sent at step t at step t + 1, so it runs T + 1 steps: its step t sends
frame t's input spikes (charged to synapse and network at step t) and its step t + 1 integrates them.
Its step 0 soma energy (every neuron accessed, nothing integrated) belongs to no frame of the run
and is taken off. Then, per SANA-FE component,

.. math::

    E_{synapse} = e_{syn}\, n\, \textstyle\sum L_{10}, \quad
    E_{network} = (e_{msg} + h_{ew} e_{ew} + h_{ns} e_{ns}) \textstyle\sum L_{10}, \quad
    E_{soma} = e_{act} U_{act} + e_{inact} U_{inact} + e_{out} S_{out}

is what the profile's closed form must give; :func:`sanafe_check` compares them and passes when
every component and the total agree within ``tol`` (1%).
"""
from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.errors import UserError

#: SANA-FE component each priced counter belongs to.
SANAFE_COMPONENT = {"synaptic_ops": "synapse", "input_messages": "network", "input_hops_ew": "network",
                    "input_hops_ns": "network", "neuron_updates_active": "soma",
                    "neuron_updates_inactive": "soma", "output_spikes": "soma"}
COMPONENTS = ("synapse", "dendrite", "soma", "network")
CORE_CAPACITY = 1024   # max_neurons_supported of a loihi_core, and loihi_inputs[0..1023]
CORES_PER_TILE = 4
MESH = (8, 4)          # tiles east-west x north-south


@dataclass
class SanafeRun:
    energy: dict                  # component -> J, step 0's soma removed
    preroll_soma_j: float
    spikes: np.ndarray            # (T, n) bool, as SANA-FE fired them (shifted back by one step)
    hops: int
    steps: int
    mapping: dict = field(default_factory=dict)


@dataclass
class SanafeCheck:
    run_dir: str
    profile: str
    table: object                 # DataFrame: component, sanafe_j, profile_j, rel_diff
    total_sanafe_j: float
    total_profile_j: float
    rel_diff_total: float
    spikes_match: bool
    hops_sanafe: int
    hops_profile: int
    tol: float
    weights: str
    mapping: dict
    not_modelled: dict = field(default_factory=dict)
    sanafe: SanafeRun | None = None

    @property
    def passed(self) -> bool:
        return (self.spikes_match and self.hops_sanafe == self.hops_profile
                and bool((self.table["rel_diff"].abs() <= self.tol).all()) and abs(self.rel_diff_total) <= self.tol)

    def to_dict(self) -> dict:
        return {"run_dir": self.run_dir, "profile": self.profile, "passed": self.passed, "tol": self.tol,
                "total_sanafe_j": self.total_sanafe_j, "total_profile_j": self.total_profile_j,
                "rel_diff_total": self.rel_diff_total, "spikes_match": self.spikes_match,
                "hops_sanafe": self.hops_sanafe, "hops_profile": self.hops_profile, "weights": self.weights,
                "mapping": self.mapping, "not_modelled_by_sanafe_j": self.not_modelled,
                "components": self.table.to_dict(orient="records")}

    def markdown(self) -> str:
        lines = [f"SANA-FE 2.2.9 (Loihi architecture) vs profile `{self.profile}`: "
                 f"**{'agree' if self.passed else 'DISAGREE'}** within {self.tol:.0%} "
                 f"(total {self.total_sanafe_j:.6g} J vs {self.total_profile_j:.6g} J, rel. diff {self.rel_diff_total:.2e}; "
                 f"output spikes replayed {'exactly' if self.spikes_match else 'WITH DIFFERENCES'}; "
                 f"hops {self.hops_sanafe} vs {self.hops_profile}; weights: {self.weights}).", "",
                 "| SANA-FE component | SANA-FE (J) | profile (J) | rel. diff |", "|---|---|---|---|"]
        for _, r in self.table.iterrows():
            lines.append(f"| {r['component']} | {r['sanafe_j']:.6g} | {r['profile_j']:.6g} | {r['rel_diff']:.2e} |")
        return "\n".join(lines)


@contextlib.contextmanager
def _quiet_stdout():
    """SANA-FE's C++ kernel prints 'Executed steps' on fd 1 for every sim() call: silence it."""
    try:
        sys.stdout.flush()
        fd = os.dup(1)
    except (OSError, ValueError):  # no real fd 1 (embedded interpreters): leave it
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def _layout(n_inputs: int, n_neurons: int, hops_ew: int, hops_ns: int) -> tuple[list[int], int]:
    """(core index of each input-core slot, SNN core index) in SANA-FE's flat core list."""
    if not (0 <= hops_ew < MESH[0] and 0 <= hops_ns < MESH[1]):
        raise UserError(f"hops ({hops_ew}, {hops_ns}) do not fit SANA-FE's {MESH[0]}x{MESH[1]} Loihi mesh")
    if n_neurons > CORE_CAPACITY:
        raise UserError(f"{n_neurons} neurons do not fit one SANA-FE Loihi core ({CORE_CAPACITY})")
    if (hops_ew, hops_ns) == (0, 0):
        snn_core = CORES_PER_TILE - 1
        cap = (CORES_PER_TILE - 1) * CORE_CAPACITY + (CORE_CAPACITY - n_neurons)
    else:
        snn_core = (hops_ew * MESH[1] + hops_ns) * CORES_PER_TILE
        cap = CORES_PER_TILE * CORE_CAPACITY
    if n_inputs > cap:
        raise UserError(f"{n_inputs} inputs do not fit the {cap} input units of SANA-FE's tile 0 with this mapping")
    return [k // CORE_CAPACITY for k in range(n_inputs)], snn_core


def run_sanafe(s: np.ndarray, out_spikes: np.ndarray, weights: np.ndarray | None = None, *,
               hops_ew: int = 0, hops_ns: int = 0) -> SanafeRun:
    """Run SANA-FE's Loihi model on input spikes ``s`` (T, N) replaying ``out_spikes`` (T, n)."""
    import sanafe

    s = np.asarray(s, dtype=bool)
    out_spikes = np.asarray(out_spikes, dtype=bool)
    T, N = s.shape
    n = out_spikes.shape[1]
    if out_spikes.shape[0] != T:
        raise ValueError("input and output spikes must cover the same steps")
    w = np.ones((n, N)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (n, N):
        raise ValueError(f"weights must be ({n}, {N}), got {w.shape}")
    in_cores, snn_core = _layout(N, n, hops_ew, hops_ns)
    x = 1.0 + float(np.abs(w).sum(axis=1).max())   # threshold above any step's input

    arch = sanafe.load_loihi()
    cores = arch.cores()
    net = sanafe.Network()
    inp = net.create_neuron_group("i10", N, model_attributes={})
    snn = net.create_neuron_group("snn", n, model_attributes={
        "threshold": x, "reset": 0.0, "leak_decay": 0.0, "input_decay": 0.0,
        "reverse_threshold": x, "reverse_reset_mode": "hard", "reverse_reset": 0.0})
    pad = np.zeros((T + 1, N), dtype=bool)
    pad[:T] = s
    for k in range(N):
        nk = inp[k]
        nk.set_attributes(soma_hw_name=f"loihi_inputs[{k % CORE_CAPACITY}]",
                          model_attributes={"spikes": pad[:, k].tolist()})
        nk.map_to_core(cores[in_cores[k]])
    for j in range(n):
        snn[j].set_attributes(soma_hw_name="loihi_lif", default_synapse_hw_name="loihi_dense_synapse",
                              log_spikes=True)
        snn[j].map_to_core(cores[snn_core])
    inp.connect_neurons_dense(snn, {"weight": w.T.reshape(-1).tolist()})   # source-major: (N, n)
    chip = sanafe.SpikingChip(arch)
    chip.load(net)
    mapped = chip.mapped_neuron_groups["snn"]

    energy = dict.fromkeys(COMPONENTS, 0.0)
    fired = np.zeros((T + 1, n), dtype=bool)
    hops = 0
    t = 0

    def sim(steps: int):
        nonlocal t, hops
        with _quiet_stdout():
            res = chip.sim(steps, spike_trace=True, perf_trace=True)
        for comp in COMPONENTS:
            energy[comp] += float(res["energy"][comp])
        hops += int(sum(res["perf_trace"]["hops"]))
        for i, step in enumerate(res["spike_trace"]):
            for addr in step:
                if addr.group_name == "snn":
                    fired[t + i, addr.neuron_offset] = True
        t += steps
        return res

    r0 = sim(1)                                   # step 0: sends frame 0, integrates nothing
    preroll = float(r0["perf_trace"]["soma_energy"][0])
    spike_steps = set(np.flatnonzero(out_spikes.any(axis=1)).tolist())
    k = 0                                          # SANA-FE step k + 1 integrates the run's frame k
    while k < T:
        if k in spike_steps:
            js = np.flatnonzero(out_spikes[k])
            for j in js:
                mapped[int(j)].set_attributes(model_attributes={"bias": 2.0 * x})
            sim(1)
            for j in js:
                mapped[int(j)].set_attributes(model_attributes={"bias": 0.0})
            k += 1
        else:
            nxt = min([m for m in spike_steps if m > k], default=T)
            sim(nxt - k)
            k = nxt
    energy["soma"] -= preroll
    mapping = {"input_cores": sorted(set(in_cores)), "snn_core": snn_core, "snn_tile": snn_core // CORES_PER_TILE,
               "hops_ew": hops_ew, "hops_ns": hops_ns, "architecture": "sanafe.load_loihi() (examples/loihi.yaml)"}
    return SanafeRun(energy, preroll, fired[1:], hops, T + 1, mapping)


def _weights_for(run_dir: Path, n: int, N: int) -> tuple[np.ndarray | None, str]:
    import json

    try:
        model = json.loads((run_dir / "summary.json").read_text()).get("model")
    except (OSError, ValueError):
        model = None
    if isinstance(model, str) and (Path(model) / "weights.npz").is_file():
        try:
            with np.load(Path(model) / "weights.npz", allow_pickle=False) as z:
                w = np.asarray(z["w"], dtype=np.float64)
            if w.shape == (n, N) and np.all(np.isfinite(w)):
                return w, f"model {model}"
        except Exception:  # unreadable weights: fall back, the energy does not depend on them
            pass
    return None, "unit weights (model not found; SANA-FE's synapse energy does not depend on them)"


def sanafe_check(run_dir, profile="loihi1-sanafe", *, tol: float = 0.01, weights=None,
                 sanafe_result: SanafeRun | None = None) -> SanafeCheck:
    """Run ``run_dir``'s mapped network on SANA-FE and compare per component with ``profile``.

    ``profile``: a name, path or :class:`neuromap.energy.profile.Profile` (its mapping sets the hops). Needs a
    test run directory with ``input_spikes.npz``. ``sanafe_result``: a :class:`SanafeRun` of this run
    (from an earlier check's ``.sanafe``) to compare another profile without re-running SANA-FE.
    """
    import pandas as pd

    from neuromap.energy.counters import collect
    from neuromap.rundir import input_spikes
    from neuromap.energy.account import account
    from neuromap.energy.profile import Profile, load_profile

    prof = profile if isinstance(profile, Profile) else load_profile(profile)
    run_dir = Path(run_dir)
    c = collect(run_dir)
    if c.phase != "test":
        raise UserError(f"{run_dir}: the SANA-FE check needs a test run directory (from 'neuromap imitate')")
    s = input_spikes(run_dir).reshape(c.n_frames, -1)
    if weights is None:
        w, wdesc = _weights_for(run_dir, c.n_neurons, c.n_inputs)
    else:
        w, wdesc = np.asarray(weights, dtype=np.float64), "given"
    m = prof.mapping
    if m.snn_cores != 1:
        raise UserError(f"{prof.path}: the SANA-FE check maps the SNN on one core (mapping.snn_cores = 1)")
    if sanafe_result is None:
        r = run_sanafe(s, c.output_spikes, w, hops_ew=m.hops_ew, hops_ns=m.hops_ns)
    else:
        r = sanafe_result
        if (r.mapping.get("hops_ew"), r.mapping.get("hops_ns")) != (m.hops_ew, m.hops_ns) or r.steps != c.n_frames + 1:
            raise ValueError("sanafe_result was run with another mapping or run")

    e = account(c, prof, include_static=False)
    ours = dict.fromkeys(COMPONENTS, 0.0)
    not_modelled = {}
    for l in e.lines:
        comp = SANAFE_COMPONENT.get(l.counter)
        if comp is not None:
            ours[comp] += l.energy_j
        elif l.energy_j:
            not_modelled[l.name] = l.energy_j
    rows = []
    for comp in COMPONENTS:
        a, b = r.energy[comp], ours[comp]
        rows.append({"component": comp, "sanafe_j": a, "profile_j": b,
                     "rel_diff": 0.0 if a == b else (b - a) / (abs(a) if a else abs(b))})
    tot_a, tot_b = sum(r.energy.values()), sum(ours.values())
    hops_profile = int(round(e.counters.total("input_spikes") * m.snn_cores * (m.hops_ew + m.hops_ns)))
    return SanafeCheck(str(run_dir), prof.name, pd.DataFrame(rows), tot_a, tot_b,
                       (tot_b - tot_a) / tot_a if tot_a else 0.0,
                       bool(np.array_equal(r.spikes, c.output_spikes)), r.hops, hops_profile, tol, wdesc,
                       r.mapping, not_modelled, r)
