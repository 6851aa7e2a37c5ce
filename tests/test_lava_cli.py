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


def _errors(capsys):
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]


@pytest.mark.parametrize("backend", ["lava", "lava-fixed"])
def test_imitate_deadline(demo_recordings, trained_model, tmp_path, capsys, backend):
    out = tmp_path / "run"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backend", backend, "--deadline", "0.4"])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and "--deadline of 0.4 s" in err[0], err
    assert LR.last_run.outcome == "deadline"
    _no_leftovers(LR.last_run)


def test_train_deadline(demo_recordings, tmp_path, capsys):
    out = tmp_path / "model"
    rc = main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--backend", "lava",
               "--quiet", "--deadline", "0.4"])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and "--deadline of 0.4 s" in err[0], err
    _no_leftovers(LR.last_run)


def test_validate_deadline(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "cv"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backends", "numpy,lava", "--deadline", "0.4"])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert len(err) == 1 and "--deadline of 0.4 s" in err[0], err
    _no_leftovers(LR.last_run)


def test_deadline_must_be_positive(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backend", "lava", "--deadline", "0"])
    assert rc == 2 and not out.exists() and _errors(capsys) == ["error: --deadline must be a positive number of "
                                                                  "seconds, got 0"]


def test_validate_failed_backend_exit_code(demo_recordings, trained_model, tmp_path, capsys, monkeypatch):
    """A backend that raises: the others still run, then exit 3 with one error line per failure."""
    from neuromap.snn import lava_fixed, lava_float

    def boom(*a, **k):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(lava_float, "run", boom)
    monkeypatch.setattr(lava_fixed, "run", boom)
    out = tmp_path / "cv"
    rc = main(["validate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out),
               "--backends", "numpy,lava,lava-fixed", "--no-loihi-check"])
    err = _errors(capsys)
    assert rc == 3 and not out.exists()
    assert err == ["error: validate: backend lava failed: RuntimeError: simulated crash",
                   "error: validate: backend lava-fixed failed: RuntimeError: simulated crash"]
