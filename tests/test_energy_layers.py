"""The energy of a network imported from NIR with a hidden population: every neuron updates and is
counted in the footprint and the NeuroBench metrics, only the output population's spikes go to the
robot, activation sparsity stays in [0, 1]; the paper's one-population network is counted as before.

The small run directories are made the way ``neuromap imitate`` writes them (the imported model
directory by ``neuromap import``, the network run by the numpy reference, ``network_activity.npz``
by :func:`neuromap.energy.network.activity`), with every expected figure worked out by hand from
the weights; one test runs ``import``, ``imitate`` and ``energy`` from the command line."""
import json

import numpy as np
import pytest

from neuromap.cli import main
from neuromap.energy.account import account
from neuromap.energy.counters import collect
from neuromap.energy.metrics import neurobench_metrics
from neuromap.energy.profile import load_profile
from neuromap.energy.scenarios import paper_activity
from nm_testdata import write_run

# 2x2 input (and_block 10: a 20x20 region) -> IF(3) -> IF(6) (one output neuron per leg). IF with r = 1,
# threshold 0.5, reset 0 and weights 0 or 1: a neuron spikes in exactly the steps in which a non-zero
# weight brings it a spike.
W1 = np.array([[1.0, 1.0, 0.0, 0.0],
               [0.0, 1.0, 1.0, 0.0],
               [0.0, 0.0, 0.0, 1.0]])
W2 = np.array([[1.0, 0.0, 0.0],
               [0.0, 1.0, 0.0],
               [0.0, 0.0, 1.0],
               [1.0, 1.0, 0.0],
               [0.0, 1.0, 1.0],
               [1.0, 0.0, 1.0]])
FRAMES = np.array([[1, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 1], [0, 1, 0, 1], [0, 0, 1, 0], [1, 0, 0, 1]], bool)
MOVEMENTS = 4


def _graph(n_hidden=True):
    import nir

    def IF(n):
        return nir.IF(r=np.ones(n), v_threshold=np.full(n, 0.5), v_reset=np.zeros(n))

    nodes = {"input": nir.Input(input_type={"input": np.array([1, 2, 2])}),
             "flat": nir.Flatten(input_type={"input": np.array([1, 2, 2])}, start_dim=0)}
    if n_hidden:
        nodes.update(fc1=nir.Affine(weight=W1, bias=np.zeros(3)), hidden=IF(3),
                     fc2=nir.Affine(weight=W2, bias=np.zeros(6)), out=IF(6))
        edges = [("input", "flat"), ("flat", "fc1"), ("fc1", "hidden"), ("hidden", "fc2"), ("fc2", "out")]
    else:
        nodes.update(fc1=nir.Affine(weight=np.vstack([W1, W1]), bias=np.zeros(6)), out=IF(6))
        edges = [("input", "flat"), ("flat", "fc1"), ("fc1", "out")]
    nodes["output"] = nir.Output(output_type={"output": np.array([6])})
    edges.append(("out", "output"))
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata={"dt": 0.04}, type_check=False)


def _hand_spikes():
    """(hidden, out) spikes by the rule above, not by the simulator."""
    hid = (FRAMES.astype(int) @ (W1 > 0).T.astype(int)) > 0
    out = (hid.astype(int) @ (W2 > 0).T.astype(int)) > 0
    return hid, out


def _network_run(tmp_path, n_hidden=True):
    """(run directory, model directory) of the network on FRAMES, as imitate writes them."""
    import nir

    from neuromap.energy.network import activity
    from neuromap.nir.model import import_to_dir, load_network_model
    from neuromap.rundir import NETWORK_ACTIVITY_FILE
    from neuromap.snn import graph

    path, mdir = tmp_path / "net.nir", tmp_path / "model"
    nir.write(str(path), _graph(n_hidden))
    import_to_dir(path, mdir, and_block=10)
    _, net = load_network_model(mdir)
    g = graph.run(FRAMES, net)
    act = activity(g, net, FRAMES)
    i10 = FRAMES.sum(axis=1)
    run = write_run(tmp_path / "run", FRAMES, 100 * i10, g.spikes[net.output], movements=MOVEMENTS,
                    extra={"model": str(mdir), "network": {"source": "NIR (neuromap import)",
                                                           "n_neurons_total": net.n_neurons, "output": net.output,
                                                           "spikes": g.counts(),
                                                           "synaptic_ops": int(act["synaptic_ops"].sum())}})
    np.savez(run / NETWORK_ACTIVITY_FILE, **act)
    return run, mdir, g


def _unit(profile, name):
    return next(c.energy.typical for c in load_profile(profile).components if c.name == name)


def test_the_simulated_network_is_the_hand_worked_one(tmp_path):
    _, _, g = _network_run(tmp_path)
    hid, out = _hand_spikes()
    assert np.array_equal(g.spikes["hidden"], hid) and np.array_equal(g.spikes["out"], out)
    assert hid.sum() == 10 and out.sum() == 23


def test_counters_cover_every_population(tmp_path):
    run, _, _ = _network_run(tmp_path)
    hid, out = _hand_spikes()
    T = len(FRAMES)
    c = collect(run)
    t = c.totals()
    assert (c.n_neurons, c.n_output_neurons) == (9, 6)
    assert t["neuron_updates"] == 9 * T == 54
    # dense fan-out: an input spike reaches all 3 hidden neurons (zero weights included), a hidden one all 6 outputs
    assert t["synaptic_ops"] == 3 * FRAMES.sum() + 6 * hid.sum() == 3 * 10 + 6 * 10
    assert t["output_spikes"] == hid.sum() + out.sum() == 33
    assert t["robot_spikes"] == out.sum() == 23
    assert c.gait_cycles == MOVEMENTS / 6       # each of the 6 legs (output neurons) moves once per cycle
    d = c.to_dict()
    assert d["n_neurons"] == 9 and d["n_output_neurons"] == 6
    assert d["network"]["populations"] == {"hidden": 3, "out": 6} and d["network"]["synapses"] == 30


@pytest.mark.parametrize("profile", ["loihi1", "truenorth", "spinnaker2"])
def test_only_the_output_population_goes_to_the_robot(tmp_path, profile):
    run, _, _ = _network_run(tmp_path)
    e = account(collect(run), profile)
    lines = {l.name: l for l in e.lines}
    robot = lines["output_to_robot"]
    assert robot.group == "io" and robot.counter == "robot_spikes" and robot.count == 23
    assert robot.energy_j == pytest.approx(23 * _unit(profile, "output_to_robot"))
    assert e.io[0] == pytest.approx(sum(l.energy_j for l in e.lines if l.group == "io"))
    if profile == "loihi1":     # every spike is still a spike message on the chip
        assert lines["output_spike"].counter == "output_spikes" and lines["output_spike"].count == 33
    if profile == "truenorth":  # the 4 inputs fit one core's axons: no merge layer
        assert lines["merge_event"].count == 0
    assert any("23 go to the robot" in n for n in e.notes)


def test_neurobench_metrics_of_the_whole_network(tmp_path):
    run, _, _ = _network_run(tmp_path)
    T = len(FRAMES)
    m = neurobench_metrics(collect(run))
    synapses = 3 * 4 + 6 * 3                     # dense projections: every entry, zero weights included
    assert m["dense_synaptic_ops_per_frame"] == synapses == 30
    assert m["dense_synaptic_ops_per_movement"] == pytest.approx(30 * T / MOVEMENTS)
    assert m["neuron_updates_per_frame"] == 9 and m["neuron_updates_per_movement"] == pytest.approx(9 * T / MOVEMENTS)
    assert m["footprint_bytes_loihi"] == 30 * 1 + 9 * 2 * 3
    assert m["footprint_bytes_float32"] == 30 * 4 + 9 * 2 * 4
    # NeuroBench: zero activations over every neuron's output at every step
    assert m["activation_sparsity"] == pytest.approx(1 - 33 / (9 * T))
    assert 0.0 <= m["activation_sparsity"] <= 1.0
    # the weights are 0 or 1 (exact on the 8-bit grid): 7 + 9 of the 30 synapses held are zero
    assert m["connection_sparsity"] == pytest.approx(16 / 30)
    assert "network model" in m["connection_sparsity_source"]


def test_without_its_model_the_structure_is_unknown_not_guessed(tmp_path):
    run, mdir, _ = _network_run(tmp_path)
    s = json.loads((run / "summary.json").read_text())
    s["model"] = str(tmp_path / "gone")
    (run / "summary.json").write_text(json.dumps(s))
    c = collect(run)
    m = neurobench_metrics(c)
    assert c.network is None and "structure unknown" in c.meta["network"]
    assert (m["dense_synaptic_ops_per_frame"], m["footprint_bytes_loihi"], m["dense_synaptic_ops_per_movement"]) == \
        (None, None, None)
    assert c.n_neurons == 9 and c.total("robot_spikes") == 23                   # from the run itself
    assert m["activation_sparsity"] == pytest.approx(1 - 33 / 54)
    assert next(l for l in account(c, "loihi1").lines if l.name == "output_to_robot").count == 23


def test_paper_activity_sends_its_one_spike_per_movement_to_the_robot(tmp_path):
    run, _, _ = _network_run(tmp_path)
    c = collect(run)
    pa = paper_activity(c, "typical")
    assert pa.total("robot_spikes") == pa.total("output_spikes") == MOVEMENTS
    # 2 input spikes per movement, each reaching the 3 hidden neurons the input projects into
    assert pa.total("synaptic_ops") == 3 * 2 * MOVEMENTS


def test_energy_command_report(tmp_path, capsys):
    run, _, _ = _network_run(tmp_path)
    assert main(["energy", str(run), "--profile", "loihi1", "--out", str(tmp_path / "e")]) == 0
    e = json.loads((tmp_path / "e" / "energy.json").read_text())
    assert e["components"]["output_to_robot"]["count"] == 23
    assert e["counters"]["totals"]["robot_spikes"] == 23 and e["counters"]["n_neurons"] == 9
    assert e["neurobench"]["neuron_updates_per_frame"] == 9
    md = (tmp_path / "e" / "energy.md").read_text()
    assert "23 output spikes (the output population's 6 neurons" in md and "10 spikes of the other 3 neurons" in md
    assert "33 output spikes" not in md
    frames = (tmp_path / "e" / "energy_frames.csv").read_text().splitlines()
    assert "robot_spikes" in frames[0].split(",")


def test_more_spikes_than_neurons_is_refused(tmp_path, capsys):
    from neuromap.rundir import NETWORK_ACTIVITY_FILE

    run, _, _ = _network_run(tmp_path)
    with np.load(run / NETWORK_ACTIVITY_FILE) as z:
        act = {k: z[k] for k in z.files}
    act["spikes"] = act["spikes"].copy()
    act["spikes"][2] = 10                          # 9 neurons
    np.savez(run / NETWORK_ACTIVITY_FILE, **act)
    out = tmp_path / "e"
    assert main(["energy", str(run), "--profile", "loihi1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and NETWORK_ACTIVITY_FILE in err[0]
    assert not out.exists()


def test_one_population_network_counts_as_the_paper_does(tmp_path):
    """No hidden population: its spikes are the robot's, no extra counter, the same figures' form."""
    run, _, g = _network_run(tmp_path, n_hidden=False)
    c = collect(run)
    assert "robot_spikes" not in c.per_frame and "robot_spikes" not in c.totals()
    assert c.n_neurons == c.n_output_neurons == 6
    robot = next(l for l in account(c, "loihi1").lines if l.name == "output_to_robot")
    assert robot.counter == "output_spikes" and robot.count == g.spikes["out"].sum() > 0
    assert neurobench_metrics(c)["dense_synaptic_ops_per_frame"] == 6 * 4


def test_paper_network_run_is_unchanged(tmp_path):
    """The paper's run (no network_activity.npz): n neurons, every spike to the robot, n x N synapses."""
    s = np.zeros((5, 4), dtype=bool)
    s[0, 0] = s[2, 1] = s[2, 3] = True
    sp = np.zeros((5, 6), dtype=bool)
    sp[1, 1] = sp[2, 4] = sp[3, 0] = sp[3, 5] = True
    c = collect(write_run(tmp_path / "r", s, [150, 20, 260, 0, 5], sp, movements=3))
    assert c.n_neurons == 6 and not c.imported and "robot_spikes" not in c.totals()
    assert "n_output_neurons" not in c.to_dict() and "network" not in c.to_dict()
    robot = next(l for l in account(c, "loihi1").lines if l.name == "output_to_robot")
    assert robot.counter == "output_spikes" and robot.count == 4
    m = neurobench_metrics(c)
    assert m["dense_synaptic_ops_per_frame"] == 6 * 4 and m["footprint_bytes_loihi"] == 6 * 4 + 6 * 6
    assert m["activation_sparsity"] == pytest.approx(1 - 4 / 30) and "synapses_source" not in m


def test_two_layer_network_from_the_command_line(demo_recordings, tmp_path):
    """import -> imitate -> energy on the tripod: the figures follow the network's own run."""
    import nir

    from neuromap.nir.model import load_network_model

    rng = np.random.default_rng(0)
    w1 = rng.uniform(0, 0.3, (20, 3600)) * (rng.random((20, 3600)) < 0.2)
    w2 = rng.uniform(0, 0.6, (6, 20))

    def lif(n):
        return nir.LIF(tau=np.full(n, 0.2), r=np.ones(n), v_leak=np.zeros(n), v_threshold=np.ones(n),
                       v_reset=np.zeros(n))

    nodes = {"input": nir.Input(input_type={"input": np.array([1, 60, 60])}),
             "flat": nir.Flatten(input_type={"input": np.array([1, 60, 60])}, start_dim=0),
             "fc1": nir.Affine(weight=w1, bias=np.zeros(20)), "l1": lif(20),
             "fc2": nir.Affine(weight=w2, bias=np.zeros(6)), "l2": lif(6),
             "output": nir.Output(output_type={"output": np.array([6])})}
    edges = [("input", "flat"), ("flat", "fc1"), ("fc1", "l1"), ("l1", "fc2"), ("fc2", "l2"), ("l2", "output")]
    nir.write(str(tmp_path / "two.nir"), nir.NIRGraph(nodes=nodes, edges=edges, metadata={"dt": 0.04},
                                                      type_check=False))
    tri = str(demo_recordings["tripod"])
    assert main(["import", str(tmp_path / "two.nir"), "--out", str(tmp_path / "m")]) == 0
    assert main(["imitate", tri, "--model", str(tmp_path / "m"), "--out", str(tmp_path / "r")]) == 0
    assert main(["energy", str(tmp_path / "r"), "--profile", "loihi1", "--out", str(tmp_path / "e")]) == 0
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    e = json.loads((tmp_path / "e" / "energy.json").read_text())
    T, sp = s["n_frames"], s["network"]["spikes"]
    assert sp["l1"] > 0 and sp["l2"] > 0 and s["output_spikes"] == sp["l2"]
    t = e["counters"]["totals"]
    assert e["counters"]["n_neurons"] == 26 and t["neuron_updates"] == 26 * T
    assert t["output_spikes"] == sp["l1"] + sp["l2"] and t["robot_spikes"] == sp["l2"]
    assert e["components"]["output_to_robot"]["count"] == sp["l2"]
    nb = e["neurobench"]
    assert nb["dense_synaptic_ops_per_frame"] == 3600 * 20 + 20 * 6 and nb["neuron_updates_per_frame"] == 26
    assert nb["footprint_bytes_loihi"] == 72120 + 26 * 6
    assert nb["activation_sparsity"] == pytest.approx(1 - (sp["l1"] + sp["l2"]) / (26 * T))
    _, net = load_network_model(tmp_path / "m")
    assert net.n_neurons == 26
