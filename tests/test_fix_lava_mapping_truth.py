"""The Lava mappings tell the truth about what they run.

1. lava-fixed refuses, up front, a model its CUBA mapping cannot run as the model (v_thresh 0.1 mV
   below v_exc: the CUBA form fired 12 spikes where numpy, brian2 and lava fired none), and
   ``export --check`` fails when the graph fires where the model does not (it read "0/0 spikes at
   the same step ... 12 NIR spikes" and exited 0); the shipped models are not refused.
2. Weights that lava-fixed's 8-bit rounding biases (w_min = 0.05: +17.7 % each) are a mapping
   note and a ``warning:`` line of train and imitate.
3. ``imitate --backend lava`` (float) runs models the fixed-point mapping cannot represent
   (tau_ge = 1000 s, w_max = 1e308), with the mapping marked unavailable; lava-fixed's refusal
   says the time constant is too long (or too short), not "dt/tau too large".
"""
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from nm_deps import require

require("lava", "lava-nc")
require("nir")

from neuromap.cli import main  # noqa: E402
from neuromap.config import load_model  # noqa: E402
from neuromap.errors import UserError  # noqa: E402
from neuromap.loihi import mapping as M  # noqa: E402
from neuromap.rundir import load_trained  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "hexapod_gait.toml"


def _errors(capsys):
    err = capsys.readouterr().err.splitlines()
    return [ln for ln in err if ln.startswith("error:")], [ln for ln in err if ln.startswith("warning:")]


def _variant(trained_model, tmp_path, name, key, value):
    """A copy of the trained model directory with one model.toml value replaced."""
    d = tmp_path / name
    shutil.copytree(trained_model, d)
    p = d / "model.toml"
    text, n = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", p.read_text())
    assert n == 1
    p.write_text(text)
    return d


def _config(tmp_path, key, value):
    p = tmp_path / f"{key}.toml"
    text, n = re.subn(rf"(?m)^{key} = \S+", f"{key} = {value}", MODEL.read_text())
    assert n == 1
    p.write_text(text)
    return p


# ---- 1. a CUBA form that does not fire like the model ----------------------------------------

def test_shipped_models_fire_alike_at_every_refractory_loihi1_holds():
    for name in ("hexapod_gait", "hexapod_gait_paper"):
        base = load_model(name)
        for n in (0, 1, 2, 3, 5, 10, 50, 63):
            cfg = base.replace(refractory=n * base.dt)
            m = M.map_model(cfg, None, firing_check=True)   # not refused
            rep = M.quantization_report(m, np.zeros((6, cfg.n_inputs)), cfg)["driving_force"]
            assert rep["fires_like_model"]
            gap = abs(rep["min_firing_drive_cuba"] / rep["min_firing_drive_reference"] - 1)
            assert gap <= 0.105 < rep["min_firing_drive_tolerance"], (name, n, gap)


def test_a_threshold_next_to_v_exc_is_refused_naming_both_drives():
    cfg = load_model().replace(v_thresh=-0.0301)
    with pytest.raises(UserError) as e:
        M.map_model(cfg, None, firing_check=True)
    msg = str(e.value)
    assert "16.9" in msg and "99.7" in msg and "shunting" in msg and "lava-fixed" in msg
    # described beside a float run, it is a note, not a refusal
    m = M.map_model(cfg, None, chip_limits=False)
    assert any("does not fire like the model" in n for n in m.notes)


def test_train_and_imitate_lava_fixed_refuse_it_up_front(demo_recordings, trained_model, tmp_path, capsys):
    cfg = _config(tmp_path, "v_thresh", "-0.0301")
    out = tmp_path / "m"
    rc = main(["train", str(demo_recordings["train"]), "--out", str(out), "--config", str(cfg),
               "--backend", "lava-fixed", "--quiet"])
    err, _ = _errors(capsys)
    assert rc == 2 and not out.exists() and len(err) == 1
    assert "16.9" in err[0] and "99.7" in err[0], err
    model = _variant(trained_model, tmp_path, "hithr", "v_thresh", "-0.0301")
    run = tmp_path / "r"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(model), "--out", str(run),
               "--backend", "lava-fixed"])
    err, _ = _errors(capsys)
    assert rc == 2 and not run.exists() and len(err) == 1
    assert "16.9" in err[0] and "99.7" in err[0] and "does not fire on" in err[0], err


def test_export_check_fails_where_the_graph_fires_and_the_model_does_not(demo_recordings, trained_model,
                                                                        tmp_path, capsys):
    model = _variant(trained_model, tmp_path, "hithr", "v_thresh", "-0.0301")
    net = tmp_path / "net.nir"
    rc = main(["export", str(model), "--format", "nir", "--out", str(net), "--check", str(demo_recordings["tripod"])])
    err, warn = _errors(capsys)
    assert rc == 2 and not net.exists() and len(err) == 1, err
    assert "conductance model 0 spikes" in err[0] and "fails the target" in err[0]
    assert any("do not fire like the model" in w for w in warn)


# ---- 2. biased weight rounding ----------------------------------------------------------------

def test_weights_near_w_min_are_a_note_and_a_warning(demo_recordings, trained_model, tmp_path, capsys):
    out = tmp_path / "wmin"
    rc = main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--quiet",
               "--config", str(_config(tmp_path, "w_min", "0.05")), "--allow-unconverged"])
    err, warn = _errors(capsys)
    assert rc in (0, 4) and out.is_dir()
    assert len([w for w in warn if "lava-fixed" in w and "+17.7%" in w and "0.05" in w]) == 1, warn
    run = tmp_path / "r"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(out), "--out", str(run),
               "--backend", "lava-fixed", "--andpool", "host"])
    _, warn = _errors(capsys)
    assert rc == 0 and any("lava-fixed" in w and "+17.7%" in w for w in warn), warn
    notes = json.loads((run / "summary.json").read_text())["mapping"]["quantization"]["notes"]
    assert any(n.startswith("weight rounding biases the drive") and "+17.7%" in n for n in notes), notes
    # a model trained with w_min = 0: no note
    cfg, w = load_trained(trained_model)
    assert M.weight_bias_note(M.map_model(cfg, w), w) is None


# ---- 3. float Lava needs no fixed-point mapping -----------------------------------------------

def test_float_lava_runs_what_the_fixed_point_mapping_cannot_hold(demo_recordings, trained_model, tmp_path, capsys):
    model = _variant(trained_model, tmp_path, "tauge", "tau_ge", "1000.0")
    run = tmp_path / "r"
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(model), "--out", str(run),
               "--backend", "lava", "--andpool", "host"])
    err, _ = _errors(capsys)
    assert rc == 0 and not err, err
    mp = json.loads((run / "summary.json").read_text())["mapping"]
    assert mp["available"] is False and "tau_ge = 1000 s is too long" in mp["reason"]
    # lava-fixed refuses it, up front, saying the time constant is too long (du = -1), not dt/tau too large
    rc = main(["imitate", str(demo_recordings["tripod"]), "--model", str(model), "--out", str(tmp_path / "f"),
               "--backend", "lava-fixed"])
    err, _ = _errors(capsys)
    assert rc == 2 and len(err) == 1 and "too long" in err[0] and "du = round(4096 dt/tau_ge) - 1 = -1" in err[0]
    assert "too large" not in err[0]


def test_decay_and_threshold_messages_and_the_float_description():
    from neuromap.snn import get_backend

    cfg = load_model()
    short = cfg.replace(tau=cfg.dt * 1.0001)       # dv = round(4096 dt/tau) = 4096
    with pytest.raises(UserError, match="tau = .* is too short for Loihi's 12-bit voltage decay"):
        M.map_model(short, None)
    huge = cfg.replace(w_max=1e308, omega=1e308)
    with pytest.raises(UserError, match="vth < 1"):
        M.map_model(huge, None)
    lava = get_backend("lava")
    for c in (short, huge, cfg.replace(tau_ge=1000.0)):
        d = lava.describe(c, np.zeros((6, c.n_inputs)))["mapping"]
        assert d["available"] is False and d["reason"]
    assert lava.describe(cfg, np.zeros((6, cfg.n_inputs)))["mapping"]["resources"]
