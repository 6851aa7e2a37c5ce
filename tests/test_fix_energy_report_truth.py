"""The energy accounting and the report say what the run is: "fits" on Loihi 1 only for a model the
chip can hold (the limit lava-fixed refuses it by, named); the NeuroBench sparsity and effective
synaptic ops from the model's float weights when its Loihi mapping cannot be built; an energy
claim's words (its largest part, its composition) made of the same lines as its value; and the
run's own frame length and Andpool block in every label, not the default model's 40 ms and 10x10."""
import json
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from neuromap.cli import main
from neuromap.energy.account import account
from neuromap.energy.counters import collect
from nm_testdata import trained_like, write_run

T = 20
UNITS = {"fJ": 1e-15, "pJ": 1e-12, "nJ": 1e-9, "µJ": 1e-6, "mJ": 1e-3, "J": 1.0, "W": 1.0}


def _model(tmp_path, name, **kw):
    """A trained-like model directory of the default model with ``kw`` changed (model.toml + weights.npz)."""
    from neuromap.config import load_model

    cfg = load_model("hexapod_gait").replace(roi=(0, 0, 600, 600), **kw)
    d = tmp_path / f"model_{name}"
    d.mkdir()
    (d / "model.toml").write_text(cfg.to_toml())
    w = trained_like(np.random.default_rng(3))
    np.savez(d / "weights.npz", w=w)
    return d, cfg, w


def _run(tmp_path, name, model=True, **kw):
    """(run dir, weights, input spikes): T frames of the 3600-input network; frames 2-5 light a few
    inputs (some with weights, most without), one spike; the run names its model directory."""
    extra, w = {}, None
    dt = kw.get("dt", 0.04)
    if model:
        mdir, cfg, w = _model(tmp_path, name, **kw)
        extra["model"] = str(mdir)
        dt = cfg.dt
    s = np.zeros((T, 3600), dtype=bool)
    wanted = np.flatnonzero(trained_like(np.random.default_rng(3))[0])[:3]
    s[2, wanted] = s[3, [5, 6, 7, 8]] = s[4, wanted[:1]] = s[5, [100, 2000]] = True
    sp = np.zeros((T, 6), dtype=bool)
    sp[4, 0] = True
    i0 = s.sum(axis=1) * 100 + 7
    return write_run(tmp_path / name, s, i0, sp, dt=dt, movements=2, extra=extra), w, s


# ---- 5: "fits" on Loihi 1 ----------------------------------------------------------------------
@pytest.mark.parametrize("kw, why", [(dict(dt=0.02), ("100 clamped steps", "at most 63")),
                                     (dict(tau_ge=1000.0), ("decay", "12"))])
def test_loihi1_does_not_fit_a_model_it_cannot_hold_and_says_which_limit(tmp_path, capsys, kw, why):
    run, _, _ = _run(tmp_path, "long", **kw)
    c = collect(run)
    for profile in ("loihi1", "loihi1-sanafe", "loihi1-andpool-neurons"):
        m = account(c, profile).to_dict()["mapping"]
        assert m["fits"] is False, (profile, m)
        assert all(w in m["fit"] for w in why) and "Loihi 1 cannot hold" in m["fit"], m["fit"]
    assert account(c, "truenorth").to_dict()["mapping"]["fits"] is True     # not a Loihi 1 chip
    from neuromap.energy.tables import stages_table

    assert set(stages_table(c, ["loihi1"])["fits"]) == {False}
    out = tmp_path / "e"
    assert main(["energy", str(run), "--profile", "loihi1", "--out", str(out)]) == 0
    md = (out / "energy.md").read_text().split("## Mapping", 1)[1]
    assert "The network takes 1 core(s): does NOT fit: Loihi 1 cannot hold" in md and all(w in md for w in why)
    doc = json.loads((out / "energy.json").read_text())
    assert doc["mapping"]["fits"] is False and doc["mapping"]["cannot_hold"]


def test_loihi1_fits_what_it_holds_by_the_one_refractory_limit(tmp_path, monkeypatch):
    ok, _, _ = _run(tmp_path, "ok")
    m = account(collect(ok), "loihi1").to_dict()["mapping"]
    assert m["fits"] is True and not m.get("cannot_hold")
    # the limits are neuromap.loihi.mapping's (what lava-fixed refuses a model by), not restated here
    import neuromap.loihi.mapping

    monkeypatch.setattr(neuromap.loihi.mapping, "loihi1_limits", lambda cfg: ["a limit of loihi1_limits"])
    m = account(collect(ok), "loihi1").to_dict()["mapping"]
    assert m["fits"] is False and "a limit of loihi1_limits" in m["fit"], m


# ---- 6: sparsity from the float weights -----------------------------------------------------------
@pytest.mark.parametrize("kw", [dict(dt=0.02), dict(tau_ge=1000.0)])
def test_neurobench_sparsity_from_the_float_weights_without_a_loihi_mapping(tmp_path, kw):
    from neuromap.energy.metrics import neurobench_metrics

    run, w, s = _run(tmp_path, "nomap", **kw)
    c = collect(run)
    assert "fixed_point" not in c.meta                      # the mapping could not be built
    nb = neurobench_metrics(c)
    assert nb["connection_sparsity"] == pytest.approx(float((w == 0).mean()))
    assert "float weights" in nb["connection_sparsity_source"] and "weights.npz" in nb["connection_sparsity_source"]
    ops = int((s.astype(np.int64) @ (w != 0).sum(axis=0)).sum())
    assert 0 < ops < c.total("synaptic_ops")
    assert nb["effective_synaptic_ops_per_frame"] == pytest.approx(ops / T)
    tn = next(l for l in account(c, "truenorth").lines if l.counter == "synaptic_ops_nonzero")
    assert tn.count == ops                                  # a binary crossbar's events: the same synapses
    # the model Loihi 1 holds (quantized weights) counts the same synapses for these weights
    ok, w_ok, _ = _run(tmp_path, "ok")
    nq = neurobench_metrics(collect(ok))
    assert nq["connection_sparsity"] == pytest.approx(nb["connection_sparsity"])
    assert nq["effective_synaptic_ops_per_frame"] == pytest.approx(ops / T)


# ---- 7: a claim's words describe its value ----------------------------------------------------------
def _parts(reason: str) -> float:
    comp = reason.split("composition: ", 1)[1].split(";")[0].split(", against")[0]
    return sum(float(v) * UNITS[u] for v, u in re.findall(r"([\d.]+(?:e[+-]?\d+)?) (fJ|pJ|nJ|µJ|mJ|J)\b", comp))


def test_claim_reasons_are_made_of_what_the_value_sums(tmp_path):
    from neuromap.energy.claims import judge_claims

    run, _, _ = _run(tmp_path, "r", model=False)
    df = judge_claims(run, ["loihi1", "truenorth", "paper-unit-prices", "cmos14nm"])
    seen = 0
    for _, r in df.iterrows():
        m = re.search(r"largest part: (\S+) (\d+)% \(([\d.e+-]+) \S+ x ([\d.e+-]+) (\S+) each\)", r.reason)
        assert m, r.reason
        share = float(m[3]) * float(m[4]) * UNITS[m[5]] / r.value_j
        assert share == pytest.approx(int(m[2]) / 100, abs=0.015), (r.claim, r.profile, r.scenario, r.reason)
        if "composition: " in r.reason:
            seen += 1
            assert _parts(r.reason) == pytest.approx(r.value_j, rel=0.01), (r.claim, r.profile, r.value_j, r.reason)
        if "every dynamic term" in r.reason:
            assert m[1] == "static", r.reason
    assert seen >= 6
    ten = df[df.claim.str.startswith("≈ 10 nJ") & (df.profile == "loihi1")]
    assert len(ten) == 2 and not ten.reason.str.startswith("largest part: andpool_leakage").any()
    assert ten.reason.str.contains("not in it: the Andpool's leakage").all()


# ---- 9: the run's frame length and block size ---------------------------------------------------------
@pytest.fixture
def recorded(monkeypatch):
    """Every axis / figure title and x label matplotlib is given, recorded."""
    import matplotlib.axes
    import matplotlib.figure

    got = []
    for cls, name in ((matplotlib.axes.Axes, "set_title"), (matplotlib.axes.Axes, "set_xlabel"),
                      (matplotlib.figure.Figure, "suptitle")):
        orig = getattr(cls, name)

        def rec(self, label, *a, _orig=orig, **kw):
            got.append(str(label))
            return _orig(self, label, *a, **kw)

        monkeypatch.setattr(cls, name, rec)
    return got


def test_dt_in_neurobench_and_claims_and_the_andpool_figure(tmp_path, recorded):
    from neuromap.energy.claims import judge_claims
    from neuromap.energy.metrics import neurobench_metrics
    from neuromap.report.energy_figures import plot_andpool_range

    run, _, _ = _run(tmp_path, "r20", model=False, dt=0.02)
    c = collect(run)
    assert neurobench_metrics(c)["inference"] == "one 20 ms frame (one SNN step)"
    df = judge_claims(None, ["paper-unit-prices", "loihi1"], counters=c)
    assert not df.reason.str.contains("40 ms").any()
    assert df.reason.str.contains("one per 20 ms frame").any()
    plot_andpool_range(run, tmp_path / "a.png")
    assert "Andpool energy per 20 ms frame (J)" in recorded


def _anim_run(d, sp, dt=0.02, side=50, b=12):
    """A run directory ``neuromap animate`` can show: ``side`` x ``side`` I10 of ``b`` x ``b`` blocks."""
    n = len(sp)
    s = np.zeros((n, side * side), dtype=bool)
    s[2, :5] = True
    run = write_run(d, s, s.sum(axis=1) * b * b, sp, dt=dt, and_block=b)
    np.savez(run / "traces.npz", v=np.full((n, 6), -0.065))
    cols = {"time_s": np.arange(n) * dt, **{f"hip_{k}": np.zeros(n) for k in range(1, 7)},
            **{f"lift_{k}": np.zeros(n) for k in range(1, 7)}}
    pd.DataFrame(cols).to_csv(run / "student.csv", index=False)
    width = side * b // 6                                     # preview_pool(12) = 6
    np.savez(run / "roi_frames.npz", bits=np.packbits(np.zeros((n, width, width), bool), axis=-1), width=width,
             pool=6)
    return run


def test_animate_titles_name_the_runs_frame_and_block(tmp_path, recorded):
    """A 12x12-block run of dt = 20 ms: 600x600 ROI -> 50x50 I10; its poster's titles say so."""
    sp = np.zeros((6, 6), dtype=bool)
    sp[3, 1] = True
    run = _anim_run(tmp_path / "run", sp)
    assert main(["animate", str(run), "--out", str(tmp_path / "a.gif"), "--dpi", "10",
                 "--poster", str(tmp_path / "p.png")]) == 0
    titles = " | ".join(recorded)
    assert "events in ROI (20 ms)" in titles and "I10 (12x12 Andpool -> 50x50, SNN input)" in titles, titles
    assert "40 ms" not in titles and "10x10" not in titles


def test_animate_loads_a_run_without_output_spikes(tmp_path):
    from neuromap.report.animate import load_run

    run = load_run(_anim_run(tmp_path / "run", np.zeros((6, 6), dtype=bool)))    # spikes.csv: a header only
    assert not run.spikes.any() and run.and_block == 12


def test_pipeline_figures_name_the_runs_frame_and_block(tmp_path, recorded):
    from neuromap.report import figures

    rng = np.random.default_rng(0)
    i10 = rng.random((8, 50, 50)) < 0.01
    pre = SimpleNamespace(i10=i10, body=i10, roi=(0, 0, 600, 600), dt=0.02, n_frames=8,
                          i0_lit_per_frame=np.arange(8) * 10, i10_lit_per_frame=i10.reshape(8, -1).sum(axis=1))
    figures.lit_pixels(pre, tmp_path / "f5.png")
    figures.leg_frames(pre, np.arange(8) % 6 + 1, tmp_path / "f4.png")
    titles = " | ".join(recorded)
    assert "per 20 ms frame" in titles and "12x12 Andpool -> 50x50" in titles and "600x600 crop" in titles, titles
    assert "40 ms" not in titles and "10x10" not in titles and "60x60" not in titles


def test_lava_section_names_the_runs_frame_block_and_inputs(tmp_path, monkeypatch):
    import neuromap.loihi.accuracy
    from neuromap.report import lava_section

    s = np.zeros((4, 2500), dtype=bool)
    run = write_run(tmp_path / "numpy_tripod", s, np.zeros(4), np.zeros((4, 6), bool), dt=0.02, and_block=12)
    for f in ("andpool_table", "training_table"):
        monkeypatch.setattr(lava_section, f, lambda lava: pd.DataFrame())
    monkeypatch.setattr(lava_section, "sweep_table", lambda t: t)
    monkeypatch.setattr(neuromap.loihi.accuracy, "figure", lambda t, path: None)
    texts = []
    rep = SimpleNamespace(heading=lambda *a: None, text=texts.append, table=lambda *a, **k: None,
                          figure=lambda *a, **k: None, figure_path=lambda name: tmp_path / f"{name}.png")
    sweep = pd.DataFrame([{"case": "stress", "loihi2_cond_meets_target": True, "loihi2_cond_within1": 1.0,
                           "loihi2_cond_extra": 0.0, "loihi1_cuba_within1": 1.0, "loihi1_cuba_extra": 0.0,
                           "float_spikes": 3}])
    lava_section.add_lava_section(rep, {"numpy_tripod": run, "sweep": sweep})
    text = " ".join(texts)
    assert "(20 ms, ROI), the 12x12 Andpool" in text and "of the 2500 inputs" in text, text
    assert "40 ms" not in text and "10x10" not in text and "3600" not in text
