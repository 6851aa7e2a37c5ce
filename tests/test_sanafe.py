"""SANA-FE cross-check: the mapped network run on SANA-FE's Loihi model vs the loihi1-sanafe profile."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from nm_deps import require  # noqa: E402

require("sanafe", "SANA-FE (sanafe)")

from neuromap.energy.profile import load_profile  # noqa: E402
from neuromap.errors import UserError  # noqa: E402
from neuromap.energy.sanafe import sanafe_check  # noqa: E402


def write_run(d, s, i0_lit, spikes, *, dt=0.04, and_block=10, movements=None, extra=None):
    """A test-phase run directory as 'neuromap imitate' writes it."""
    d = Path(d)
    d.mkdir(parents=True, exist_ok=True)
    T, N = s.shape
    side = int(round(N ** 0.5))
    summ = {"backend": "numpy", "phase": "test", "dt": dt, "n_frames": T, "n_events": int(np.sum(i0_lit)),
            "roi": [0, 0, side * and_block, side * and_block], "and_block": and_block, "n_neurons": spikes.shape[1],
            "n_inputs": N, "movements": movements}
    summ.update(extra or {})
    (d / "summary.json").write_text(json.dumps(summ))
    np.savez(d / "activity.npz", events_per_frame=np.asarray(i0_lit), i0_lit_per_frame=np.asarray(i0_lit),
             i10_lit_per_frame=s.sum(axis=1))
    np.savez(d / "input_spikes.npz", s=s)
    st, nu = np.nonzero(spikes)
    pd.DataFrame({"step": st, "time_s": st * dt, "neuron": nu + 1}).to_csv(d / "spikes.csv", index=False)
    return d


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """24 frames, 6x6 I10: a few input spikes in bursts, spikes with and without input in their frame."""
    rng = np.random.default_rng(3)
    T, N = 24, 36
    s = np.zeros((T, N), dtype=bool)
    for k in (2, 3, 9, 15, 16, 23):
        s[k, rng.choice(N, size=rng.integers(1, 4), replace=False)] = True
    sp = np.zeros((T, 6), dtype=bool)
    sp[4, 0] = sp[10, 3] = sp[16, 1] = sp[16, 2] = sp[23, 5] = True   # 16 and 23: a frame with input
    return write_run(tmp_path_factory.mktemp("sanafe") / "run", s, 100 * s.sum(axis=1) + 7, sp, movements=4)


@pytest.fixture(scope="module")
def check(run):
    return sanafe_check(run)


def test_agrees_with_profile(run, check):
    r = check
    assert r.passed and r.spikes_match and r.hops_sanafe == r.hops_profile == 0
    assert abs(r.rel_diff_total) < 1e-9 and (r.table.rel_diff.abs() < 1e-9).all()
    comp = r.table.set_index("component").sanafe_j
    n_in = int(np.load(run / "input_spikes.npz")["s"].sum())
    assert comp["synapse"] == pytest.approx(n_in * 6 * 35.5e-12, rel=1e-9)   # SANA-FE's own count
    assert comp["network"] == pytest.approx(n_in * 111e-12, rel=1e-9)
    assert r.total_sanafe_j > 0 and "agree" in r.markdown()


def test_detects_a_wrong_price(run, check, tmp_path):
    text = Path(load_profile("loihi1-sanafe").path).read_text().replace("typical = 35.5e-12", "typical = 37.0e-12")
    p = tmp_path / "off.toml"
    p.write_text(text)
    r = sanafe_check(run, str(p), sanafe_result=check.sanafe)
    assert not r.passed
    assert r.table.set_index("component").rel_diff["synapse"] == pytest.approx(37.0 / 35.5 - 1, rel=1e-6)


def test_sanafe_rules_by_hand_with_hops(tmp_path):
    # 3 frames, 4 inputs: one input spike at frame 0, one output spike with no input at frame 2, the
    # SNN core 2 tiles east and 1 north of the input cores. From SANA-FE's own loihi.yaml figures:
    # soma: 6 x 3 accesses x 51.2 pJ + 7 active updates (6 at frame 0, 1 at frame 2) x 21.6 pJ + one
    # spike out x 69.3 pJ; network: one message x (111 + 2 x 3.0 + 1 x 4.2) pJ; synapse: 6 x 35.5 pJ.
    s = np.zeros((3, 4), dtype=bool)
    s[0, 1] = True
    out = np.zeros((3, 6), dtype=bool)
    out[2, 4] = True
    d = write_run(tmp_path / "tiny", s, [100, 0, 0], out, movements=1)
    r = sanafe_check(d, load_profile("loihi1-sanafe").with_mapping(hops_ew=2, hops_ns=1))
    assert r.passed and r.spikes_match and r.hops_sanafe == r.hops_profile == 3 and r.mapping["snn_tile"] == 9
    e = r.sanafe.energy
    assert e["soma"] == pytest.approx(18 * 51.2e-12 + 7 * 21.6e-12 + 69.3e-12, rel=1e-9)
    assert e["network"] == pytest.approx(111e-12 + 2 * 3.0e-12 + 4.2e-12, rel=1e-9)
    assert e["synapse"] == pytest.approx(6 * 35.5e-12, rel=1e-9)
    assert r.sanafe.preroll_soma_j == pytest.approx(6 * 51.2e-12, rel=1e-9)


def test_needs_a_test_run(tmp_path, run):
    d = tmp_path / "train"
    d.mkdir()
    for f in ("activity.npz", "spikes.csv"):
        (d / f).write_bytes((run / f).read_bytes())
    summ = json.loads((run / "summary.json").read_text())
    summ.update(phase="train", loops=1, frames_per_loop=summ["n_frames"])
    (d / "summary.json").write_text(json.dumps(summ))
    with pytest.raises(UserError, match="test run"):
        sanafe_check(d)
