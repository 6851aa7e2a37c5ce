"""Lava through the command line: --deadline, the Andpool inside the Lava network, training in
Lava (float and the learning engine), all on the short demo recordings (tests/conftest.py)."""
import json
import os

import numpy as np
import pytest

from nm_deps import require

require("lava", "lava-nc")

from neuromap.cli import main  # noqa: E402
from neuromap.lava_net import runner as LR  # noqa: E402


def _no_leftovers(info):
    """Nothing of the last supervised run is alive or left in /dev/shm."""
    assert info.pgid is not None
    assert LR.group_members(info.pgid) == []
    assert [n for n in info.shm_created if os.path.exists(f"/dev/shm/{n}")] == []


# A deadline no Lava run can meet on any machine (a supervised child and its workers take over
# 0.1 s to start): these tests check the command line's contract (exit 3, one error line, nothing
# written, nothing left behind); a run stopped in the middle is tests/test_lava_runner.py's
# stalled network. 0.4 s had been chosen to land mid-run, and a quiet CI machine finished the
# 200-frame tripod through numpy and Lava inside it (validate exited 0).
DEADLINE = "0.02"


def _errors(capsys):
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]


@pytest.mark.parametrize("backend", ["lava", "lava-fixed"])
def test_imitate_deadline(demo_recordings, trained_model, tmp_path, capsys, backend):
    out = tmp_path / "run"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backend", backend, "--deadline", DEADLINE])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and f"--deadline of {DEADLINE} s" in err[0], err
    assert LR.last_run.outcome == "deadline"
    _no_leftovers(LR.last_run)


def test_train_deadline(demo_recordings, tmp_path, capsys):
    out = tmp_path / "model"
    rc = main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--backend", "lava",
               "--quiet", "--deadline", DEADLINE])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and f"--deadline of {DEADLINE} s" in err[0], err
    _no_leftovers(LR.last_run)


def test_validate_deadline(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "cv"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backends", "numpy,lava", "--deadline", DEADLINE])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and f"--deadline of {DEADLINE} s" in err[0], err
    _no_leftovers(LR.last_run)


def test_deadline_must_be_positive(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backend", "lava", "--deadline", "0"])
    assert rc == 2 and not out.exists() and _errors(capsys) == ["error: --deadline must be a positive number of "
                                                                  "seconds, got 0"]


def test_validate_failed_backend_exit_code(demo_recordings, trained_model, tmp_path, capsys, monkeypatch):
    """A backend that raises: the others still run, then exit 3 with one error line per failure."""
    from neuromap.snn import lava_fixed, lava_float, lava_pipeline

    def boom(*a, **k):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(lava_float, "run", boom)  # --andpool host
    monkeypatch.setattr(lava_fixed, "run", boom)
    monkeypatch.setattr(lava_pipeline.LavaPipeline, "run", boom)  # Andpool in Lava (default)
    out = tmp_path / "cv"
    for extra in ([], ["--andpool", "host"]):
        rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
                   "--backends", "numpy,lava,lava-fixed", "--no-loihi-check"] + extra)
        err = _errors(capsys)
        assert rc == 3 and not out.exists()
        assert err == ["error: validate: backend lava failed: RuntimeError: simulated crash",
                       "error: validate: backend lava-fixed failed: RuntimeError: simulated crash"]


@pytest.fixture(scope="module")
def numpy_tripod(demo_recordings, trained_model, tmp_path_factory):
    ref = tmp_path_factory.mktemp("np-tripod") / "run"
    assert main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(ref)]) == 0
    return ref


@pytest.mark.parametrize("backend,andpool", [("lava", None), ("lava", "neurons"), ("lava-fixed", "logic")])
def test_imitate_andpool_in_lava(demo_recordings, trained_model, numpy_tripod, tmp_path, backend, andpool):
    """The demo's tripod through one Lava network from events to spikes: the summary says which
    Andpool ran and how many Lava processes; spikes identical to numpy's (lava) / within the fixed
    mapping's tolerance (lava-fixed: same hits)."""
    tri = str(demo_recordings["tripod"])
    ref = numpy_tripod
    out = tmp_path / "lava"
    args = ["imitate", tri, "--model", str(trained_model), "--out", str(out), "--backend", backend]
    if andpool:
        args += ["--andpool", andpool]
    assert main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    r = json.loads((ref / "summary.json").read_text())
    a = s["andpool"]
    assert a["form"] == (andpool or "logic") and a["ran_in"] == "lava" and a["i10_equal_host"] is True
    # source, Andpool (1 process, or unpack + Sparse + LIF + a sink for its spikes), the SNN (lava:
    # synapses and neurons in one DenseCondLIF; lava-fixed: Dense and RefractoryLIF); the logic
    # Andpool and the neurons record their own outputs (no recorder process)
    snn = 1 if backend == "lava" else 2
    assert a["lava_processes"] == (2 if a["form"] == "logic" else 5) + snn, a["processes"]
    assert ("DenseCondLIF" in a["processes"]) == (backend == "lava")
    assert "PackedFrameSource" in a["processes"]
    assert ("AndPool" in a["processes"]) == (a["form"] == "logic")
    assert r["andpool"] == {"form": "host", "ran_in": "host (numpy, neuromap.pooling)"}
    with np.load(out / "input_spikes.npz") as z1, np.load(ref / "input_spikes.npz") as z2:
        assert np.array_equal(z1["s"], z2["s"])
    import pandas as pd

    got, exp = pd.read_csv(out / "spikes.csv"), pd.read_csv(ref / "spikes.csv")
    assert len(exp) >= 10
    if backend == "lava":
        assert got[["step", "neuron"]].values.tolist() == exp[["step", "neuron"]].values.tolist()
    assert s["gait"]["hits"] == r["gait"]["hits"] and s["gait"]["false_spikes"] == r["gait"]["false_spikes"]


def test_andpool_needs_lava(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--andpool", "logic"])
    assert rc == 2 and not out.exists()
    assert _errors(capsys) == ["error: --andpool logic runs the Andpool in Lava: it needs --backend lava or lava-fixed"]


@pytest.fixture(scope="module")
def numpy_model(demo_recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("np") / "m"
    assert main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--quiet"]) == 0
    return out


@pytest.mark.parametrize("backend", ["lava", "lava-fixed"])
def test_train_in_lava(demo_recordings, numpy_model, tmp_path, backend):
    """`train --backend lava|lava-fixed` end to end, Andpool and learning in one Lava network:
    float weights identical to numpy's; fixed (Lava's learning engine) converges in the same loop
    with the same gait; the learning counters come from the Lava run and equal the host's count."""
    out = tmp_path / "m"
    assert main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--backend", backend,
                 "--quiet"]) == 0
    t, tn = (json.loads((d / "training.json").read_text()) for d in (out, numpy_model))
    s = json.loads((out / "summary.json").read_text())
    assert s["andpool"]["ran_in"] == "lava" and s["andpool"]["form"] == "logic" and s["andpool"]["i10_equal_host"]
    # float: every pass in one network (the host checks convergence between passes); fixed: one per pass
    assert s["andpool"]["lava_runs"] == (1 if backend == "lava" else t["loops"]) and t["loops"] >= 2
    assert s["weight_updates_counted_by"].startswith("lava")
    assert s["weight_updates"] == s["weight_updates_host"] > 0
    assert s["synapse_updates"] == s["weight_updates"] * s["n_inputs"]
    with np.load(out / "weights.npz") as z, np.load(numpy_model / "weights.npz") as zn:
        w, wn = z["w"], zn["w"]
    if backend == "lava":
        assert np.array_equal(w, wn)
        assert t["per_loop"] == tn["per_loop"]
    else:
        assert t["iterations_to_converge"] == tn["iterations_to_converge"] and t["loops"] == tn["loops"]
        assert [(p["hits"], p["false_spikes"]) for p in t["per_loop"]] == [(p["hits"], p["false_spikes"])
                                                                          for p in tn["per_loop"]]
        q = 5.0 / 255  # one 8-bit weight step (w_max / 255)
        assert np.abs(w - wn).max() <= 0.2 * wn.max() and np.abs(w - wn).mean() < q


@pytest.fixture(scope="module")
def random_robot(tmp_path_factory):
    """A randomized robot of the population (seed 17: DAVIS346, 346x260, auto Andpool block; its
    background noise lowered to 0.5 Hz to keep the test short), one training loop, trained with
    numpy (converges at loop 2)."""
    d = tmp_path_factory.mktemp("robot17")
    rec = d / "r17.npz"
    assert main(["synth", str(rec), "--robot", "random", "--seed", "17", "--noise-hz", "0.5"]) == 0
    assert main(["train", str(rec), "--out", str(d / "np"), "--roi", "auto", "--quiet"]) == 0
    return rec, d / "np"


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["lava", "lava-fixed"])
def test_train_in_lava_on_a_random_robot(random_robot, tmp_path, backend):
    """Issue 11 item 2 on a randomized robot: training in Lava (Andpool in Lava) converges in the
    same loop as numpy with the same per-loop gait scores; float weights identical to numpy's,
    fixed within the learning engine's 8-bit weight step on average."""
    rec, np_model = random_robot
    out = tmp_path / "m"
    assert main(["train", str(rec), "--out", str(out), "--roi", "auto", "--backend", backend, "--quiet"]) == 0
    t, tn = (json.loads((d / "training.json").read_text()) for d in (out, np_model))
    assert tn["iterations_to_converge"] is not None and tn["loops"] >= 2
    assert t["iterations_to_converge"] == tn["iterations_to_converge"] and t["loops"] == tn["loops"]
    assert [(p["hits"], p["false_spikes"]) for p in t["per_loop"]] == [(p["hits"], p["false_spikes"])
                                                                      for p in tn["per_loop"]]
    with np.load(out / "weights.npz") as z, np.load(np_model / "weights.npz") as zn:
        w, wn = z["w"], zn["w"]
    if backend == "lava":
        assert np.array_equal(w, wn) and t["per_loop"] == tn["per_loop"]
    else:
        assert np.abs(w - wn).mean() < 5.0 / 255 and np.abs(w - wn).max() <= 0.2 * wn.max()
