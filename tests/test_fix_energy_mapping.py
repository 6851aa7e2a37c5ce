"""Where a run's network sits on the chip is derived from the run's sizes (inputs, blocks, block size)
with the profile's per-core capacities, not the profile's fixed count for the default network; and a
power-gated Andpool logic block leaks for its own busy time, whichever chip profile prices the SNN."""
import math

import numpy as np
import pytest

from neuromap.cli import main
from neuromap.energy.account import account
from neuromap.energy.counters import collect
from neuromap.energy.profile import SHIPPED, load_profile
from nm_testdata import write_run

#: Loihi 1's per-core static power (energy/loihi1-andpool-neurons.toml static.per_core, typical), W.
LOIHI_PER_CORE_W = 0.227e-3


def _run(tmp_path, n_inputs, and_block, name="run", frames=4):
    """A run of ``frames`` frames with ``n_inputs`` I10 inputs of ``and_block`` x ``and_block`` pixels,
    one input lit in frames 0 and 2 and two in frame 1, six neurons, one spike."""
    s = np.zeros((frames, n_inputs), dtype=bool)
    s[0, 0] = s[1, [1, 2]] = s[2, 3] = True
    sp = np.zeros((frames, 6), dtype=bool)
    sp[1, 0] = True
    i0 = [and_block ** 2 + 5, 2 * and_block ** 2, and_block ** 2, 3][:frames] + [0] * max(0, frames - 4)
    return write_run(tmp_path / name, s, i0, sp, and_block=and_block, movements=1)


def test_andpool_neuron_cores_follow_the_runs_block_size(tmp_path):
    """The tester's case: 3600 blocks of 5x5 pixels take 163 blocks per core (4096 // 25 axons), 23
    cores + the SNN's = 24 (neuromap.loihi.resource_map(cfg, andpool='neurons') for that model), not the
    default network's 91; the default network's 10x10 blocks still take 91."""
    for b, cores in ((5, 24), (10, 91), (20, 3600 // 10 + 1)):     # 20x20: 4096 // 400 = 10 blocks per core
        c = collect(_run(tmp_path, 3600, b, name=f"b{b}"))
        e = account(c, "loihi1-andpool-neurons", include_static=True, power="cores")
        assert e.static.count == pytest.approx(c.duration_s)
        assert e.static.unit_j == pytest.approx(cores * LOIHI_PER_CORE_W), (b, e.static.unit_j / LOIHI_PER_CORE_W)
        assert e.static_j[0] == pytest.approx(cores * LOIHI_PER_CORE_W * c.duration_s)
        assert e.to_dict()["mapping"]["cores"] == cores


def test_energy_md_explains_the_derivation_for_the_run(tmp_path, capsys):
    run = _run(tmp_path, 3600, 5)
    out = tmp_path / "e"
    assert main(["energy", str(run), "--profile", "loihi1-andpool-neurons", "--static", "--power", "cores",
                 "--out", str(out)]) == 0
    md = (out / "energy.md").read_text()
    mapping = md[md.index("## Mapping"):]
    assert "The network takes 24 core(s): fits (128 per chip)" in mapping
    assert "163 blocks" in mapping and "ceil(3600 / 163) = 23" in mapping
    assert "24 cores" in md and "91 cores x" not in md and "40 blocks per core, 3600 / 40 = 90 cores, + 1 SNN core)." \
        not in mapping


def test_truenorth_cores_and_fanout_follow_the_runs_inputs(tmp_path, capsys):
    """900 inputs on 256-axon cores: ceil(900 / 256) = 4 partial-sum cores + 1 merge core, each input
    spike reaching the one core that holds its axon (not 15 partial-sum cores + 1)."""
    run = _run(tmp_path, 900, 20)
    c = collect(run)
    e = account(c, "truenorth")
    m = e.to_dict()["mapping"]
    assert (m["cores"], m["snn_cores"], m["merge_cores"], m["input_fanout"]) == (5, 4, 1, 1)
    merge = next(l for l in e.lines if l.counter == "merge_events")
    lit = c.per_frame["input_spikes"]
    assert merge.count == 6 * np.minimum(lit, 4).sum()
    out = tmp_path / "e"
    assert main(["energy", str(run), "--profile", "truenorth", "--out", str(out)]) == 0
    mapping = (out / "energy.md").read_text().split("## Mapping", 1)[1]
    assert "The network takes 5 core(s)" in mapping and "ceil(900 / 256) = 4" in mapping
    assert "Each input spike reaches 1 core(s)" in mapping
    assert "15 core(s)" not in mapping


def test_profiles_document_what_the_derivation_gives_for_the_default_network(tmp_path):
    """A profile's fixed ``cores`` / ``snn_cores`` are the default network's (3600 inputs of 10x10
    pixels, 6 neurons): the derivation from the capacities must give them back."""
    from neuromap.energy.derived import network_mapping

    c = collect(_run(tmp_path, 3600, 10))
    derived = 0
    for name in SHIPPED:
        p = load_profile(name)
        cm = network_mapping(c, p)
        assert (cm.cores, cm.snn_cores) == (p.mapping.cores, p.mapping.snn_cores), name
        derived += cm.derived
    assert derived == 4      # loihi1, loihi1-sanafe, loihi1-andpool-neurons, truenorth


def test_gated_andpool_block_leaks_for_its_own_busy_time_under_every_chip(tmp_path):
    """The Andpool priced as logic is cmos14nm's block whichever chip profile names it: gated, it leaks
    n_blocks x G x 6 transistors x I_off V for cmos14nm's own step time (6 us), per frame."""
    c = collect(_run(tmp_path, 3600, 10))
    cm = load_profile("cmos14nm")
    lg = cm.andpool_logic
    transistors = c.n_blocks * lg.gates(c.block_inputs, c.andpool_k) * lg.transistors_per_gate
    want = transistors * cm.timing.step_time.typical * c.n_frames * 7.5e-11
    leak = {}
    for name in ("cmos14nm", "loihi1", "loihi1-sanafe", "spinnaker2", "truenorth"):
        line = next(l for l in account(c, name, power="gated").lines if l.counter == "andpool_transistor_seconds")
        leak[name] = line.energy_j
        assert "own busy time" in line.source and "cmos14nm" in line.source, line.source
    assert all(math.isclose(v, want, rel_tol=1e-12) for v in leak.values()), leak
    always = next(l for l in account(c, "truenorth").lines if l.counter == "andpool_transistor_seconds")
    assert always.energy_j == pytest.approx(transistors * c.duration_s * 7.5e-11)
    assert "whole 40 ms frame" in always.source


def test_stage_table_cores_are_the_runs(tmp_path):
    """The stage table (report/tables) gives the cores the energy was priced with, derived from the
    run (24 for 5x5 blocks on loihi1-andpool-neurons, 5 for TrueNorth with 900 inputs), not the
    profiles' default-network counts (91 and 16)."""
    from neuromap.energy.tables import stages_table

    t = stages_table(collect(_run(tmp_path, 3600, 5)), profiles=("loihi1-andpool-neurons",))
    assert set(t["cores"]) == {24} and set(t["fits"]) == {True}
    t = stages_table(collect(_run(tmp_path, 900, 20, name="tn")), profiles=("truenorth",))
    assert set(t["cores"]) == {5}
