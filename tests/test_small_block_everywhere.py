"""Issue 10 item 3, "everywhere the pipeline goes": a robot on a small sensor gets an auto ROI and
an Andpool block b != 10 (population seed 17: DAVIS346, 346x260, b = 4, ROI 240x240, I10 still
60x60), and numpy, Brian2 and Lava (fixed point, Andpool as Lava neurons) imitate it with the same
output spikes, and the energy counters price b x b blocks over that ROI."""
import json

import pytest

from nm_deps import require

require("lava", "lava-nc")
require("brian2", "brian2")

from neuromap.cli import main  # noqa: E402


@pytest.fixture(scope="module")
def small_robot(tmp_path_factory):
    d = tmp_path_factory.mktemp("robot17")
    rec = d / "r.npz"
    assert main(["synth", str(rec), "--robot", "random", "--seed", "17", "--noise-hz", "0.3", "--loops", "1"]) == 0
    assert main(["train", str(rec), "--out", str(d / "m"), "--roi", "auto", "--quiet"]) == 0
    assert main(["synth", str(d / "t.npz"), "--gait", "tripod", "--recut-from", str(rec)]) == 0
    return d


@pytest.mark.slow
@pytest.mark.lava
def test_brian2_lava_and_energy_at_an_andpool_block_of_4(small_robot, tmp_path):
    d = small_robot
    model = json.loads((d / "m" / "training.json").read_text())
    spikes = {}
    for backend, extra in (("numpy", []), ("brian2", []), ("lava-fixed", ["--andpool", "neurons"])):
        out = tmp_path / f"run_{backend}"
        assert main(["imitate", str(d / "t.npz"), "--model", str(d / "m"), "--out", str(out),
                     "--backend", backend, *extra]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["and_block"] == 4 and s["roi"][2:] == [240, 240], (backend, s["and_block"], s["roi"])
        assert s["gait"]["hits"] == 6 and s["gait"]["false_spikes"] == 0, (backend, s["gait"])
        spikes[backend] = (out / "spikes.csv").read_text()
    assert spikes["brian2"] == spikes["numpy"] == spikes["lava-fixed"]
    e = tmp_path / "e"
    assert main(["energy", str(tmp_path / "run_lava-fixed"), "--profile", "loihi1-andpool-neurons", "--out", str(e)]) == 0
    c = json.loads((e / "energy.json").read_text())["counters"]
    assert c["block_inputs"] == 16 and c["n_blocks"] == 3600 and c["roi"][2:] == [240, 240]
    t = c["totals"]
    assert t["andpool_block_evals"] == 3600 * t["frames"]
    assert model["iterations_to_converge"] is not None


def test_roi_auto_on_another_robot_records_the_block_it_used(small_robot, trained_model, demo_recordings, tmp_path):
    """``imitate --roi auto`` with a model trained on another robot: the Andpool block and ROI the
    new recording's auto ROI chose are what the run records (summary, roi_frames, the energy
    counts), not the model's; and a model's own ROI that does not fit that block is no error.
    (The default robot's model has b = 10 here, the small robot's b = 4.)"""
    import numpy as np

    d = small_robot
    cases = (("small_on_default", d / "m", demo_recordings["tripod"]),
             ("default_on_small", trained_model, d / "t.npz"))
    for name, model, rec in cases:
        out, e = tmp_path / name, tmp_path / f"{name}_energy"
        assert main(["imitate", str(rec), "--model", str(model), "--out", str(out), "--roi", "auto"]) == 0
        s = json.loads((out / "summary.json").read_text())
        b, roi = s["and_block"], s["roi"]
        assert roi[2] == roi[3] == 60 * b and s["and_threshold"] == int(np.ceil(0.9 * b * b - 1e-9)), (name, b, roi)
        assert b == (10 if name == "small_on_default" else 4), (name, b)
        assert main(["energy", str(out), "--profile", "loihi1", "--out", str(e)]) == 0
        c = json.loads((e / "energy.json").read_text())["counters"]
        assert c["block_inputs"] == b * b and c["roi"] == roi
