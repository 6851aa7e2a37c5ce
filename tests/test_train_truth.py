"""Training that tells the truth (issue 10): label reports, --labels truth, non-convergence as a
failure (exit 4), bad training recordings refused (exit 2, one error line, nothing in --out), the
issue's own timing (pause 0.1 s, cycle 1.8 s), and a handful of random robots end to end.

The commands run through ``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit code and
stderr as the real command gives them); a subprocess each cost an interpreter start and
neuromap's imports."""
import json

import pytest
from nm_cli import run_main

from neuromap.events.synth.population import scaled
from neuromap.events.synth.robot import Robot, load_robot, render_robot
from neuromap.events.synth import save

SMALL = Robot(name="small", geometry=scaled(load_robot("default").geometry, 0.4), sensor=(346, 260), noise_hz=0.2)


def run_cli(*args):
    return run_main(*args)


def assert_refused(res, *fragments):
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    assert all(f in lines[0] for f in fragments), lines[0]
    assert "Traceback" not in res.stderr


@pytest.fixture(scope="module")
def small_train(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    rec, truth = render_robot(SMALL, "train", 1, 5)
    return save(rec, truth, d / "train.npz")[0]


def test_training_json_reports_labels_per_leg_and_the_confusion_matrix(small_train, tmp_path):
    out = tmp_path / "m"
    res = run_cli("train", small_train, "--out", out, "--roi", "auto", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "per leg" in res.stderr and "6/6 movements" in res.stderr
    t = json.loads((out / "training.json").read_text())
    lab = t["labels"]
    assert lab["source"] == "estimator: clusters" and lab["movement_accuracy"] == 1.0
    assert [d["movements"] for d in lab["per_leg"]] == [1] * 6
    assert all(d["confidence"] >= 0.9 for d in lab["per_leg"])
    conf = lab["confusion"]["lit_frames"]
    assert sum(conf[i][i + 1] for i in range(6)) == sum(map(sum, conf[:6]))       # all on the diagonal
    assert t["pooling"]["and_block"] == 4 and t["pooling"]["roi"][2:] == [240, 240]   # I10 60x60 on 346x260


def test_labels_from_the_ground_truth(small_train, tmp_path):
    out = tmp_path / "m"
    res = run_cli("train", small_train, "--out", out, "--roi", "auto", "--quiet", "--labels", "truth")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "training.json").read_text())["labels"]["source"] == "truth"


def test_unconverged_training_fails_with_exit_4_and_keeps_nothing_unless_asked(small_train, tmp_path):
    from neuromap.data import data_file
    weak = tmp_path / "weak.toml"        # learning far too slow to fire any neuron in two passes
    weak.write_text(data_file("models", "hexapod_gait").read_text().replace("omega = 1.5 ", "omega = 0.001 "))
    out = tmp_path / "m"
    args = ("train", small_train, "--out", out, "--roi", "auto", "--quiet", "--max-loops", "2", "--config", weak)
    res = run_cli(*args)
    assert res.returncode == 4 and "error: training did not converge in 2 loops" in res.stderr, res.stderr
    assert not out.exists()
    res = run_cli(*args, "--allow-unconverged")
    assert res.returncode == 4 and (out / "weights.npz").is_file()
    assert json.loads((out / "training.json").read_text())["converged"] is False


@pytest.mark.parametrize("gait,fragments", [
    ("1,4|2|3|5|6", ("one leg at a time",)),
    ("1|2|3|4|5", ("fewer than", "every leg")),
])
def test_bad_training_recordings_are_refused(tmp_path, gait, fragments):
    rec, truth = render_robot(SMALL, gait, 2, 1)
    path = save(rec, truth, tmp_path / "bad.npz")[0]
    out = tmp_path / "m"
    assert_refused(run_cli("train", path, "--out", out, "--roi", "auto", "--quiet"), *fragments)
    assert not out.exists()


def test_a_leg_that_never_lights_i10_is_refused(tmp_path):
    """Population seed 15 (an 84 px robot on a DAVIS346, Andpool 4x4) as it was rendered before
    issue 10's tread fix (every robot's leg k with tread seed k): under the paper's strict AND
    (hexapod_gait_paper, and_fraction 1) leg 5 moves but its feet never fill a block, so the
    estimator sees five legs, one of them in two places: refused. The default model's k-of-b^2
    Andpool (15 of 16 pixels) trains the same recording (measured: converged at loop 3)."""
    import tomli_w

    from neuromap.events.synth.population import draw_robot
    from neuromap.events.synth.robot import robot_to_toml_dict

    robot = robot_to_toml_dict(draw_robot(15))
    robot["legs"]["tread_seeds"] = [1, 2, 3, 4, 5, 6]
    (tmp_path / "r15.toml").write_text(tomli_w.dumps(robot))
    rec = tmp_path / "small.npz"
    assert run_cli("synth", rec, "--robot", tmp_path / "r15.toml", "--seed", "15", "--gait", "train",
                   "--loops", "1").returncode == 0
    out = tmp_path / "m"
    assert_refused(run_cli("train", rec, "--out", out, "--roi", "auto", "--quiet", "--config", "hexapod_gait_paper"),
                   "fewer than one movement of some leg", "never lit I10", "--labels truth")
    assert not out.exists()
    res = run_cli("train", rec, "--out", out, "--roi", "auto", "--quiet")
    assert res.returncode == 0, res.stderr


def test_a_recording_without_leg_movement_is_refused(tmp_path):
    import numpy as np

    from neuromap.events import EVENT_DTYPE
    rng = np.random.default_rng(0)
    n = 200_000
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 8_000_000, n))
    ev["x"], ev["y"], ev["p"] = rng.integers(0, 346, n), rng.integers(0, 260, n), rng.choice([-1, 1], n)
    path = tmp_path / "still.npz"
    np.savez(path, t=ev["t"], x=ev["x"], y=ev["y"], p=ev["p"], sensor_size=np.array([346, 260]))
    out = tmp_path / "m"
    assert_refused(run_cli("train", path, "--out", out, "--roi", "auto", "--quiet"), "no leg movement")
    assert not out.exists()


def test_the_issues_timing_trains_and_imitates(tmp_path, capsys):
    """Issue 10's repro (pause 0.1 s, cycle 1.8 s, 0.5 Hz noise), one loop instead of three; the
    commands through ``neuromap.cli.main`` in this process (the exit-code contract is the same; a
    subprocess each cost an interpreter start and neuromap's imports eight times). The recordings
    are written as uncompressed HDF5, as the demo writes its own (the claim is the timing, not the
    file format; npz's deflate cost ~7 s for each of these four 8 M-event files on one core)."""
    from neuromap.cli import main

    def cli(*args):
        rc = main([str(a) for a in args])
        assert rc == 0, (args[0], rc, capsys.readouterr().err[-2000:])

    rec = tmp_path / "own.h5"
    cli("synth", rec, "--gait", "train", "--pause", "0.1", "--cycle", "1.8", "--noise-hz", "0.5")
    cli("train", rec, "--roi", "auto", "--out", tmp_path / "m", "--quiet")
    for gait in ("tripod", "wave", "ripple"):
        g = tmp_path / f"{gait}.h5"
        cli("synth", g, "--gait", gait, "--recut-from", rec)
        cli("imitate", g, "--model", tmp_path / "m", "--out", tmp_path / f"run_{gait}")
        s = json.loads((tmp_path / f"run_{gait}" / "summary.json").read_text())["gait"]
        assert s["hit_rate"] >= 0.98 and s["false_rate"] <= 0.02, (gait, s)


def test_paper_regime_model_takes_about_ten_loops_with_a_gradual_rise(demo_recordings, tmp_path):
    """models/hexapod_gait_paper.toml: the paper's tau_ge and slow learning (issue 10 item 5)."""
    out = tmp_path / "m"
    res = run_cli("train", demo_recordings["train"], "--out", out, "--roi", "auto", "--quiet",
                  "--config", "hexapod_gait_paper")
    assert res.returncode == 0, res.stderr
    t = json.loads((out / "training.json").read_text())
    assert 7 <= t["iterations_to_converge"] <= 13, t["iterations_to_converge"]
    hits = [p["hits"] for p in t["per_loop"]]
    assert hits[0] == 0 and len(set(hits)) >= 3          # gradual: several levels before all 6
    assert t["per_loop"][-1]["false_spikes"] == 0


def test_claims_table_judges_about_ten_loops_strictly():
    import pandas as pd

    from neuromap.report.demo import _ten_loops_verdict
    assert _ten_loops_verdict(pd.Series([1, 1]), None).startswith("differs: faster")
    assert _ten_loops_verdict(pd.Series([9, 11]), None) == "holds"
    assert _ten_loops_verdict(pd.Series([1.0, float("nan")]), None).startswith("fails")
    v = _ten_loops_verdict(pd.Series([1]), {"iterations_to_converge": 10})
    assert v.startswith("differs") and "paper-regime model converges at loop 10 (within 7-13: holds)" in v


def test_report_population_section_reads_the_benchmark_results(tmp_path):
    import pandas as pd

    from neuromap.report.demo import _population_section
    from neuromap.report.page import Report
    from neuromap.workflows.population import summarise
    pop = tmp_path / "population"
    pop.mkdir()
    rows = [{"seed": 0, "label_movement_accuracy": 1.0, "loops_to_converge": 1, "failure": "",
             **{f"{g}_hit_rate": 1.0 for g in ("tripod", "wave", "ripple")},
             **{f"{g}_false_rate": 0.0 for g in ("tripod", "wave", "ripple")}},
            {"seed": 1, "label_movement_accuracy": 0.5, "loops_to_converge": None, "failure": "labels: 50% right",
             **{f"{g}_hit_rate": 0.5 for g in ("tripod", "wave", "ripple")},
             **{f"{g}_false_rate": 0.3 for g in ("tripod", "wave", "ripple")}}]
    pd.DataFrame(rows).to_csv(pop / "robots.csv", index=False)
    summ = summarise(rows)
    summ.update(complete=True, planned=2, seeds_done=[0, 1], wall_s=1.0, workers=1)
    (pop / "summary.json").write_text(json.dumps(summ))
    assert summ["labels_fraction"] == 0.5 and not summ["labels_holds"]
    rep = Report("t", tmp_path)
    _population_section(rep, tmp_path)
    tables = {b[1]: b[2] for b in rep.blocks if b[0] == "t"}
    assert list(tables["population_targets"]["verdict"]) == ["FAILS"] * 5
    assert list(tables["population_failures"]["seed"]) == [1]
    rep.discard()
