"""Activity counters read from a hand-written run directory (neuromap.counters)."""
import json

import numpy as np
import pandas as pd
import pytest

from neuromap.energy.counters import collect, training_dir_of
from neuromap.rundir import input_spikes
from neuromap.errors import UserError
from nm_testdata import write_run


def small_run(tmp_path, name="run"):
    s = np.zeros((5, 4), dtype=bool)
    s[0, 0] = True
    s[2, [1, 3]] = True
    sp = np.zeros((5, 6), dtype=bool)
    sp[1, 1] = sp[2, 4] = sp[3, 0] = sp[3, 5] = True
    return write_run(tmp_path / name, s, [150, 20, 260, 0, 5], sp, movements=3, events=[200, 30, 300, 0, 7])


def test_counts_of_a_small_run(tmp_path):
    c = collect(small_run(tmp_path))
    t = c.totals()
    assert (c.phase, c.n_frames, c.n_neurons, c.n_inputs, c.n_blocks, c.block_inputs) == ("test", 5, 6, 4, 4, 100)
    assert t["frames"] == 5 and t["events"] == 537 and t["i0_lit"] == 435
    assert t["input_spikes"] == 3 and t["synaptic_ops"] == 18
    # active: frame 0 (input) 6, frame 1 (one spike) 1, frame 2 (input) 6, frame 3 (two spikes) 2, frame 4: 0
    assert c.per_frame["neuron_updates_active"].tolist() == [6, 1, 6, 2, 0]
    assert t["neuron_updates_active"] == 15 and t["neuron_updates_inactive"] == 15 and t["neuron_updates"] == 30
    assert t["output_spikes"] == 4
    assert t["andpool_input_toggles"] == 870 and t["andpool_block_evals"] == 20
    assert t["andpool_synaptic_ops"] == 435 and t["andpool_neuron_updates"] == 20
    assert t["synapse_updates"] == 0 and t["movements"] == 3 and t["gait_cycles"] == 0.5
    assert input_spikes(c.run_dir).shape == (5, 4)


def test_training_directory_tiles_one_pass(tmp_path):
    s = np.zeros((4, 4), dtype=bool)
    s[1, 2] = True
    sp = np.zeros((8, 6), dtype=bool)
    sp[6, 3] = True
    d = write_run(tmp_path / "model", s, [100, 100, 0, 3], sp, phase="train", loops=2, movements=2,
                  extra={"weight_updates": 5})
    c = collect(d)
    assert c.phase == "train" and c.n_frames == 8 and c.loops == 2
    assert c.per_frame["input_spikes"].tolist() == [0, 1, 0, 0] * 2
    assert c.per_frame["neuron_updates_active"].tolist() == [0, 6, 0, 0, 0, 6, 1, 0]
    assert c.total("synapse_updates") == 5 * 4 and c.total("weight_updates") == 5


def test_test_run_finds_its_training_dir(tmp_path):
    m = write_run(tmp_path / "model", np.zeros((2, 4), bool), [0, 0], np.zeros((2, 6), bool), phase="train")
    r = small_run(tmp_path)
    summ = json.loads((r / "summary.json").read_text())
    summ["model"] = str(m)
    (r / "summary.json").write_text(json.dumps(summ))
    assert training_dir_of(collect(r)) == m


@pytest.mark.parametrize("missing", ["summary.json", "activity.npz"])
def test_directory_without_counters(tmp_path, missing):
    d = small_run(tmp_path)
    (d / missing).unlink()
    with pytest.raises(UserError, match="run directory without counters"):
        collect(d)


def test_empty_directory_and_missing_directory(tmp_path):
    with pytest.raises(UserError, match="run directory without counters"):
        collect(tmp_path)
    with pytest.raises(UserError, match="not found"):
        collect(tmp_path / "nope")


def test_inconsistent_files_are_rejected(tmp_path):
    d = small_run(tmp_path)
    np.savez(d / "input_spikes.npz", s=np.zeros((5, 4), dtype=bool))
    with pytest.raises(UserError, match="input_spikes.npz"):
        collect(d)
    d = small_run(tmp_path, "b")
    np.savez(d / "activity.npz", events_per_frame=np.zeros(5, int), i0_lit_per_frame=np.zeros(5, int),
             i10_lit_per_frame=np.array([1, 0, 2, 0, 0]))
    with pytest.raises(UserError, match="fully lit block"):
        collect(d)
    d = small_run(tmp_path, "c")
    pd.DataFrame({"step": [9], "time_s": [0.36], "neuron": [1]}).to_csv(d / "spikes.csv", index=False)
    with pytest.raises(UserError, match="spike step outside"):
        collect(d)
    d = small_run(tmp_path, "d")
    summ = json.loads((d / "summary.json").read_text())
    summ["dt"] = -1
    (d / "summary.json").write_text(json.dumps(summ))
    with pytest.raises(UserError, match="'dt'"):
        collect(d)
