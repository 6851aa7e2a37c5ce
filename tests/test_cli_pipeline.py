"""End to end through the command line: train + imitate on a short synthetic recording, and the
bad-input contract (exit 2, one `error:` line, nothing written). The commands run through
``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit code and stderr as the real
command gives them; a subprocess each cost an interpreter start and neuromap's imports)."""
import json

import numpy as np
import pandas as pd
import pytest
from nm_cli import run_main

from neuromap.cli import main


def test_train_converges_and_writes_the_contract(trained_model):
    t = json.loads((trained_model / "training.json").read_text())
    assert t["converged"] and 1 <= t["iterations_to_converge"] <= 10
    assert t["loops"] >= t["iterations_to_converge"]
    assert t["label_accuracy"] > 0.95
    # the movements against the refractory period (what a second spike of a leg's neuron means)
    tm = t["timing"]
    assert tm["refractory_s"] == pytest.approx(2.0) and tm["movements"] >= 6
    assert 0 < tm["longest_movement_s"] < 5 and 0 <= tm["movements_longer_than_refractory"] <= tm["movements"]
    with np.load(trained_model / "weights.npz") as z:
        assert z["w"].shape == (6, 3600) and (z["w"] >= 0).all() and (z["w"] > 0).any()
    model = (trained_model / "model.toml").read_text()
    for key in ("tau", "tau_ge", "v_rest", "v_exc", "v_thresh", "v_reset", "refractory", "dt", "omega",
                "alpha", "sigma", "beta", "roi", "and_block", "prior_means", "prior_widths"):
        assert f"\n{key} = " in model


def test_imitate_reproduces_the_recut_tripod(tripod_run):
    out = tripod_run   # `imitate TRIPOD --model MODEL --out RUN` in this process (conftest.py), exit 0
    for name in ("spikes.csv", "input_spikes.npz", "summary.json", "activity.npz", "student.csv", "gait.png"):
        assert (out / name).is_file(), name
    spikes = pd.read_csv(out / "spikes.csv")
    assert list(spikes.columns) == ["step", "time_s", "neuron"] and spikes.neuron.between(1, 6).all()
    with np.load(out / "input_spikes.npz") as z:
        s = z["s"]
    assert s.dtype == bool and s.shape[1] == 3600
    g = json.loads((out / "summary.json").read_text())["gait"]
    assert g["hit_rate"] >= 0.98 and g["false_rate"] <= 0.02
    # the tripod pairs fire together: neurons {1,3,5} then {2,4,6}
    first = spikes[spikes.step < spikes.step.min() + 10].neuron.tolist()
    assert sorted(first) in ([1, 3, 5], [2, 4, 6])


def run_cli(*args):
    return run_main(*args)


def assert_user_error(res, fragment):
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and fragment in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_bad_input_to_train_and_imitate(tmp_path, demo_recordings, trained_model):
    out = tmp_path / "out"
    assert_user_error(run_cli("train", tmp_path / "missing.npz", "--out", out), "no such file")
    empty = tmp_path / "empty.npz"
    np.savez(empty, t=np.zeros(0, np.int64), x=np.zeros(0, np.uint16), y=np.zeros(0, np.uint16), p=np.zeros(0, np.int8))
    assert_user_error(run_cli("train", empty, "--out", out), "no events")
    assert_user_error(run_cli("train", demo_recordings["train"], "--out", out, "--roi", "1000,500,600,600"), "outside")
    bad_model = tmp_path / "badmodel"
    bad_model.mkdir()
    (bad_model / "model.toml").write_text((trained_model / "model.toml").read_text())
    np.savez(bad_model / "weights.npz", w=np.zeros((6, 100)))
    assert_user_error(run_cli("imitate", demo_recordings["tripod"], "--model", bad_model, "--out", out), "shape")
    (bad_model / "weights.npz").write_bytes(b"PK\x03\x04 corrupt")
    assert_user_error(run_cli("imitate", demo_recordings["tripod"], "--model", bad_model, "--out", out), "weights")
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging left behind


def test_failed_imitate_leaves_an_existing_run_dir_as_it_was(tmp_path, demo_recordings, trained_model):
    out = tmp_path / "run"
    out.mkdir()
    (out / "spikes.csv").write_text("old\n")
    res = run_cli("imitate", demo_recordings["tripod"], "--model", trained_model, "--out", out, "--roi", "0,0,10,10")
    assert res.returncode == 2
    assert [p.name for p in out.iterdir()] == ["spikes.csv"] and (out / "spikes.csv").read_text() == "old\n"


def test_unbuilt_or_unknown_backend_is_a_clear_error(tmp_path, demo_recordings):
    assert_user_error(run_cli("train", demo_recordings["train"], "--out", tmp_path / "o", "--backend", "gpu"),
                      "invalid choice")


def test_energy_report_command_end_to_end(tripod_run, tmp_path):
    run_dir = tripod_run   # the imitate run of test_imitate_reproduces_the_recut_tripod (conftest.py)
    out = tmp_path / "report"
    assert main(["report", str(run_dir), "--out", str(out)]) == 0
    html = (out / "energy_report.html").read_text()
    assert "data:image/png;base64," in html and "loihi1" in html        # self-contained, every profile
    claims = pd.read_csv(out / "tables" / "energy_claims.csv")
    assert {"paper-unit-prices", "loihi1"} <= set(claims.profile) and claims.verdict.notna().all()
    assert_user_error(run_cli("report", tmp_path, "--out", tmp_path / "r2"), "without counters")
    assert not (tmp_path / "r2").exists()
