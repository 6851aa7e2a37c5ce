"""Model spec loading/validation, event validation, atomic outputs."""
import numpy as np
import pytest

from neuromap.config import load_model, model_from_dict
from neuromap.errors import UserError
from neuromap.events import Recording, make_events, validate_events
from neuromap.atomic import OutputDir, atomic_path


def test_shipped_model_loads_with_documented_choices():
    cfg = load_model("hexapod_gait")
    assert cfg.v_rest < cfg.v_thresh < cfg.v_exc
    assert cfg.body_and_block * cfg.body_or_block == cfg.and_block
    assert cfg.refractory_steps == 50 and cfg.n_inputs == 3600


def test_every_model_constant_has_a_comment():
    from neuromap.data import data_file

    for line in data_file("models", "hexapod_gait").read_text().splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert "#" in line, f"constant without a reason: {line}"


def test_trained_model_round_trips_through_toml(tmp_path):
    cfg = load_model().replace(roi=(10, 20, 600, 600))
    (tmp_path / "model.toml").write_text(cfg.to_toml())
    assert load_model(tmp_path) == cfg


@pytest.mark.parametrize("bad,msg", [({"v_thresh": -0.02}, "v_rest < v_thresh < v_exc"),
                                     ({"tau": -1.0}, "tau must be positive"),
                                     ({"body_or_block": 3}, "I10 grid"),
                                     ({"roi": [0, 0, 605, 600]}, "multiple"),
                                     ({"bogus": 1}, "unknown key"),
                                     ({"dt": "fast"}, "finite number"),
                                     ({"reset_conductance": 1}, "reset_conductance must be true or false"),
                                     # one output neuron per leg: the student, labels and scores read six
                                     ({"n_neurons": 3, "prior_means": [0.0] * 3, "prior_widths": [1.0] * 3},
                                      "n_neurons must be 6: each output neuron drives one leg"),
                                     ({"n_neurons": 12, "prior_means": [0.0] * 12, "prior_widths": [1.0] * 12},
                                      "n_neurons must be 6")])
def test_bad_model_values_are_refused(bad, msg):
    with pytest.raises(UserError, match=msg):
        model_from_dict({**load_model().to_dict(), **bad})


def test_and_fraction_shipped_values_and_threshold():
    from neuromap.pooling import and_threshold

    cfg, paper = load_model("hexapod_gait"), load_model("hexapod_gait_paper")
    assert cfg.and_fraction == 0.9 and cfg.and_threshold == 90 == and_threshold(10, 0.9)
    assert cfg.body_and_threshold == 4            # the 2x2 Andpool of I_body stays the AND at 0.9
    assert paper.and_fraction == 1.0 and paper.and_threshold == 100
    # a model file written before and_fraction existed was made with the paper's AND
    old = {k: v for k, v in cfg.to_dict().items() if k != "and_fraction"}
    assert model_from_dict(old).and_fraction == 1.0
    assert model_from_dict({**cfg.to_dict(), "and_fraction": 1}).and_fraction == 1.0


@pytest.mark.parametrize("f", [0.0, -0.5, 1.01, 2, "0.9", True])
def test_bad_and_fraction_is_refused(f):
    with pytest.raises(UserError, match="and_fraction"):
        model_from_dict({**load_model().to_dict(), "and_fraction": f})


@pytest.mark.parametrize("f", ["0.0", "1.5", "-0.1", "inf"])
def test_bad_and_fraction_from_the_command_line_is_one_error_line(tmp_path, f):
    # through neuromap.cli.main in this process (nm_cli.run_main: exit code and stderr as the real
    # command gives them; a subprocess each cost an interpreter start and neuromap's imports)
    from nm_cli import run_main

    from neuromap.data import data_file

    text = data_file("models", "hexapod_gait").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\nand_fraction = 0.9 ", f"\nand_fraction = {f} "))
    assert f"and_fraction = {f} " in bad.read_text()
    out = tmp_path / "out"
    res = run_main("train", tmp_path / "missing.npz", "--out", out, "--config", bad)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "and_fraction" in lines[0], res.stderr
    assert not out.exists()


def test_make_events_normalises_polarity_and_checks_lengths():
    ev = make_events([0, 1], [1, 2], [3, 4], [-1, 1])
    assert ev["p"].tolist() == [0, 1]
    with pytest.raises(UserError, match="different lengths"):
        make_events([0, 1], [1], [3, 4], [0, 1])
    with pytest.raises(UserError, match="integers"):
        make_events([0.5], [1], [3], [0])


@pytest.mark.parametrize("t,x,y,msg", [([5, 3], [0, 0], [0, 0], "decrease"),
                                       ([-1, 3], [0, 0], [0, 0], "negative"),
                                       ([0, 3], [0, 1280], [0, 0], "outside")])
def test_validate_events(t, x, y, msg):
    ev = np.zeros(2, dtype=make_events([], [], [], []).dtype)
    ev["t"], ev["x"], ev["y"] = t, x, y
    with pytest.raises(UserError, match=msg):
        validate_events(ev, (1280, 800))


def test_empty_recording_is_refused_when_asked():
    with pytest.raises(UserError, match="no events"):
        Recording(make_events([], [], [], [])).validate()


def test_output_dir_is_untouched_when_the_command_fails(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with OutputDir(out) as o:
            o.write_text("keep.txt", "new")
            o.write_text("extra.txt", "x")
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"] and (out / "keep.txt").read_text() == "old"


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    with pytest.raises(ValueError):
        with atomic_path(tmp_path / "a.npz") as p:
            p.write_text("half")
            raise ValueError
    assert list(tmp_path.iterdir()) == []


def test_event_copies_as_bytes_are_the_field_copies():
    """copy_events / concat_events / clone_events (16-byte records copied as bytes) give what numpy's
    field-by-field copies give, for contiguous, strided and empty arrays."""
    from neuromap.events import EVENT_DTYPE, clone_events, concat_events, copy_events

    rng = np.random.default_rng(0)
    a = np.zeros(1000, EVENT_DTYPE)
    a["t"], a["x"], a["y"], a["p"] = np.sort(rng.integers(0, 2 ** 40, 1000)), rng.integers(0, 65535, 1000), \
        rng.integers(0, 65535, 1000), rng.integers(0, 2, 1000)
    parts = [a[:10], a[10:10], a[10:700:3], a[700:]]
    np.testing.assert_array_equal(concat_events(parts), np.concatenate(parts))
    np.testing.assert_array_equal(clone_events(a[::7]), a[::7].copy())
    b = np.zeros(100, EVENT_DTYPE)
    copy_events(b[::2], a[:50])
    np.testing.assert_array_equal(b[::2], a[:50])
    assert not b["t"][1::2].any()
    assert concat_events([]).dtype == EVENT_DTYPE and clone_events(a[:0]).size == 0
