"""The energy section of a report: per-stage energy for every profile and both activity scenarios with
bands, the paper's claims re-judged with computed factors, NeuroBench metrics, baselines, sensitivity,
the SANA-FE simulation, and what is known of Loihi 2 (used by the demo report and ``neuromap report``)."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

#: What is published for Loihi 2, and why there is no loihi2 profile.
LOIHI2_NOTE = (
    "**Loihi 2: no profile.** Intel's Loihi 2 publications (the 2021 Loihi 2 technology brief; Orchard et al., "
    "'Efficient Neuromorphic Signal Processing with Loihi 2', IEEE SiPS 2021) give capacity (up to 1 M neurons and "
    "120 M synapses per chip, 128 cores, Intel 4 process) and workload-level speed and energy, but no "
    "per-operation energies (per synaptic op, neuron update, spike message) that this accounting could price the "
    "run's counters with; neuromap ships no Loihi 2 numbers rather than guess them.")


def _sanafe_text(sanafe_dir) -> tuple[str, pd.DataFrame | None]:
    p = Path(sanafe_dir) / "sanafe_check.json" if sanafe_dir is not None else None
    if p is None or not p.is_file():
        return "SANA-FE simulation: not run for this report.", None
    d = json.loads(p.read_text())
    sp = d["spikes"]
    ex = d.get("run_explained") or {}
    txt = (f"**SANA-FE's own simulation** (SANA-FE 2.2.9, its LIF neuron with the fixed-point mapping's parameters: "
           f"threshold {d['sanafe_neuron']['threshold']:g}, leak_decay {d['sanafe_neuron']['leak_decay']:.6g}, "
           f"input_decay {d['sanafe_neuron']['input_decay']:.6g}, refractory {d['sanafe_neuron']['refractory_steps']} "
           f"steps), driven by the run's input spikes: {sp['sanafe']} output spikes against {sp['lava_fixed']} of the "
           f"lava-fixed arithmetic ({sp['differing_steps']} neuron-steps differ) and {sp['run']} of this run's "
           f"{sp['run_backend']} backend. Energy: SANA-FE {d['total_sanafe_j']:.6g} J; the loihi1-sanafe accounting "
           f"of this run {d['run_accounting_j']:.6g} J (rel. diff {d['run_rel_diff']:+.3%}); the accounting on "
           f"SANA-FE's own activity {d['total_profile_on_sanafe_activity_j']:.6g} J (rel. diff "
           f"{d['rel_diff_total']:.1e}): **{'agree' if d['passed'] else 'DISAGREE'}** within {d['tol']:.0%}"
           + ("" if d.get("run_passed", True) else
              f" (the run-vs-SANA-FE difference is {ex.get('extra_updates')} more updated neuron-steps in SANA-FE's "
              f"double-precision state, which never decays to exactly 0; residual {ex.get('residual_rel', 0):.1e})") + ".")
    return txt, pd.DataFrame(d["table"])


def add_energy_section(rep, run_dir, *, noise_runs=None, noise_levels=None, sanafe_dir=None, heading="Energy",
                       include_static: bool = False) -> dict:
    """Write the energy section for ``run_dir`` into the :class:`~neuromap.report.page.Report` ``rep``;
    returns the tables."""
    from neuromap.energy.tables import energy_report_tables
    from neuromap.report import energy_figures as ef

    noise_runs = list(noise_runs or [])
    if len(noise_runs) > 1:
        if str(noise_runs[0]) != str(run_dir):
            raise ValueError("noise_runs must start with run_dir (the run broken down)")
        levels = None if noise_levels is None else list(noise_levels)
        tables = energy_report_tables(*noise_runs, noise_levels=levels, include_static=include_static)
    else:
        levels = None
        tables = energy_report_tables(run_dir, include_static=include_static)
    rep.heading(heading)
    rep.text("""Energy of the test run under every hardware profile (`energy/*.toml`; every number carries its source,
or is marked an estimate or derivation in the file). Each stage of the system is priced: **ingestion** (DVS events
written into the I0 bitmap, its per-frame clear and its leakage), **Andpool** (switching and leakage of the 14 nm
logic, or Loihi cores of AND neurons: profile loihi1-andpool-neurons, this run's count in the stage table), **SNN**,
**I/O** (input spikes injected onto the chip, output spikes to the robot) and **static** chip power under three power
scenarios (always on; only the used cores on; the chip gated off between frames). Two activity scenarios: *this-run* (the counters measured) and *paper-activity* (the paper's
arithmetic: 1-3 input spikes and one Andpool application per leg movement). Bands are low-high of unit energies and,
for paper-activity, of its 1-3 spikes.""")
    if "stages" in tables:
        rep.table("energy_stages", tables["stages"], "energy per leg movement by stage, profile and scenario (J; _low/_high: band)")
        ef.plot_stages(tables["stages"], rep.figure_path("energy_stages"))
        rep.figure("energy_stages", "energy per leg movement by stage (static: always on; hatched: inside TrueNorth's "
                                    "26 pJ, not added), both activity scenarios")
    if "claims" in tables:
        rep.table("energy_claims", tables["claims"], "the paper's energy claims re-judged: factor = how far the typical "
                                                     "value lies outside the claimed range (computed); the range of an "
                                                     "'≈' claim is what the paper's own arithmetic spans")
    rep.table("neurobench", tables["neurobench"], "NeuroBench metrics (Yik et al., arXiv:2304.04640; Nature "
                                                  "Communications 2025), latency per frame and energy-delay product")
    rep.table("energy_baselines", tables["baselines"], "baselines: the same pipeline on a Cortex-M4 MCU, the robot's "
                                                       "single-board computer and an embedded GPU (energy/baselines.toml)")
    if "stages" in tables:
        ef.plot_baselines(tables["stages"], tables["baselines"], rep.figure_path("energy_baselines"))
        rep.figure("energy_baselines", "energy per leg movement: neuromorphic profiles (every stage) beside the baselines")
    if "sensitivity" in tables:
        rep.table("energy_sensitivity", tables["sensitivity"], "energy per leg movement vs input spikes per movement and "
                                                               "lit I0 pixels per frame")
        ef.plot_sensitivity(tables["sensitivity"], rep.figure_path("energy_sensitivity"))
        rep.figure("energy_sensitivity", "sensitivity of the energy per leg movement to the activity")
    txt, sf = _sanafe_text(sanafe_dir)
    rep.text(txt)
    if sf is not None:
        rep.table("sanafe_check", sf, "SANA-FE vs the loihi1-sanafe closed form on SANA-FE's activity, per component")
    rep.text(LOIHI2_NOTE)
    rep.table("energy_totals", tables["totals"], "totals per profile (this run's activity"
              + (", chip static power always on, included)" if include_static else ", no chip static power)"))
    rep.table("energy_breakdown", tables["breakdown"], "breakdown by component")
    ef.plot_breakdown(run_dir, path=rep.figure_path("energy_breakdown"), include_static=include_static)
    rep.figure("energy_breakdown", "energy per leg movement, stacked by component, per profile")
    if "vs_noise" in tables:
        rep.table("energy_vs_noise", tables["vs_noise"], "energy per leg movement vs background noise")
        ef.plot_energy_vs_noise(noise_runs, path=rep.figure_path("energy_vs_noise"), noise_levels=levels)
        rep.figure("energy_vs_noise", "energy per leg movement vs background noise level")
    rep.table("andpool_range", tables["andpool_range"], "the Andpool as 14 nm logic: switching energy, low / typical / high")
    ef.plot_andpool_range(run_dir, path=rep.figure_path("andpool_range"))
    rep.figure("andpool_range", "Andpool switching-energy range")
    return tables
