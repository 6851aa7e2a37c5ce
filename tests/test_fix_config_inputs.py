"""Input validation of the model loader (neuromap.config) and of --roi (tester's defects 4, 10, 11,
14, 15): dt in whole microseconds, refractory periods of whole steps, square regions, the student's
limits, the and_block that auto_pool replaces, and Brian2's 'dt' resolution warning on graphs."""
from __future__ import annotations

import logging
import math
import warnings

import numpy as np
import pytest

from neuromap.cli import main
from neuromap.config import load_model, model_from_dict
from neuromap.data import data_file
from neuromap.errors import UserError

BASE = load_model().to_dict()


def _model(**kw):
    return model_from_dict({**BASE, **kw}, "cfg/x.toml")


@pytest.fixture(scope="module")
def tiny_recording(tmp_path_factory):
    """A few events on the paper's 1280x800 sensor: enough for a command to get past its arguments."""
    from neuromap.events import Recording, make_events
    from neuromap.events.io import write_recording

    n = 400
    rng = np.random.default_rng(0)
    ev = make_events(np.sort(rng.integers(0, 2_000_000, n)), rng.integers(300, 900, n), rng.integers(100, 700, n),
                     np.ones(n, np.int8))
    path = tmp_path_factory.mktemp("rec") / "tiny.npz"
    write_recording(Recording(ev, (1280, 800)), path)
    return path


def _one_error(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "Traceback" not in err[0]
    return err[0]


# ---- defect 4: dt must be a whole number of microseconds (the frame window) ----------------------

@pytest.mark.parametrize("dt", [1e-7, 4e-7, 0.0400005])
def test_dt_that_is_no_whole_number_of_microseconds_is_refused(dt):
    with pytest.raises(UserError, match=r"cfg/x.toml: dt = .* s is not a whole number of microseconds"):
        _model(dt=dt)


@pytest.mark.parametrize("dt", [1e-6, 0.04, 0.02, float(np.float32(0.04))])
def test_dt_in_whole_microseconds_loads_and_the_frame_window_is_dt(dt):
    cfg = _model(dt=dt)
    assert round(cfg.dt * 1e6) * 1e-6 == pytest.approx(cfg.dt, rel=1e-6)


def test_train_with_a_tiny_dt_is_one_error_line(tiny_recording, tmp_path, capsys):
    text = data_file("models", "hexapod_gait").read_text().replace("\ndt = 0.04 ", "\ndt = 1e-7 ")
    (tmp_path / "x_dt.toml").write_text(text)
    rc = main(["train", str(tiny_recording), "--out", str(tmp_path / "m"), "--config", str(tmp_path / "x_dt.toml"),
               "--quiet"])
    line = _one_error(capsys)
    assert rc == 2 and "dt = 1e-07 s is not a whole number of microseconds" in line and "1e-06 s" in line, line
    assert not (tmp_path / "m").exists()


# ---- defect 10: refractory periods of whole steps ------------------------------------------------

@pytest.mark.parametrize("ref,nearest", [(0.5, "give 0.48 s (12 steps) or 0.52 s (13 steps)"),
                                         (0.02, "give 0 s (0 steps) or 0.04 s (1 step)"),
                                         (2.01, "give 2 s (50 steps) or 2.04 s (51 steps)")])
def test_refractory_of_no_whole_steps_is_refused_with_the_nearest_values(ref, nearest):
    with pytest.raises(UserError) as exc:
        _model(refractory=ref)
    msg = str(exc.value)
    assert f"refractory = {ref:g} s is not a whole number of steps of dt = 0.04 s" in msg and nearest in msg, msg


def test_shipped_and_test_models_keep_loading():
    for name in ("hexapod_gait", "hexapod_gait_paper"):
        assert load_model(name).refractory_steps == 50
    cfg = load_model()
    for ref, steps in ((0.0, 0), (0.12, 3), (0.4, 10), (3.0, 75), (63 * 0.04, 63)):
        assert cfg.replace(refractory=ref).refractory_steps == steps
    assert cfg.replace(dt=0.02).refractory_steps == 100
    assert _model(dt=float(np.float32(0.04))).refractory_steps == 50     # a float32 dt (NIR files)
    # an imported graph's model: its refractory periods are the nodes', the key is not used
    # an imported graph's model carries its output population's period in whole steps (neuromap.nir.model)
    assert model_from_dict({**BASE, "name": "nir:hexapod_gait", "dt": 10.0, "tau": 100.0, "tau_ge": 100.0,
                            "refractory": 0.0}).dt == 10.0


# ---- defect 11: a region of interest must be square ---------------------------------------------

def test_a_non_square_roi_is_refused_in_the_model_and_on_the_command_line():
    from neuromap.frames.roi import roi_from_arg

    with pytest.raises(UserError, match=r"roi \[340, 100, 600, 500\]: 600x500 is not square"):
        _model(roi=[340, 100, 600, 500])
    with pytest.raises(UserError, match=r"--roi 340,100,600,500: 600x500 is not square"):
        roi_from_arg("340,100,600,500", 10)
    assert roi_from_arg("340,100,600,600", 10) == (340, 100, 600, 600)
    assert roi_from_arg("auto", 10) == "auto" and roi_from_arg(None, 10) is None


@pytest.mark.parametrize("roi", ["340,100,600,500", "340,100,500,600"])
def test_train_with_a_non_square_roi_is_one_clear_error(roi, tiny_recording, tmp_path, capsys):
    rc = main(["train", str(tiny_recording), "--out", str(tmp_path / "m"), "--roi", roi, "--quiet"])
    line = _one_error(capsys)
    assert rc == 2 and "is not square" in line and "expects" not in line, line


# ---- defect 14: an and_block that auto_pool replaces is said ---------------------------------------

def _warnings_of(fn):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        fn()
    return [str(w.message) for w in got if issubclass(w.category, UserWarning)]


def test_an_explicit_and_block_under_auto_pool_gets_one_warning(tmp_path):
    text = data_file("models", "hexapod_gait").read_text()
    text = text.replace("\nand_block = 10 ", "\nand_block = 5 ").replace("\nbody_and_block = 2 ", "\nbody_and_block = 1 ")
    (tmp_path / "b5.toml").write_text(text)
    got = _warnings_of(lambda: load_model(tmp_path / "b5.toml"))
    assert len(got) == 1 and "and_block = 5 is not used" in got[0] and "auto_pool = false" in got[0], got
    assert load_model(tmp_path / "b5.toml").and_block == 5
    # no warning where the value is used, or is the paper's block auto_pool starts from
    (tmp_path / "b5off.toml").write_text(text.replace("\nauto_pool = true ", "\nauto_pool = false "))
    assert _warnings_of(lambda: load_model(tmp_path / "b5off.toml")) == []
    assert _warnings_of(lambda: _model(and_block=5, body_and_block=1, roi=[0, 0, 600, 600])) == []
    for name in ("hexapod_gait", "hexapod_gait_paper"):
        assert _warnings_of(lambda: load_model(name)) == []


# ---- defect 15: the student's limits; Brian2's warning on graphs ---------------------------------------

@pytest.mark.parametrize("key,value", [("cpg_cycle", 1e-9), ("cpg_cycle", 0.05), ("cpg_cycle", 1e6),
                                       ("hip_amplitude", 1e6), ("hip_amplitude", 0.0), ("hip_amplitude", -0.4),
                                       ("lift_amplitude", 2.0), ("lift_amplitude", 0.0)])
def test_student_values_out_of_their_limits_are_refused(key, value):
    with pytest.raises(UserError, match=rf"cfg/x.toml: {key} = .* is outside"):
        _model(**{key: value})


def test_student_values_at_their_limits_load():
    cfg = _model(cpg_cycle=0.1, hip_amplitude=math.pi / 2, lift_amplitude=math.pi / 2)
    assert _model(cpg_cycle=60.0).cpg_cycle == 60.0 and cfg.hip_amplitude == math.pi / 2


def test_brian2_graph_run_has_no_dt_resolution_warning():
    """A CubaLIF population with reset_current and a refractory period (the imported hidden layers'
    synapses use timestep(t - lastspike_post, dt)) used to make Brian2 warn "'dt' is an internal
    variable of group 'syn0', but also exists in the run namespace" on every run."""
    from neuromap.snn import graph, graph_brian2
    from neuromap.snn.graph import Network, Population, Projection

    one = np.ones(2)
    pop = Population("n", "CubaLIF", 2, r=one * 2.0, tau_syn=one * 0.2, tau_mem=one * 0.4, v_leak=one * 0.0,
                     v_threshold=one * 0.5, v_reset=one * 0.0, w_in=one * 0.2, refractory_steps=3, reset_current=True)
    net = Network(0.04, 2, [pop], [Projection("input", "n", np.eye(2) * 1.5)], "n").validate()
    frames = np.zeros((20, 2), bool)
    frames[2:10, 0] = True
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    log = logging.getLogger("brian2")
    h = Keep(level=logging.WARNING)
    log.addHandler(h)
    try:
        run = graph_brian2.run(frames, net)
    finally:
        log.removeHandler(h)
    assert not [m for m in records if "internal variable" in m], records
    assert np.array_equal(run.spikes["n"], graph.run(frames, net).spikes["n"]) and run.spikes["n"].sum() >= 1
