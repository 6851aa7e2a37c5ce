"""The energy's "fits" verdict for a network imported from NIR is the network's own, not the default
network's: on a Loihi 1 chip an imported network ``lava-fixed`` refuses (a refractory period beyond
63 steps, a weight exponent beyond 7) or whose synapses exceed the chip's synaptic memory does not
fit, with the limit named; one within the limits fits; and where neuromap cannot tell (the network's
structure unknown, its synapses needing more cores' memory than the cores derived, its own
populations' axons beyond a core's) the verdict is unknown (None) with the reason, never "fits".

The model directory is written by ``neuromap import``, the run as ``neuromap imitate`` writes it
(the network run by the numpy reference, ``network_activity.npz`` by
:func:`neuromap.energy.network.activity`, as tests/test_energy_layers.py makes it), the verdict read
from what ``neuromap energy`` writes."""
import dataclasses
import json

import numpy as np
import pytest

from neuromap.energy.account import account
from neuromap.energy.counters import collect
from nm_cli import run_main
from nm_testdata import write_run

# 2x2 input (and_block 10: a 20x20 region) -> IF(hidden) -> IF(6), as in tests/test_energy_layers.py
W1 = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
FRAMES = np.array([[1, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 1], [0, 1, 0, 1], [0, 0, 1, 0], [1, 0, 0, 1]], bool)


def _graph(w1=W1, side=2, refractory_s=0.0):
    """Input (1, side, side) -> Affine ``w1`` -> IF(len(w1)) -> Affine -> IF(6, refractory) -> Output."""
    import nir

    def IF(n, md=None):
        return nir.IF(r=np.ones(n), v_threshold=np.full(n, 0.5), v_reset=np.zeros(n), metadata=md or {})

    n_h = len(w1)
    w2 = np.zeros((6, n_h))
    w2[np.arange(6), np.arange(6) % n_h] = 1.0
    shape = np.array([1, side, side])
    nodes = {"input": nir.Input(input_type={"input": shape}),
             "flat": nir.Flatten(input_type={"input": shape}, start_dim=0),
             "fc1": nir.Affine(weight=w1, bias=np.zeros(n_h)), "hidden": IF(n_h),
             "fc2": nir.Affine(weight=w2, bias=np.zeros(6)), "out": IF(6, {"neuromap_refractory_s": refractory_s}),
             "output": nir.Output(output_type={"output": np.array([6])})}
    edges = [("input", "flat"), ("flat", "fc1"), ("fc1", "hidden"), ("hidden", "fc2"), ("fc2", "out"),
             ("out", "output")]
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata={"dt": 0.04}, type_check=False)


def _run(tmp_path, frames=FRAMES, **kw):
    """The run directory of the imported network on ``frames`` (the model by ``neuromap import``)."""
    import nir

    from neuromap.energy.network import activity
    from neuromap.nir.model import load_network_model
    from neuromap.rundir import NETWORK_ACTIVITY_FILE
    from neuromap.snn import graph

    path, mdir = tmp_path / "net.nir", tmp_path / "model"
    nir.write(str(path), _graph(**kw))
    r = run_main("import", path, "--out", mdir, "--and-block", 10)
    assert r.returncode == 0, r.stderr
    _, net = load_network_model(mdir)
    g = graph.run(frames, net)
    run = write_run(tmp_path / "run", frames, 100 * frames.sum(axis=1), g.spikes[net.output], movements=4,
                    extra={"model": str(mdir), "network": {"source": "NIR (neuromap import)",
                                                           "n_neurons_total": net.n_neurons, "output": net.output}})
    np.savez(run / NETWORK_ACTIVITY_FILE, **activity(g, net, frames))
    return run


def _energy(tmp_path, run, profile="loihi1"):
    """(energy.json's mapping, energy.md's mapping section) of ``neuromap energy RUN --profile``."""
    out = tmp_path / f"e_{profile}"
    r = run_main("energy", run, "--profile", profile, "--out", out)
    assert r.returncode == 0, r.stderr
    md = (out / "energy.md").read_text().split("## Mapping", 1)[1]
    return json.loads((out / "energy.json").read_text())["mapping"], md


@pytest.mark.parametrize("kw, why", [
    (dict(refractory_s=4.0), ("node 'out'", "100 clamped steps", "at most 63")),
    (dict(w1=W1 * 1e6), ("node 'hidden'", "weight_exp 13", "Loihi's largest is 7"))],
    ids=["refractory-100-steps", "weight-exp-13"])
def test_loihi1_does_not_fit_an_imported_network_it_cannot_hold(tmp_path, kw, why):
    run = _run(tmp_path, **kw)
    for profile in ("loihi1", "loihi1-sanafe", "loihi1-andpool-neurons"):
        m, md = _energy(tmp_path, run, profile)
        assert m["fits"] is False, (profile, m)
        assert "Loihi 1 cannot hold this run's network" in m["fit"] and all(w in m["fit"] for w in why), m["fit"]
        assert m["cannot_hold"] and "does NOT fit: Loihi 1 cannot hold this run's network" in md
    from neuromap.energy.tables import stages_table

    c = collect(run)
    assert set(stages_table(c, ["loihi1"])["fits"]) == {False}
    assert account(c, "truenorth").to_dict()["mapping"]["fits"] is True    # not a Loihi 1 chip: its limits only


def test_an_imported_network_within_the_limits_fits(tmp_path):
    run = _run(tmp_path)
    m, md = _energy(tmp_path, run)
    assert (m["fits"], m["cannot_hold"], m["fit_unknown"]) == (True, [], []) and m["fit"] == "fits (128 per chip)"
    assert "The network takes 1 core(s): fits (128 per chip)" in md
    from neuromap.energy.tables import stages_table

    t = stages_table(collect(run), ["loihi1", "truenorth"])
    assert set(t["fits"]) == {True} and set(t["cores"]) == {1}


def test_without_its_model_the_verdict_is_unknown_not_fits(tmp_path):
    run = _run(tmp_path, refractory_s=4.0)
    s = json.loads((run / "summary.json").read_text())
    s["model"] = str(tmp_path / "gone")
    (run / "summary.json").write_text(json.dumps(s))
    for profile in ("loihi1", "truenorth"):
        m, md = _energy(tmp_path, run, profile)
        assert m["fits"] is None, (profile, m)
        assert m["fit"].startswith("unknown whether it fits") and "structure is unknown" in m["fit"], m["fit"]
        assert "The network takes 1 core(s): unknown whether it fits" in md
    from neuromap.energy.tables import stages_table

    assert stages_table(collect(run), ["loihi1"])["fits"].isna().all()


def test_synapses_beyond_the_derived_cores_memory_are_unknown_beyond_the_chips_do_not_fit(tmp_path):
    """400 inputs -> IF(400) -> IF(6): 162,400 synapses of 8 bits need 2 cores' 1 Mibit, its neurons
    and axons 1 core: unknown. The same network with 17 million synapses needs 130 cores' memory,
    more than Loihi 1's 128: does not fit, however few cores its neurons take."""
    rng = np.random.default_rng(0)
    frames = rng.random((4, 400)) < 0.05
    run = _run(tmp_path, frames=frames, w1=np.full((400, 400), 0.01), side=20)
    m, _ = _energy(tmp_path, run)
    assert (m["cores"], m["fits"]) == (1, None), m
    assert "162400 synapses" in m["fit"] and "at least 2 core(s)" in m["fit"] and "does not place" in m["fit"]
    c = collect(run)
    c.network = dataclasses.replace(c.network, synapses=17_000_000)
    m = account(c, "loihi1").to_dict()["mapping"]
    assert m["fits"] is False and "at least 130 core(s)" in m["fit"] and "more than the chip's 128" in m["fit"], m


def test_own_population_axons_beyond_a_core_are_unknown(tmp_path):
    """4 inputs -> IF(300) -> IF(6) on TrueNorth's 256-axon cores: the output neurons' core takes
    300 hidden axons, which the derivation (the input's 4 axons only) does not split: unknown. On
    Loihi 1's 4096 axons it fits."""
    w1 = np.zeros((300, 4))
    w1[np.arange(300), np.arange(300) % 4] = 1.0
    run = _run(tmp_path, w1=w1)
    m, _ = _energy(tmp_path, run, "truenorth")
    assert m["fits"] is None and "300 neurons of its own populations" in m["fit"] and "304 input axons" in m["fit"], m
    m, _ = _energy(tmp_path, run, "loihi1")
    assert m["fits"] is True, m


def test_a_profile_count_of_the_default_network_does_not_tell_an_imported_one(tmp_path):
    """A profile without per-core capacities keeps the default network's documented cores: for the
    default network's run that count is the verdict (as before), for an imported network unknown."""
    from neuromap.energy.profile import load_profile

    sp = load_profile("spinnaker2")
    prof = dataclasses.replace(sp, mapping=dataclasses.replace(sp.mapping, cores_per_chip=152))
    m = account(collect(_run(tmp_path)), prof).to_dict()["mapping"]
    assert m["fits"] is None and "default network's, not this imported network's" in m["fit"], m
    s = np.zeros((5, 4), dtype=bool)
    s[0, 0] = s[2, 1] = True
    paper = write_run(tmp_path / "paper", s, [150, 20, 260, 0, 5], np.zeros((5, 6), bool), movements=3)
    assert account(collect(paper), prof).to_dict()["mapping"]["fits"] is True
