"""neuromap validate's verdicts can fail, and say where.

A. a silent reference against a backend that fired read as 100 % agreement (recall 1.0 in
   crossval.json and the pairs table, "100.0% within ±1 step", exit 0): agreement now counts
   spikes without a partner on both sides, and backends meant to agree that do not fail the
   command (exit 3, one ``error:`` line per failed check, nothing written);
B. a model whose decays the Loihi mapping refuses ran numpy, brian2 and lava first and then failed
   naming no backend: it is refused up front, naming lava-fixed and the --backends to use;
C. an imported network's hidden layers were compared only in crossval.json: every population is in
   the command's lines and in crossval.md, and a dimensionless graph's near-threshold margin is in
   units of v, not mV.
"""
import json
import re
import shutil

import numpy as np

from neuromap.cli import main
from neuromap.snn.backend import SnnRun


def _run(steps_per_neuron, T=60):
    s = np.zeros((T, len(steps_per_neuron)), bool)
    for j, steps in enumerate(steps_per_neuron):
        s[steps, j] = True
    return SnnRun(s, np.full(s.shape, -0.06), np.zeros(s.shape))


def _errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("error:")]


def _model_with(trained_model, tmp_path, key, value):
    """A copy of the trained model with one constant of model.toml replaced."""
    d = tmp_path / f"m_{key}"
    shutil.copytree(trained_model, d)
    toml = d / "model.toml"
    text, n = re.subn(rf"^{key} = \S+", f"{key} = {value}", toml.read_text(), flags=re.M)
    assert n == 1, key
    toml.write_text(text)
    return d


# ---- A. agreement with a silent reference ------------------------------------------------------

def test_a_silent_reference_against_spikes_is_no_agreement():
    from neuromap.crossval.compare import compare
    from neuromap.crossval.layers import within_one_step
    from neuromap.report.crossval import pairs_table, summary_lines

    silent, fired = _run([[], []]), _run([[5, 20, 40], [12]])
    res = compare({"numpy": silent, "lava-fixed": fired}, 0.04, v_thresh=-0.052)
    pm1 = res["pairs"][0]["within"]["pm1"]
    assert pm1["recall"] == 0.0 and pm1["extra"] == 1.0, pm1          # was recall 1.0
    assert pairs_table(res)["within ±1"].tolist() == [0.0]
    line = summary_lines(res)[0]
    assert "100.0% within" not in line and "0.0% within ±1 step" in line and "numpy fired none" in line, line
    assert within_one_step(silent.spikes, fired.spikes)["recall"] == 0.0          # the per-layer rule too
    both = compare({"numpy": silent, "lava-fixed": _run([[], []])}, 0.04)["pairs"][0]["within"]["pm1"]
    assert both["recall"] == 1.0 and both["extra"] == 0.0                    # both silent: they agree


def test_the_verdict_fails_and_passes():
    from neuromap.crossval.compare import compare
    from neuromap.crossval.verdict import error_lines, judge

    ref = _run([list(range(2, 60, 3)), []])                     # 20 spikes
    moved = _run([list(range(2, 57, 3)) + [58], []])            # the last one a step later

    def verdict(runs):
        return judge(compare(runs, 0.04))

    assert verdict({"numpy": ref, "brian2": _run([list(range(2, 60, 3)), []])})["agree"]
    v = verdict({"numpy": ref, "brian2": moved})                # float backends: one moved spike fails
    assert not v["agree"] and v["checks"][0]["target"] == "identical"
    assert verdict({"numpy": ref, "lava-fixed": moved})["agree"]     # fixed point: within +-1 step
    two_extra = _run([list(range(2, 60, 3)) + [0, 1], []])           # 2 of 20 extra: 10 % > 5 %
    v = verdict({"numpy": ref, "lava-fixed": two_extra})
    assert not v["agree"] and v["checks"][0]["target"] == "within1"
    one_extra = _run([list(range(2, 60, 3)) + [0], []])              # 1 of 20: 5 %, met
    assert verdict({"numpy": ref, "lava-fixed": one_extra})["agree"]
    v = verdict({"numpy": _run([[], []]), "lava-fixed": ref})         # silent reference: fails
    assert not v["agree"]
    (line,) = error_lines(v)
    assert line.startswith("validate: backends numpy and lava-fixed disagree: numpy 0 spikes, lava-fixed 20"), line
    assert verdict({"numpy": _run([[], []]), "lava-fixed": _run([[], []])})["agree"]
    # an imported network: a hidden population that differs fails, though the output agrees
    res = compare({"numpy": ref, "lava": ref}, 0.04)
    res["network"] = {"output": "out", "reference": "numpy", "populations": {
        "hid": {"kind": "LIF", "n": 2, "spikes": {"numpy": 0, "lava": 4},
                "identical_to_numpy": {"numpy": True, "lava": False},
                "within_1_step_of_numpy": {"numpy": {"matched": 0, "recall": 1.0, "extra": 0.0},
                                           "lava": {"matched": 0, "recall": 0.0, "extra": 1.0}}}}}
    v = judge(res)
    assert not v["agree"] and "in population 'hid'" in error_lines(v)[0]
    # a Loihi check that found differences fails too
    res = compare({"numpy": ref, "lava-fixed": ref}, 0.04)
    res["loihi_check"] = {"done": True, "identical": False, "u": {"n_differ": 3}, "v": {"n_differ": 1},
                          "spikes": {"n_differ": 0}}
    assert not judge(res)["agree"]


def test_validate_exits_3_when_lava_fixed_fires_against_a_silent_numpy(trained_model, demo_recordings, tmp_path,
                                                                        capsys, monkeypatch):
    """The tester's case (numpy 0 spikes, lava-fixed 12: was exit 0 and "100.0% within ±1 step"),
    made deterministic: the numpy run is silenced and lava-fixed's is the trained model's numpy run
    (no Lava, and independent of which models the Loihi mapping itself refuses)."""
    import neuromap.snn as snn

    real = snn.get_backend

    class Silent:
        def run(self, frames, w, cfg, **kw):
            r = real("numpy").run(frames, w, cfg)
            return SnnRun(np.zeros_like(r.spikes), r.v, r.g)

    monkeypatch.setattr(snn, "get_backend", lambda name: Silent() if name == "numpy" else real("numpy"))
    out = tmp_path / "v"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backends", "numpy,lava-fixed", "--andpool", "host", "--no-loihi-check"])
    err = capsys.readouterr().err
    assert rc == 3 and not out.exists(), err
    (line,) = _errors(err)
    assert line.startswith("error: validate: backends numpy and lava-fixed disagree: numpy 0 spikes, "
                           "lava-fixed 12"), line
    assert "100.0% within" not in err and "FAILS its target" in err, err
    # (a passing validate on the command line, the rule's other outcome: the layered network below)


# ---- B. a lava-fixed mapping refusal, up front --------------------------------------------------

def test_validate_refuses_decays_lava_fixed_cannot_map_before_running_anything(trained_model, demo_recordings,
                                                                             tmp_path, capsys, monkeypatch):
    import neuromap.preprocess

    def nothing(*a, **kw):
        raise AssertionError("validate started working on the recording")

    monkeypatch.setattr(neuromap.preprocess, "input_frames", nothing)
    model = _model_with(trained_model, tmp_path, "tau_ge", 1000.0)
    out = tmp_path / "v"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(model), "--out", str(out)])
    err = capsys.readouterr().err
    (line,) = _errors(err)
    assert rc == 2 and not out.exists(), err
    assert "backend lava-fixed" in line and "decay" in line, line   # (the mapping's own words follow)
    assert "nothing was run" in line and "--backends numpy,brian2,lava" in line, line


# ---- C. every layer of an imported network, in units of v ---------------------------------------

def _two_layer_graph(path):
    """Dimensionless LIF graph: 12 hidden (random sparse weights from the 60x60 image) -> 6 outputs."""
    import nir

    rng = np.random.default_rng(0)
    f = lambda n, v: np.full(n, v, np.float32)  # noqa: E731
    w1 = (rng.uniform(0, 0.3, (12, 3600)) * (rng.random((12, 3600)) < 0.2)).astype(np.float32)
    w2 = (np.hstack([np.eye(6), np.eye(6)]) * 1.5).astype(np.float32)
    sh = np.array([1, 60, 60])
    lif = lambda n: nir.LIF(tau=f(n, 0.2), r=f(n, 1), v_leak=f(n, 0),  # noqa: E731
                            v_threshold=f(n, 1), v_reset=f(n, 0))
    g = nir.NIRGraph(nodes={"in": nir.Input(input_type={"input": sh}),
                            "flat": nir.Flatten(input_type={"input": sh}, start_dim=0),
                            "fc1": nir.Affine(weight=w1, bias=f(12, 0)), "hid": lif(12),
                            "fc2": nir.Linear(weight=w2), "leg": lif(6),
                            "out": nir.Output(output_type={"output": np.array([6])})},
                     edges=[("in", "flat"), ("flat", "fc1"), ("fc1", "hid"), ("hid", "fc2"), ("fc2", "leg"),
                            ("leg", "out")],
                     metadata={"dt": 0.04}, type_check=False)
    nir.write(str(path), g)


def test_validate_shows_every_layer_of_an_imported_network(demo_recordings, tmp_path, capsys):
    _two_layer_graph(tmp_path / "g.nir")
    assert main(["import", str(tmp_path / "g.nir"), "--out", str(tmp_path / "m")]) == 0
    capsys.readouterr()
    out = tmp_path / "v"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(tmp_path / "m"), "--out", str(out),
               "--backends", "numpy,lava-fixed", "--no-loihi-check"])
    err = capsys.readouterr().err
    assert rc == 0 and not _errors(err), err              # the verdict's other outcome: they agree
    cv = json.loads((out / "crossval.json").read_text())
    md = (out / "crossval.md").read_text()
    pops = cv["network"]["populations"]
    for name, role, n in (("hid", "hidden", 12), ("leg", "output", 6)):
        head = f"population {name} ({role}, LIF, {n} neurons): numpy {pops[name]['spikes']['numpy']} spikes"
        fx = f"lava-fixed {pops[name]['spikes']['lava-fixed']} ("
        assert any(head in ln and fx in ln for ln in err.splitlines()), err
        assert head in md and fx in md, md
    assert "tables/crossval_layers.csv" in md and (out / "tables" / "crossval_layers.csv").is_file()
    assert "mV" not in err and "mV" not in md, err
    assert cv["verdict"]["agree"] and {(c["population"], c["target"]) for c in cv["verdict"]["checks"]} == \
        {(None, "within1"), ("hid", "within1")}
    assert "verdict: the backends agree" in err and "verdict: the backends agree" in md


def test_near_threshold_words_follow_the_unit_of_v():
    from neuromap.crossval.compare import compare
    from neuromap.report.crossval import disagreements_table, summary_lines

    a, b = _run([[5, 20]]), _run([[5, 30]])
    b.v[20, 0] = 0.9997                                     # b 3e-4 units of v under threshold 1 at a's spike
    res = compare({"numpy": a, "lava-fixed": b}, 0.04, v_thresh=1.0, v_unit=None)
    line = summary_lines(res)[0]
    assert "within 0.0005 units of v of threshold" in line and "mV" not in line, line   # was "0.5 mV"
    assert "0.0003 units of v below threshold" in disagreements_table(res)["silent run"].tolist()
    volts = compare({"numpy": a, "lava-fixed": b}, 0.04, v_thresh=-0.052)
    assert "within 0.5 mV of threshold" in summary_lines(volts)[0]
