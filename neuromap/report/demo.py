"""The demo's report: the paper's figures and claims beside what this run measured."""
from __future__ import annotations

import json
import platform
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from neuromap.csv_io import read_csv
from neuromap.config import window_us
from neuromap.machine import usable_cores
from neuromap.report import figures
from neuromap.report.page import Report


def _json(path) -> dict:
    return json.loads(Path(path).read_text())


def _gait_row(cond_name, gait, be, run_dir) -> dict:
    s = json.loads((Path(run_dir) / "summary.json").read_text())
    g = s["gait"]
    return {"condition": cond_name, "gait": gait, "backend": be, "movements": g["movements"],
            "hit %": 100 * g["hit_rate"], "false spikes %": 100 * g["false_rate"],
            "latency median (s)": g["latency_median_s"], "latency max (s)": g["latency_max_s"],
            "output spikes": s["output_spikes"]}


def recording_stats(rec_path: Path, cfg, roi) -> dict:
    """Events per second and lit Andpool blocks (``cfg.and_block`` square) per frame while a leg moves /
    while nothing moves."""
    from neuromap.preprocess import preprocess_path
    from neuromap.events.truth import load_truth

    truth = load_truth(rec_path)
    pre = preprocess_path(rec_path, cfg, roi)
    win = window_us(cfg.dt)
    moving = np.zeros(pre.n_frames, dtype=bool)
    for m in truth.movements:
        moving[m["start_us"] // win: m["end_us"] // win + 1] = True
    lit = pre.i10_lit_per_frame
    per_mv = [int(lit[m["start_us"] // win: m["end_us"] // win + 1].sum()) for m in truth.movements]
    return {"events_per_s": pre.n_events / (pre.n_frames * pre.dt),
            "lit_blocks_moving_mean": float(lit[moving].mean()), "lit_blocks_moving_max": int(lit[moving].max()),
            "moving_frames_with_1_to_3": float(((lit[moving] >= 1) & (lit[moving] <= 3)).mean()),
            "lit_blocks_idle_mean": float(lit[~moving].mean()) if (~moving).any() else 0.0,
            "lit_blocks_idle_max": int(lit[~moving].max()) if (~moving).any() else 0,
            "lit_blocks_per_movement_min": int(min(per_mv)), "pre": pre, "truth": truth}


def _gait_table(conditions, results) -> pd.DataFrame:
    rows = []
    for cond in conditions:
        for (gait, be), run_dir in results[cond.name]["runs"].items():
            rows.append(_gait_row(cond.name, gait, be, run_dir))
    return pd.DataFrame(rows)


def _training_table(conditions, results) -> pd.DataFrame:
    rows = []
    for cond in conditions:
        t = _json(results[cond.name]["model"] / "training.json")
        m = _json(results[cond.name]["model"] / "summary.json")
        rows.append({"condition": cond.name, "noise (Hz/px)": cond.noise_hz,
                     "centre": "sensor centre" if cond.centre is None else f"{cond.centre[0]},{cond.centre[1]}",
                     "rotation (deg)": cond.rotation_deg, "auto ROI": ",".join(map(str, m["roi"])),
                     "converged at loop": t["iterations_to_converge"], "loops run": t["loops"],
                     "leg-label accuracy %": None if t["label_accuracy"] is None else 100 * t["label_accuracy"]})
    return pd.DataFrame(rows)


def build_report(out_dir, conditions, results, validate_dirs, energy_dirs, *, elapsed_s: float,
                 animation=None, workers: int | None = None, lava: dict | None = None,
                 paper_regime: dict | None = None) -> Path:
    from neuromap.config import load_model
    from neuromap.task.legs import Priors

    rep = Report("neuromap demo: hexapod gait imitation on Lava, checked and costed", out_dir)
    default = results[conditions[0].name]
    cfg = load_model(default["model"])
    train_stats = {c.name: recording_stats(results[c.name]["paths"]["train"], cfg if c is conditions[0]
                                           else load_model(results[c.name]["model"]),
                                           tuple(_json(results[c.name]["model"] / "summary.json")["roi"]))
                   for c in conditions}
    gait = _gait_table(conditions, results)
    training = _training_table(conditions, results)
    s0 = train_stats[conditions[0].name]
    b, ms = cfg.and_block, f"{cfg.dt * 1e3:g} ms"     # the default condition's frames, not the paper's
    side = "x".join(str(x) for x in s0["pre"].i10.shape[:0:-1])
    crop = f"{int(s0['pre'].roi[2])}x{int(s0['pre'].roi[3])}"

    rep.text(f"""What this is: the system of Ting, Fang, Lele & Raychowdhury (an "expert" hexapod filmed by a DVS
camera; {ms} binary event frames; a {b}x{b} Andpool to a {side} image; six conductance LIF neurons, one per
leg; a Gaussian leg classifier labels the moving leg during training; a "student" runs one CPG cycle of leg k
per spike of neuron k), run end to end on neuromap's synthetic recordings. Every number below was measured
by this run (`neuromap demo`, {elapsed_s:.0f} s on {platform.machine()} with {usable_cores()} cores{_workers(workers)}); the tables are
also in `tables/*.csv`.""")

    # ---- claims -------------------------------------------------------------------------
    rep.heading("The paper's claims beside this run")
    rep.table("claims_gait", _gait_claims(training, gait, train_stats, conditions, paper_regime),
              "gait claims (energy claims are judged in the energy section)")

    # ---- recording ----------------------------------------------------------------------
    rep.heading("The synthetic recording")
    st_rows = [{"condition": n, "events/s": s["events_per_s"], "lit I10 blocks/frame, leg moving (mean)":
                s["lit_blocks_moving_mean"], "max": s["lit_blocks_moving_max"],
                "moving frames with 1-3 lit": 100 * s["moving_frames_with_1_to_3"],
                "lit blocks/frame, idle (mean)": s["lit_blocks_idle_mean"], "idle max": s["lit_blocks_idle_max"],
                "fewest lit blocks in one movement": s["lit_blocks_per_movement_min"]}
               for n, s in train_stats.items()]
    rep.table("recording_statistics", pd.DataFrame(st_rows),
              f"training recordings: DVS events per second, and lit {cfg.and_block}x{cfg.and_block} Andpool blocks "
              f"(I10 pixels: at least {cfg.and_threshold} of a block's {cfg.and_block ** 2} pixels, and_fraction "
              f"{cfg.and_fraction:g}) per {ms} frame")
    try:
        from neuromap.events.synth.preview import plot_preview
        from neuromap.events.io import read_recording

        plot_preview(read_recording(default["paths"]["train"]), s0["truth"], rep.figure_path("preview"),
                     fraction=cfg.and_fraction)
        rep.figure("preview", f"a few {ms} event frames of the training recording (ON/OFF) and after the {b}x{b} "
                              "Andpool, and events per frame with the leg movements shaded")
    except ImportError:
        pass
    figures.lit_pixels(s0["pre"], rep.figure_path("fig5_lit_pixels"), s0["truth"].movements)
    rep.figure("fig5_lit_pixels", f"paper Fig. 5: lit pixels per frame, I0 ({crop} crop) vs I10 (after the {b}x{b} "
                                  f"Andpool, {side})")

    # ---- training -----------------------------------------------------------------------
    rep.heading("Training (paper Algorithms 1 and 2)")
    tr = np.load(default["model"] / "training_traces.npz")
    figures.leg_frames(s0["pre"], tr["labels"], rep.figure_path("fig4_leg_frames"))
    rep.figure("fig4_leg_frames", "paper Fig. 4: the I10 pixels of each leg (frames labelled with that leg by the "
                                  "Gaussian classifier)")
    pri = Priors(np.array(cfg.prior_means), np.array(cfg.prior_widths))
    figures.priors_theta(tr["theta"], tr["labels"], pri, rep.figure_path("fig8_priors"))
    rep.figure("fig8_priors", "paper Fig. 8: the fitted Gaussian leg priors and the measured body-to-leg angle theta")
    from neuromap.snn.backend import SnnRun

    runs = [SnnRun(tr["spikes_first"], tr["v_first"], tr["g_first"]), SnnRun(tr["spikes_last"], tr["v_last"], tr["g_last"])]
    figures.membrane_raster(runs, cfg, rep.figure_path("fig9_membrane_raster"), neuron=2)
    rep.figure("fig9_membrane_raster", "paper Fig. 9: membrane potential of neuron 2 and the raster of all six, first "
                                       "and last training pass")
    rep.table("training", training, "training per condition (--roi auto; priors fitted from the training recording)")

    # ---- imitation ----------------------------------------------------------------------
    rep.heading("Imitation: tripod, wave and ripple from video alone")
    rep.text(f"""Test recordings are made the paper's way: the training recording cut into per-leg pieces,
reordered, and OR-superimposed where legs move together, each sequence repeated. A movement is *hit*
when its own neuron spikes between its start and {cfg.dt * 3:.2f} s after its end; every other output spike
is *false* (`neuromap.task.metrics`). Latency is from the movement's start.""")
    rep.table("gait_accuracy", gait, "gait accuracy per condition, gait and backend")
    for g in ("tripod", "wave", "ripple"):
        src = default["runs"][(g, "numpy")] / "gait.png"
        shutil.copyfile(src, rep.figure_path(f"gait_{g}"))
        rep.figure(f"gait_{g}", f"{g}: expert (ground truth) above, student (one CPG cycle per output spike) below")
    if animation is not None:
        gif, poster = animation
        rep.animation("tripod_animation", gif, "watch it imitate (tripod, default condition, numpy; first 4.8 s at "
                      "half the frame rate, `neuromap animate`): the expert's events in the ROI, the I10 image, "
                      "the six membrane potentials with their spikes, the student hexapod from above", poster=poster)

    # ---- population -----------------------------------------------------------------------
    _population_section(rep, out_dir)
    # ---- Lava mapping -------------------------------------------------------------------
    _mapping_section(rep, default)
    # ---- Lava end to end ---------------------------------------------------------------
    if lava is not None:
        from neuromap.report.lava_section import add_lava_section

        add_lava_section(rep, lava)
    # ---- cross-validation ---------------------------------------------------------------
    _crossval_section(rep, validate_dirs)
    # ---- energy -------------------------------------------------------------------------
    _energy_section(rep, default, results, conditions, energy_dirs)
    return rep.write("report")


def _workers(n) -> str:
    return "" if n is None else f", steps as tasks on {n} Dask worker{'s' if n != 1 else ''}"


#: "about ten iterations" (paper): judged strictly as 7..13 loops; 1 loop is a difference, not "holds".
ABOUT_TEN = (7, 13)


def _ten_loops_verdict(conv, paper_regime) -> str:
    """Strict verdict on "about ten iterations" for the default model's loops ``conv`` (a Series)."""
    if not conv.notna().all():
        return "fails (did not converge)"
    lo, hi = ABOUT_TEN
    if lo <= conv.min() and conv.max() <= hi:
        return "holds"
    how = "faster" if conv.max() < lo else "slower"
    out = f"differs: {how} than the paper's ~10 with the default learning rates"
    if paper_regime and paper_regime.get("iterations_to_converge") is not None:
        k = paper_regime["iterations_to_converge"]
        out += (f"; the paper-regime model converges at loop {k}"
                + (" (within 7-13: holds)" if lo <= k <= hi else " (outside 7-13: differs too)"))
    return out


def _paper_regime_text(paper_regime) -> str:
    if not paper_regime:
        return ""
    hits = [f"{p['hits']}/{p['movements']}" for p in paper_regime.get("per_loop", [])]
    k = paper_regime.get("iterations_to_converge")
    return (f"; models/hexapod_gait_paper.toml (tau_ge 1.2 s, slow learning): "
            f"{'converged at loop ' + str(k) if k else 'did not converge'}, hits per loop {', '.join(hits)}")


def population_dir(out_dir) -> Path | None:
    """Where the population benchmark's results are: ``OUT/population`` or the checkout's
    ``reports/population`` (benchmarks/test_bench_population.py writes them)."""
    for d in _population_candidates(out_dir):
        if (d / "summary.json").is_file() and (d / "robots.csv").is_file():
            return d
    return None


def _population_candidates(out_dir) -> tuple[Path, Path]:
    return Path(out_dir) / "population", Path(__file__).resolve().parents[2] / "reports" / "population"


def _population_section(rep, out_dir) -> None:
    rep.heading("Robots neuromap did not draw: the random population")
    _population_imitation(rep, out_dir)
    from neuromap.report.population_fidelity import add_section, add_training_section, fidelity_dir

    add_section(rep, fidelity_dir(_population_candidates(out_dir)))
    add_training_section(rep, _population_candidates(out_dir))


def _population_imitation(rep, out_dir) -> None:
    d = population_dir(out_dir)
    if d is None:
        rep.text("The population benchmark has not been run here (`benchmarks/test_bench_population.py` writes "
                 "`reports/population/`).")
        return
    summ = json.loads((d / "summary.json").read_text())
    rows = read_csv(d / "robots.csv")
    done = "" if summ.get("complete") else (f" (INCOMPLETE: {summ['robots']} of the {summ.get('planned')} planned "
                                            f"robots ran)")
    rep.text(f"""{summ['robots']} random robots{done} drawn from `models/robots/population.toml` (seeds
{min(summ.get('seeds_done', [0]))}..{max(summ.get('seeds_done', [0]))}: body shape and size, hips, legs, knee bend, sweep,
lift, sway, leg cycle 0.8-2.0 s, pause 0-1.5 s, any leg order, bright or dark, floor texture and lighting, noise
0-5 Hz per pixel, hot pixels, sensors 346x260 to 1280x800, any pose): each renders one loop of its training
video, trains from zero with the default pipeline (auto ROI and pooling, the clusters leg estimator, estimator
labels, scored against the ground truth) and imitates tripod, wave and ripple re-cut from it
(`neuromap.workflows.population`; {summ.get('wall_s', float('nan')):.0f} s on {summ.get('workers')} workers).""")
    targets = [("label accuracy >= 98 % of movements", "labels"), ("converged within 10 loops", "loops"),
               ("tripod >= 98 % hits, <= 2 % false", "tripod"), ("wave >= 98 % hits, <= 2 % false", "wave"),
               ("ripple >= 98 % hits, <= 2 % false", "ripple")]
    rep.table("population_targets", pd.DataFrame([
        {"target (per robot)": t, "robots meeting it %": 100 * summ[f"{k}_fraction"],
         "issue 10's bar": ">= 95 % of robots", "verdict": "holds" if summ[f"{k}_holds"] else "FAILS"}
        for t, k in targets]), "the population against issue 10's targets")
    src = d / "population.png"
    if src.is_file():
        shutil.copyfile(src, rep.figure_path("population"))
        rep.figure("population", "distributions over the robots; dashed lines: the targets")
    bad = rows[rows["failure"].fillna("").astype(str) != ""].copy()
    if len(bad):
        cols = [c for c in ("seed", "sensor", "shape", "tone", "noise_hz", "cycle_s", "pause_s", "leg_order",
                            "label_movement_accuracy", "loops_to_converge", "failure") if c in bad.columns]
        bad["_n"] = bad["failure"].astype(str).str.count(";")
        worst = bad.sort_values(["_n", "seed"], ascending=[False, True])[cols].head(12)
        rep.table("population_failures", worst, f"the worst robots ({len(bad)} of {len(rows)} miss a target) "
                                                "and why (`robots.csv` has every robot)")
    from neuromap.report.population_energy import add_section

    add_section(rep, d, summ)


def _gait_claims(training, gait, stats, conditions, paper_regime=None) -> pd.DataFrame:
    numpy_rows = gait[gait.backend == "numpy"]
    worst_hit = numpy_rows["hit %"].min()
    worst_false = numpy_rows["false spikes %"].max()
    conv = training["converged at loop"]
    s0 = stats[conditions[0].name]
    rows = [
        {"claim (paper)": "the student synchronises in about ten training iterations (~100-120 s)",
         "measured": f"converged at loop {', '.join(str(v) for v in conv)} (all conditions, the fast default "
                     f"model hexapod_gait)" + _paper_regime_text(paper_regime),
         "verdict": _ten_loops_verdict(conv, paper_regime)},
        {"claim (paper)": "I10 is sparse: 1-3 lit pixels while one leg moves, noise removed",
         "measured": f"mean {s0['lit_blocks_moving_mean']:.2f} lit per moving frame (max {s0['lit_blocks_moving_max']}), "
                     f"idle mean {s0['lit_blocks_idle_mean']:.3f}",
         "verdict": "holds" if s0["lit_blocks_moving_max"] <= 6 and s0["lit_blocks_idle_mean"] < 0.01 else "differs"},
        {"claim (paper)": "after training, any re-arrangement of the legs (tripod, ...) is reproduced without re-training",
         "measured": f"worst hit rate {worst_hit:.1f}%, worst false-spike rate {worst_false:.1f}% over "
                     f"{len(numpy_rows)} condition x gait runs (numpy)",
         "verdict": "holds" if worst_hit >= 98 and worst_false <= 2 else "partly"},
    ]
    return pd.DataFrame(rows)


def _mapping_section(rep, default) -> None:
    key = ("tripod", "lava-fixed")
    if key not in default["runs"]:
        return
    s = _json(default["runs"][key] / "summary.json")
    m = s.get("mapping")
    if not m:
        return
    rep.heading("Loihi mapping (Lava, fixed point)")

    def emit(name, val):
        if isinstance(val, list) and val and isinstance(val[0], dict):
            rep.table(f"mapping_{name}", pd.DataFrame(val), name.replace("_", " "))
        elif isinstance(val, dict):
            rows, nested = [], []
            for k, v in val.items():
                if isinstance(v, dict) or (isinstance(v, list) and v and isinstance(v[0], dict)):
                    nested.append((f"{name}_{k}", v))
                else:
                    rows.append({"quantity": k, "value": json.dumps(v) if isinstance(v, list) else v})
            if rows:
                rep.table(f"mapping_{name}", pd.DataFrame(rows), name.replace("_", " "))
            for n, v in nested:
                emit(n, v)
        elif isinstance(val, str):
            rep.text(f"**{name.replace('_', ' ')}**: {val}")

    for name, val in m.items():
        emit(name, val)


def _crossval_section(rep, validate_dirs) -> None:
    """The cross-validations written by ``neuromap validate`` (one per test gait): a summary of
    every gait, then the tripod's in full (traces, rasters, disagreements, Loihi check)."""
    from neuromap.report.crossval import add_to_report, pairs_table
    from neuromap.snn.backend import SnnRun
    from neuromap.events.truth import load_truth

    rows = []
    for gait, d in validate_dirs.items():
        t = pairs_table(_json(Path(d) / "crossval.json"))
        t.insert(0, "gait", gait)
        rows.append(t[["gait", "a", "b", "identical", "spikes a", "spikes b", "matches", "within ±1", "extra ±1",
                       "v max rel", "same gait"]])
    rep.heading("Cross-validation on every test gait")
    rep.table("crossval_all_gaits", pd.concat(rows, ignore_index=True),
              "every backend pair on the default tripod, wave and ripple (same input frames)")
    validate_dir = validate_dirs["tripod"]
    result = _json(Path(validate_dir) / "crossval.json")
    with np.load(Path(validate_dir) / "runs.npz") as z:
        names = [k[len("spikes_"):] for k in z.files if k.startswith("spikes_")]
        runs = {n.replace("_", "-"): SnnRun(z[f"spikes_{n}"], z[f"v_{n}"], z[f"g_{n}"]) for n in names}
    order = [b for b in ("numpy", "brian2", "lava", "lava-fixed") if b in runs]
    truth = load_truth(result["recording"])
    add_to_report(rep, result, {k: runs[k] for k in order}, movements=None if truth is None else truth.movements)


def _energy_section(rep, default, results, conditions, energy_dirs) -> None:
    from neuromap.report.energy_section import add_energy_section

    run_dir = default["runs"][("tripod", "numpy")]
    noise_runs = [results[c.name]["runs"][("tripod", "numpy")] for c in conditions if c.centre is None]
    add_energy_section(rep, run_dir, noise_runs=noise_runs,
                       noise_levels=[c.noise_hz for c in conditions if c.centre is None],
                       sanafe_dir=energy_dirs.get("loihi1-sanafe"))
