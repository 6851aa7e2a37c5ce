"""The report's Lava section: where the Andpool ran, training inside Lava against numpy, and the
fixed-point accuracy sweep (what :func:`neuromap.workflows.demo_lava.run` measured)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from neuromap.csv_io import read_csv


def _json(path) -> dict:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def _spikes(run_dir) -> list:
    df = read_csv(Path(run_dir) / "spikes.csv")
    return df[["step", "neuron"]].values.tolist()


def andpool_table(lava: dict) -> pd.DataFrame:
    ref = _spikes(lava["numpy_tripod"])
    rows = []
    for form, d in lava["andpool"].items():
        s = _json(Path(d) / "summary.json")
        a = s["andpool"]
        rows.append({"Andpool": form, "ran in": a["ran_in"], "Lava processes": a.get("lava_processes"),
                     "processes": ", ".join(a.get("processes") or []), "I10 equal to numpy's": a.get("i10_equal_host"),
                     "output spikes": s["output_spikes"], "spikes identical to numpy": _spikes(d) == ref,
                     "hits": s["gait"]["hits"], "false": s["gait"]["false_spikes"]})
    return pd.DataFrame(rows)


def training_table(lava: dict) -> pd.DataFrame:
    tn = _json(Path(lava["numpy_model"]) / "training.json")
    with np.load(Path(lava["numpy_model"]) / "weights.npz") as z:
        wn = z["w"]
    rows = [{"backend": "numpy", "loops": tn["loops"], "converged at loop": tn["iterations_to_converge"],
             "hits per loop": " ".join(f"{p['hits']}/{p['movements']}" for p in tn["per_loop"]),
             "false per loop": " ".join(str(p["false_spikes"]) for p in tn["per_loop"]),
             "weights identical": True, "max abs(w - w_numpy)": 0.0, "mean abs(w - w_numpy)": 0.0,
             "weight updates": _json(Path(lava["numpy_model"]) / "summary.json")["weight_updates"],
             "counted by": "host", "tripod hits / false": None}]
    for be, model in lava["models"].items():
        t = _json(Path(model) / "training.json")
        s = _json(Path(model) / "summary.json")
        with np.load(Path(model) / "weights.npz") as z:
            w = z["w"]
        tri = _json(Path(lava["tripod"][be]) / "summary.json")["gait"]
        rows.append({"backend": be, "loops": t["loops"], "converged at loop": t["iterations_to_converge"],
                     "hits per loop": " ".join(f"{p['hits']}/{p['movements']}" for p in t["per_loop"]),
                     "false per loop": " ".join(str(p["false_spikes"]) for p in t["per_loop"]),
                     "weights identical": bool(np.array_equal(w, wn)),
                     "max abs(w - w_numpy)": float(np.abs(w - wn).max()),
                     "mean abs(w - w_numpy)": float(np.abs(w - wn).mean()),
                     "weight updates": s["weight_updates"], "counted by": s.get("weight_updates_counted_by"),
                     "tripod hits / false": f"{tri['hits']}/{tri['movements']} / {tri['false_spikes']}"})
    rows[0]["tripod hits / false"] = "-"
    return pd.DataFrame(rows)


def sweep_table(t: pd.DataFrame) -> pd.DataFrame:
    cols = {"case": "case", "weights": "weights", "density": "lit share", "refractory_steps": "refractory (steps)",
            "frames": "frames", "activity": "activity", "float_spikes": "float spikes",
            "loihi1_cuba_within1": "Loihi 1 CUBA within ±1", "loihi1_cuba_extra": "Loihi 1 CUBA extra",
            "loihi2_cond_within1": "Loihi 2 cond. within ±1", "loihi2_cond_extra": "Loihi 2 cond. extra",
            "loihi2_cond_meets_target": "Loihi 2 meets target"}
    return t[list(cols)].rename(columns=cols)


def add_lava_section(rep, lava: dict) -> None:
    """Add the section to ``rep`` (a :class:`neuromap.report.page.Report`)."""
    from neuromap.loihi.accuracy import TARGET_EXTRA, TARGET_WITHIN1, figure

    run = _json(Path(lava["numpy_tripod"]) / "summary.json")   # the runs' own frame length, block and inputs
    b = int(run["and_block"])
    rep.heading("Lava end to end: Andpool and learning inside the network, fixed point in every regime")
    rep.text("With `--backend lava|lava-fixed` one Lava network runs from the events to the spikes: the "
             f"source process frames the events ({float(run['dt']) * 1e3:g} ms, ROI), the {b}x{b} Andpool runs as "
             "Lava processes (`--andpool logic`, the default: one AND process; `--andpool neurons`: Lava `Sparse` + "
             "one `LIF` per block), then the SNN. `--andpool host` pools with numpy instead. Tripod of the default "
             "condition:")
    rep.table("lava_andpool", andpool_table(lava), "the tripod with the Andpool in Lava, both forms, against numpy")
    rep.text("Training inside Lava on the default training recording (one Lava network per pass: framing, Andpool, "
             "learning): `lava` runs Algorithm 1 as a plastic connection (`Alg1Dense`), `lava-fixed` on Lava's "
             "learning engine (`LearningDense` with a three-factor rule, 8-bit weights, stochastic rounding; "
             "its deviations from Algorithm 1 are listed in `neuromap.snn.lava_fixed`). The weight updates are "
             "counted by the Lava run (what the energy accounting prices).")
    rep.table("lava_training", training_table(lava), "training in Lava against numpy (same recording, same labels)")
    t = lava["sweep"]
    fig = rep.figure_path("fixed_point_error_vs_activity")
    figure(t, fig)
    ok = int(t["loihi2_cond_meets_target"].sum())
    st = t[t["case"].str.startswith("stress")].iloc[0]
    rep.text(f"Fixed point in every regime: the float model against its two fixed-point mappings on the same frames "
             f"and weights, {len(t)} regimes (input density x weight scale x refractory period, and the stress case: "
             f"dense weights in [0, 5], 30 % of the {int(run['n_inputs'])} inputs lit on the tripod's movement "
             f"frames, 3-step "
             f"refractory period). Target for the Loihi 2 fixed-point conductance neuron: >= {100 * TARGET_WITHIN1:.0f} % "
             f"of float spikes within ±1 step and <= {100 * TARGET_EXTRA:.0f} % extra; met in {ok} of {len(t)} "
             f"regimes. Stress case: Loihi 2 conductance {100 * st['loihi2_cond_within1']:.1f} % within ±1, "
             f"{100 * st['loihi2_cond_extra']:.1f} % extra; Loihi 1 CUBA mapping {100 * st['loihi1_cuba_within1']:.1f} % "
             f"within ±1, {100 * st['loihi1_cuba_extra']:.1f} % extra ({int(st['float_spikes'])} float spikes).")
    rep.table("fixed_point_sweep", sweep_table(t), "both fixed-point mappings against float, per regime")
    rep.figure("fixed_point_error_vs_activity", "error of the two fixed-point mappings against activity (float "
                                                "output spikes per neuron per step), one point per regime")
    if lava.get("timing_s"):
        rep.table("lava_timing", pd.DataFrame([{"step": k, "seconds": v} for k, v in lava["timing_s"].items()]),
                  "wall time of the Lava part of the demo")
