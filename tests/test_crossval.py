"""Cross-validation measures, report, `neuromap validate`, and a drift check across all backends."""
import json

import numpy as np
import pytest

from neuromap.crossval import compare as crossval
from neuromap.cli import main
from neuromap.config import load_model
from neuromap.errors import UserError
from neuromap.events import Recording, make_events
from neuromap.events.io import write_recording
from neuromap.snn import get_backend
from neuromap.snn.backend import SnnRun
from nm_deps import require_backend
from neuromap.events.truth import GroundTruth, save_truth


# ---------------------------------------------------------------------------------------------
# spike-train measures

def test_match_within():
    a, b = np.array([1, 5, 9, 20]), np.array([2, 5, 11, 30])
    assert crossval.match_within(a, b, 0) == 1
    assert crossval.match_within(a, b, 1) == 2
    assert crossval.match_within(a, b, 2) == 3
    # one-to-one: two spikes of a cannot share one of b
    assert crossval.match_within(np.array([4, 5]), np.array([5]), 1) == 1
    assert crossval.match_within(np.array([], int), b, 2) == 0


def test_van_rossum_closed_form():
    tau = 0.2
    assert crossval.van_rossum([], [], tau) == 0.0
    assert crossval.van_rossum([1.0], [], tau) == pytest.approx(1.0)
    assert crossval.van_rossum([1.0, 2.0], [1.0, 2.0], tau) == 0.0
    d = 0.04
    assert crossval.van_rossum([1.0], [1.0 + d], tau) == pytest.approx(np.sqrt(2 * (1 - np.exp(-d / tau))))
    # the closed form equals (2/tau) * integral of the squared difference of the filtered trains
    t = np.arange(0, 6, 1e-4)
    f = lambda s: sum(np.where(t >= x, np.exp(-(t - x) / tau), 0) for x in s)  # noqa: E731
    a, b = [0.5, 1.3, 2.0], [0.52, 2.4]
    num = np.sqrt(2 / tau * np.trapz((f(a) - f(b)) ** 2, t))
    assert crossval.van_rossum(a, b, tau) == pytest.approx(num, rel=2e-3)


def _run(spike_steps, T=50, n=2, v=None):
    s = np.zeros((T, n), bool)
    for j, steps in enumerate(spike_steps):
        s[steps, j] = True
    vv = np.full((T, n), -0.060) if v is None else v
    return SnnRun(s, vv, np.zeros((T, n)))


def test_compare_pair_counts_and_disagreements():
    a = _run([[3, 10, 20, 30], [5]])
    v = np.full((50, 2), -0.060)
    v[40, 0] = -0.0521  # b's membrane at a's missed spike: 0.1 mV under threshold
    b = _run([[3, 11, 22, 40], []], v=v)
    p = crossval.compare_pair(a, b, 0.04, v_thresh=-0.052, names=("ref", "other"))
    assert p["totals"] == {"a_spikes": 5, "b_spikes": 4, "matches": 1, "misses": 4, "extras": 3}
    assert p["within"]["pm1"]["matched"] == 2 and p["within"]["pm1"]["recall"] == pytest.approx(2 / 5)
    assert p["within"]["pm2"]["matched"] == 3 and p["within"]["pm2"]["extra"] == pytest.approx(1 / 5)
    assert not p["identical_spikes"]
    kinds = [(d["neuron"], d["step"], d["kind"], d["nearest_offset_steps"]) for d in p["disagreements"]]
    assert (1, 10, "miss", 1) in kinds and (1, 22, "extra", -2) in kinds and (2, 5, "miss", None) in kinds
    miss30 = [d for d in p["disagreements"] if d["step"] == 30][0]
    assert miss30["silent_margin_mV"] == pytest.approx(8.0)  # b sat at -60 mV
    extra40 = [d for d in p["disagreements"] if d["step"] == 40][0]
    assert extra40["kind"] == "extra" and extra40["silent_margin_mV"] == pytest.approx(8.0)
    assert p["v_mV"]["max_abs"] == pytest.approx(7.9) and p["v_mV"]["max_rel"] == pytest.approx(0.0079 / 0.060)
    # shifted by <= 2 steps: 10/11, 20/22; 30 and 40 are 8 and 10 steps from a spike of the other
    # run (within the default 10); neuron 2's step 5 has no partner
    assert p["disagreement_kinds"] == {"shifted_le2": 4, "shifted_more": 2, "near_threshold": 0, "other": 1}
    # with a 5-step refractory period, a was clamped at b's extra step 11 (a fired at 10)
    q = crossval.compare_pair(a, b, 0.04, v_thresh=-0.052, refractory_steps=5)
    e11 = [d for d in q["disagreements"] if d["step"] == 11][0]
    assert e11["silent_refractory"] and "silent_margin_mV" not in e11
    assert not [d for d in q["disagreements"] if d["step"] == 30][0]["silent_refractory"]


def test_compare_identical_and_gait():
    a = _run([[3, 30], [10]])
    runs = {"x": a, "y": SnnRun(a.spikes.copy(), a.v.copy(), a.g.copy())}
    mv = GroundTruth.from_rows([(1, 0, 200_000), (2, 360_000, 500_000), (1, 1_100_000, 1_300_000)]).movements
    res = crossval.compare(runs, 0.04, movements=mv, v_thresh=-0.052)
    p = crossval.pair(res, "y", "x")
    assert p["identical_spikes"] and p["v_mV"]["max_abs"] == 0.0 and p["van_rossum"]["total"] == 0.0
    assert p["same_gait_accuracy"]
    assert res["backends"]["x"]["gait"]["hits"] == 3  # metrics.score: steps 3, 10, 30 inside their movements
    custom = crossval.compare(runs, 0.04, movements=mv, score_fn=lambda s, m, dt: {"hits": int(s.sum())})
    assert custom["backends"]["x"]["gait"] == {"hits": 3}
    with pytest.raises(ValueError, match="different"):
        crossval.compare({"x": a, "y": _run([[1]], T=10)}, 0.04)


def test_write_report(tmp_path):
    a = _run([[3, 30], [10]])
    b = _run([[4, 30], [10, 40]])
    res = crossval.compare({"numpy": a, "other": b}, 0.04, v_thresh=-0.052, notes={"lava": "skipped: not built"})
    from neuromap.report.crossval import write

    out = write(tmp_path / "cv", res, {"numpy": a, "other": b})
    data = json.loads((out / "crossval.json").read_text())
    assert data["pairs"][0]["totals"]["extras"] == 2 and data["missing"] == {"lava": "skipped: not built"}
    md = (out / "crossval.md").read_text()
    assert "numpy vs other" in md and "lava" in md and "figures/crossval_raster.png" in md
    for f in ("figures/crossval_raster.png", "figures/crossval_traces.png", "crossval.html", "runs.npz",
              "tables/crossval_pairs.csv", "tables/crossval_disagreements.csv"):
        assert (out / f).stat().st_size > 0, f
    with np.load(out / "runs.npz") as z:
        assert np.array_equal(z["spikes_other"], b.spikes)


# ---------------------------------------------------------------------------------------------
# drift: a small fixed input, the spike steps of every backend

DRIFT_EXPECTED = [[5, 71], [12, 93], [40], [16, 101], [52], [21, 78]]


def drift_case():
    """Neuron j listens to pixels 20j..20j+3 (weight 5) and weakly to pixel 20j+10 (0.5); bursts of
    1-4 lit pixels at fixed steps; the weak pixels flash every 7th step (never enough alone)."""
    cfg = load_model().replace(roi=(0, 0, 120, 120))
    T, N = 120, cfg.n_inputs
    w = np.zeros((6, N))
    frames = np.zeros((T, N), bool)
    for j in range(6):
        w[j, 20 * j:20 * j + 4] = 5.0
        w[j, 20 * j + 10] = 0.5
    sched = {0: [(3, 4), (70, 4)], 1: [(10, 3), (30, 4), (90, 2)], 2: [(5, 1), (40, 4)],
             3: [(15, 4), (16, 4), (100, 4)], 4: [(50, 2)], 5: [(20, 4), (75, 3)]}
    for j, ev in sched.items():
        for k, c in ev:
            frames[k, 20 * j:20 * j + c] = True
    frames[::7, [10, 30, 50, 70, 90, 110]] = True
    return cfg, frames, w


@pytest.mark.parametrize("backend", ["numpy", "brian2", "lava", "lava-fixed"])
def test_backend_drift(backend):
    cfg, frames, w = drift_case()
    be = require_backend(backend)
    r = be.run(frames, w, cfg)
    got = [np.flatnonzero(r.spikes[:, j]).tolist() for j in range(6)]
    if backend == "lava-fixed":  # quantized mapping: same spike count, each within one step
        for g, e in zip(got, DRIFT_EXPECTED):
            assert len(g) == len(e) and np.all(np.abs(np.array(g) - np.array(e)) <= 1), (got, DRIFT_EXPECTED)
    else:
        assert got == DRIFT_EXPECTED
        ref = get_backend("numpy").run(frames, w, cfg)
        np.testing.assert_allclose(r.v, ref.v, rtol=1e-9, atol=0)


# ---------------------------------------------------------------------------------------------
# neuromap validate, end to end on a tiny recording

def _tiny_recording(path, cfg):
    """120x120 sensor; an I10 pixel lights when its whole 10x10 block fires in a frame."""
    _, frames, _ = drift_case()
    T = 80
    frames = frames[:T]
    blk = cfg.and_block
    side = 120 // blk
    ts, xs, ys = [], [], []
    for k, i in zip(*np.nonzero(frames)):
        by, bx = divmod(int(i), side)
        yy, xx = np.mgrid[by * blk:(by + 1) * blk, bx * blk:(bx + 1) * blk]
        ts.append(k * 40_000 + 100 + np.arange(blk * blk))
        xs.append(xx.ravel())
        ys.append(yy.ravel())
    t = np.concatenate(ts)
    order = np.argsort(t, kind="stable")
    ev = make_events(t[order], np.concatenate(xs)[order], np.concatenate(ys)[order], np.ones(len(t), np.int8))
    write_recording(Recording(ev, (120, 120), T * 40_000), path)
    save_truth(GroundTruth.from_rows([(1, 100_000, 400_000), (2, 400_000, 700_000), (3, 1_500_000, 1_800_000)]), path)
    return frames


def _model_dir(tmp_path, cfg, w):
    d = tmp_path / "model"
    d.mkdir()
    (d / "model.toml").write_text(cfg.to_toml())
    np.savez(d / "weights.npz", w=w)
    return d


def test_validate_command(tmp_path, monkeypatch, capsys):
    cfg, _, w = drift_case()
    rec = tmp_path / "tiny.npz"
    frames = _tiny_recording(rec, cfg)
    model = _model_dir(tmp_path, cfg, w)
    out = tmp_path / "cv"
    import neuromap.snn as snn

    real = snn.get_backend

    def fake(name):
        if name == "lava":
            raise UserError("backend 'lava' is not built yet in this version of neuromap")
        return real(name)

    monkeypatch.setattr(snn, "get_backend", fake)
    # a backend that is missing fails the command: exit 3, one error line for it, nothing written
    rc = main(["validate", str(rec), "--model", str(model), "--out", str(out), "--backends", "numpy,brian2,lava"])
    assert rc == 3 and not out.exists()
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]
    assert err == ["error: validate: backend lava is not available: backend 'lava' is not built yet in this "
                   "version of neuromap"]
    rc = main(["validate", str(rec), "--model", str(model), "--out", str(out), "--backends", "numpy,brian2"])
    assert rc == 0
    res = json.loads((out / "crossval.json").read_text())
    assert res["n_steps"] == len(frames) and res["input_spikes"] == int(frames.sum())
    assert res["missing"] == {}
    p = crossval.pair(res, "numpy", "brian2")
    assert p["identical_spikes"] and p["v_mV"]["max_rel"] < 1e-9
    assert res["backends"]["numpy"]["spikes_per_neuron"] == [2, 1, 1, 1, 1, 2]  # DRIFT_EXPECTED up to step 80
    assert res["backends"]["numpy"]["gait"]["movements"] == 3
    assert (out / "crossval.md").exists() and (out / "figures" / "crossval_traces.png").exists()
    assert "error:" not in capsys.readouterr().err


def test_validate_bad_input(tmp_path, capsys):
    cfg, _, w = drift_case()
    rec = tmp_path / "tiny.npz"
    _tiny_recording(rec, cfg)
    out = tmp_path / "cv"
    assert main(["validate", str(rec), "--model", str(tmp_path / "nope"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "nope" in err and not out.exists()
    model = _model_dir(tmp_path, cfg, w)
    assert main(["validate", str(rec), "--model", str(model), "--out", str(out), "--backends", "numpy,gpu"]) == 2
    assert "gpu" in capsys.readouterr().err and not out.exists()


@pytest.mark.lava
def test_validate_all_backends_and_loihi_check(tmp_path):
    cfg, _, w = drift_case()
    rec = tmp_path / "tiny.npz"
    _tiny_recording(rec, cfg)
    model = _model_dir(tmp_path, cfg, w)
    for b in ("lava", "lava-fixed"):
        require_backend(b)
    from neuromap.workflows.validate import validate_to_dir

    res = validate_to_dir(rec, model, tmp_path / "cv")
    assert set(res["backends"]) == {"numpy", "brian2", "lava", "lava-fixed"}
    for a, b in (("numpy", "brian2"), ("numpy", "lava"), ("brian2", "lava")):
        p = crossval.pair(res, a, b)
        assert p["identical_spikes"] and p["v_mV"]["max_rel"] < 1e-9, (a, b)
    assert res["andpool"]["lava"]["ran_in"] == "lava" and res["andpool"]["lava-fixed"]["i10_equal_host"]
    fx = crossval.pair(res, "lava", "lava-fixed")
    assert fx["within"]["pm1"]["recall"] == 1.0 and fx["within"]["pm1"]["extra"] == 0.0
    lc = res["loihi_check"]
    assert lc["done"] and lc["identical"], lc
