"""Training that tells the truth (issue 10): label reports, --labels truth, non-convergence as a
failure (exit 3), bad training recordings refused (exit 2, one error line, nothing in --out), the
issue's own timing (pause 0.1 s, cycle 1.8 s), and a handful of random robots end to end."""
import json
import subprocess
import sys

import pytest

from neuromap.events.synth.population import scaled
from neuromap.events.synth.robot import Robot, load_robot, render_robot
from neuromap.events.synth import save

SMALL = Robot(name="small", geometry=scaled(load_robot("default").geometry, 0.4), sensor=(346, 260), noise_hz=0.2)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "neuromap", *map(str, args)], capture_output=True, text=True)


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
    assert t["pooling"]["i10_shape"] == [60, 60] and t["pooling"]["and_block"] == 4   # 240 px ROI on 346x260


def test_labels_from_the_ground_truth(small_train, tmp_path):
    out = tmp_path / "m"
    res = run_cli("train", small_train, "--out", out, "--roi", "auto", "--quiet", "--labels", "truth")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "training.json").read_text())["labels"]["source"] == "truth"


def test_unconverged_training_fails_with_exit_3_and_keeps_nothing_unless_asked(small_train, tmp_path):
    from neuromap.data import data_file
    weak = tmp_path / "weak.toml"        # learning far too slow to fire any neuron in two passes
    weak.write_text(data_file("models", "hexapod_gait").read_text().replace("omega = 1.5 ", "omega = 0.001 "))
    out = tmp_path / "m"
    args = ("train", small_train, "--out", out, "--roi", "auto", "--quiet", "--max-loops", "2", "--config", weak)
    res = run_cli(*args)
    assert res.returncode == 3 and "error: training did not converge in 2 loops" in res.stderr, res.stderr
    assert not out.exists()
    res = run_cli(*args, "--allow-unconverged")
    assert res.returncode == 3 and (out / "weights.npz").is_file()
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


def test_the_issues_timing_trains_and_imitates(tmp_path):
    """Issue 10's repro (pause 0.1 s, cycle 1.8 s, 0.5 Hz noise), one loop instead of three."""
    rec = tmp_path / "own.npz"
    assert run_cli("synth", rec, "--gait", "train", "--pause", "0.1", "--cycle", "1.8", "--noise-hz", "0.5").returncode == 0
    res = run_cli("train", rec, "--roi", "auto", "--out", tmp_path / "m", "--quiet")
    assert res.returncode == 0, res.stderr
    for gait in ("tripod", "wave", "ripple"):
        g = tmp_path / f"{gait}.npz"
        assert run_cli("synth", g, "--gait", gait, "--recut-from", rec).returncode == 0
        r = run_cli("imitate", g, "--model", tmp_path / "m", "--out", tmp_path / f"run_{gait}")
        assert r.returncode == 0, r.stderr
        s = json.loads((tmp_path / f"run_{gait}" / "summary.json").read_text())["gait"]
        assert s["hit_rate"] >= 0.98 and s["false_rate"] <= 0.02, (gait, s)
