"""The cross-validation section of a report: tables, the summary in words, the figures, and the
``neuromap validate`` output folder (``crossval.json``, ``crossval.md``/``.html``, ``runs.npz``).

The measures themselves are :mod:`neuromap.crossval.compare`'s, the per-population ones of an
imported network :mod:`neuromap.crossval.layers`' (shown, line and table, for every population: a
hidden layer's disagreement is one too), the targets and the verdict
:mod:`neuromap.crossval.verdict`'s; the figures :mod:`neuromap.report.figures`'s (raster with
disagreements circled, overlaid membrane traces with disagreement steps marked, |dv| per backend).
v's unit follows the model (mV, or "units of v" for a dimensionless graph:
:func:`neuromap.crossval.compare.near_threshold`), in the words as in the tables.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from neuromap.crossval.compare import VOLTS, near_threshold
from neuromap.crossval.verdict import TARGETS, check_of
from neuromap.snn.backend import SnnRun


def pairs_table(result: dict):
    import pandas as pd

    rows = []
    for p in result["pairs"]:
        t = p["totals"]
        v = p.get("v") or {"unit": "mV", **p["v_mV"]}     # (a crossval.json from before "v")
        rows.append({"a": p["a"], "b": p["b"], "identical": "yes" if p["identical_spikes"] else "no",
                     "spikes a": t["a_spikes"], "spikes b": t["b_spikes"], "matches": t["matches"],
                     "misses": t["misses"], "extras": t["extras"],
                     "within ±1": p["within"]["pm1"]["recall"], "extra ±1": p["within"]["pm1"]["extra"],
                     "within ±2": p["within"]["pm2"]["recall"],
                     "van Rossum": p["van_rossum"]["total"],
                     f"v max |d| {v['unit']}": v["max_abs"], f"v RMS {v['unit']}": v["rms"],
                     "v max rel": v["max_rel"],
                     "same gait": {True: "yes", False: "no"}.get(p.get("same_gait_accuracy"), "-"),
                     "target": _verdict_cell(check_of(result.get("verdict"), p["a"], p["b"]))})
    return pd.DataFrame(rows)


def _verdict_cell(c: dict | None) -> str:
    return "-" if c is None else f"{c['target']}: {'met' if c['meets'] else 'FAILED'}"


def layers_table(result: dict):
    """One row per population x backend of an imported network (``result["network"]``), every
    backend against the first: spikes, identity, +-1-step agreement and the target's verdict."""
    import pandas as pd

    net = result.get("network") or {}
    ref = net.get("reference")
    rows = []
    for name, lay in net.get("populations", {}).items():
        for b, n in lay["spikes"].items():
            w = lay[f"within_1_step_of_{ref}"][b]
            rows.append({"population": name, "kind": lay["kind"], "neurons": lay["n"],
                         "output": "yes" if name == net["output"] else "no", "backend": b,
                         f"spikes {ref}": lay["spikes"][ref], "spikes": n,
                         "identical": "yes" if lay[f"identical_to_{ref}"][b] else "no",
                         "matched ±1": w["matched"], "within ±1": w["recall"], "extra ±1": w["extra"],
                         "target": "(reference)" if b == ref else _verdict_cell(
                             check_of(result.get("verdict"), ref, b, None if name == net["output"] else name))})
    return pd.DataFrame(rows)


def gait_table(result: dict):
    import pandas as pd

    rows = []
    for name, b in result["backends"].items():
        g = b["gait"] or {}
        rows.append({"backend": name, "spikes": b["spikes"], "movements": g.get("movements"), "hits": g.get("hits"),
                     "false spikes": g.get("false_spikes"), "hit rate": g.get("hit_rate"),
                     "median latency s": g.get("latency_median_s")})
    return pd.DataFrame(rows)


def disagreements_table(result: dict, limit: int = 40):
    import pandas as pd

    key, _, unit = near_threshold(result["params"].get("v_unit", VOLTS))
    rows = []
    for p in result["pairs"]:
        for d in p["disagreements"][:limit]:
            rows.append({"a": p["a"], "b": p["b"], "neuron": d["neuron"], "step": d["step"], "time s": d["time_s"],
                         "kind": d["kind"] + (" (b missed a's spike)" if d["kind"] == "miss" else " (b only)"),
                         "nearest other spike (steps)": d["nearest_offset_steps"],
                         "silent run": "refractory" if d.get("silent_refractory") else (
                             f"{d[key]:.3g} {unit} below threshold" if key in d else "-")})
    return pd.DataFrame(rows)


def _within_words(w: dict, a: str, na: int, b: str, nb: int) -> str:
    """The +-1-step agreement of ``b`` with the reference ``a`` in words (a silent a: none)."""
    if na == 0:
        return f"0.0% within ±1 step ({a} fired none; all {nb} of {b}'s spikes extra)" if nb else \
            "both silent"
    return f"{100 * w['recall']:.1f}% within ±1 step ({100 * w['extra']:.1f}% extra)"


def _verdict_words(c: dict | None) -> str:
    """A check of :func:`neuromap.crossval.verdict.judge` in words ("" when not judged)."""
    if c is None:
        return ""
    if c["meets"]:
        return f"; meets its target ({c['target']})"
    return f"; FAILS its target {c['target']} ({TARGETS[c['target']]})"


def summary_lines(result: dict) -> list[str]:
    """One line per pair, in words; for an imported network one per population (every backend
    against the first, hidden layers included); and the verdict (when judged)."""
    out = []
    verdict = result.get("verdict")
    _, near, unit = near_threshold(result["params"].get("v_unit", VOLTS))
    for p in result["pairs"]:
        t = p["totals"]
        if p["identical_spikes"]:
            s = f"{p['a']} vs {p['b']}: identical spike steps ({t['a_spikes']} spikes)"
        else:
            k = p["disagreement_kinds"]
            pm1 = _within_words(p["within"]["pm1"], p["a"], t["a_spikes"], p["b"], t["b_spikes"])
            s = (f"{p['a']} vs {p['b']}: {t['matches']} of {t['a_spikes']} spikes at the same step, {t['misses']} missed, "
                 f"{t['extras']} extra; {pm1}; "
                 f"of {p['n_disagreements']} disagreements {k['shifted_le2']} are a spike shifted by 1-2 steps, "
                 f"{k['near_threshold']} where the silent run was within {near:g} {unit} of threshold, "
                 f"{k['shifted_more']} shifted further, {k['other']} unpaired")
        v = p.get("v") or {"unit": "mV", **p["v_mV"]}
        if v["max_abs"] is not None:
            s += f"; v max |dv| {v['max_abs']:.3g} {v['unit']} (rel {v['max_rel']:.2g})"
        out.append(s + _verdict_words(check_of(verdict, p["a"], p["b"])))
    net = result.get("network")
    if net:
        ref = net["reference"]
        for name, lay in net["populations"].items():
            na, parts = lay["spikes"][ref], []
            for b, nb in lay["spikes"].items():
                if b == ref:
                    continue
                words = "identical" if lay[f"identical_to_{ref}"][b] else \
                    _within_words(lay[f"within_1_step_of_{ref}"][b], ref, na, b, nb)
                parts.append(f"{b} {nb} ({words}"
                             + _verdict_words(check_of(verdict, ref, b, None if name == net["output"] else name))
                             + ")")
            role = "output" if name == net["output"] else "hidden"
            out.append(f"population {name} ({role}, {lay['kind']}, {lay['n']} neurons): {ref} {na} spikes"
                       + (": " + ", ".join(parts) if parts else ""))
    if verdict:
        bad = [c for c in verdict["checks"] if not c["meets"]]
        out.append(f"verdict: {len(bad)} of {len(verdict['checks'])} checks FAIL their target" if bad else
                   f"verdict: the backends agree (all {len(verdict['checks'])} checks meet their target)")
    return out


def add_to_report(report, result: dict, runs: Mapping[str, SnnRun], *, movements=None, prefix: str = "crossval",
                  level: int = 2) -> None:
    """Add the cross-validation section (text, tables, raster and trace figures) to ``report``
    (a :class:`neuromap.report.page.Report`)."""
    from neuromap.report.figures import raster_figure, traces_figure

    names = list(runs)
    dt = result["dt"]
    report.heading("Cross-validation of the backends", level)
    lines = [f"Backends run on the same {result['n_steps']} input frames ({result['n_steps'] * dt:.2f} s): "
             + ", ".join(f"`{k}`" for k in names) + "."]
    for k, why in result.get("missing", {}).items():
        lines.append(f"- `{k}` not compared: {why}")
    for k, a in (result.get("andpool") or {}).items():
        if a.get("ran_in") == "lava":
            lines.append(f"- `{k}`: one Lava network from events to spikes, Andpool as {a['form']} "
                         f"({a['lava_processes']} Lava processes); its I10 frames "
                         + ("equal the host's" if a.get("i10_equal_host") else "DIFFER from the host's"))
    report.text("\n\n".join(lines[:1]) + ("\n\n" + "\n".join(lines[1:]) if len(lines) > 1 else ""))
    report.text("\n".join(f"- {s}" for s in summary_lines(result)))
    report.text(
        "Measures, pair (a, b) with a as the reference: *matches* = spikes at the same step, *misses* = a "
        "fired and b did not at that step, *extras* = b fired and a did not; *within ±k* = share of a's spikes "
        "matched one-to-one by a spike of b at most k steps away, *extra ±k* = b's unmatched spikes relative to "
        f"a's count; van Rossum distance with tau = {result['params']['van_rossum_tau_s']} s, normalised so "
        "that one unmatched spike counts 1; membrane differences over all steps and neurons. Targets: "
        + "; ".join(f"*{k}*: {v}" for k, v in TARGETS.items()) + ".")
    report.table(f"{prefix} pairs", pairs_table(result), caption="every pair of backends, same input frames")
    if result.get("network"):
        report.table(f"{prefix} layers", layers_table(result),
                     caption=f"every population of the network, each backend against {result['network']['reference']}")
    if any(b["gait"] for b in result["backends"].values()):
        report.table(f"{prefix} gait", gait_table(result), caption="gait accuracy of each backend against the ground truth")
    lc = result.get("loihi_check")
    if lc:
        if lc.get("done"):
            verdict = "identical" if lc["identical"] else "DIFFERENT"
            report.text(f"**Loihi check** (Lava fixed point vs brian2-loihi, same integer parameters "
                        f"{lc['params']}): u, v and spikes {verdict} step by step "
                        f"(u: {lc['u']['n_differ']} steps differ, v: {lc['v']['n_differ']}, spikes: "
                        f"{lc['spikes']['n_differ']}); {lc['n_spikes']} spikes, max |u| {lc['max_abs_u']}, max |v| {lc['max_abs_v']}.")
        else:
            report.text(f"**Loihi check** not done: {lc.get('why')}")
    movements_ok = movements if movements is not None and len(movements) else None
    raster_figure(runs, result, dt, report.figure_path(f"{prefix} raster"), movements=movements_ok)
    report.figure(f"{prefix} raster", f"output spikes of every backend; red circles: disagreement with {names[0]}")
    traces_figure(runs, result, dt, report.figure_path(f"{prefix} traces"), v_thresh=result["params"]["v_thresh"])
    report.figure(f"{prefix} traces", f"membrane potentials overlaid and their difference to {names[0]}; "
                  "red lines: steps of spike disagreements")
    _, near, unit = near_threshold(result["params"].get("v_unit", VOLTS))
    dt_ = disagreements_table(result)
    if len(dt_):
        report.table(f"{prefix} disagreements", dt_,
                     caption="where spikes differ (first 40 per pair); 'silent run' is the run without a spike at that "
                             "step: refractory (it had fired shortly before: the same spike, shifted), or how far below "
                             f"threshold it was (under {near:g} {unit}: rounding/quantization; more: a model difference)")


def write(out_dir, result: dict, runs: Mapping[str, SnnRun], *, movements=None, title: str = "Cross-validation") -> Path:
    """Write ``crossval.json``, ``crossval.md``/``.html`` (+ ``tables/``, ``figures/``) and
    ``runs.npz`` (spikes, v, g of every backend) into ``out_dir`` atomically; returns the folder."""
    from neuromap.report.page import Report

    rep = Report(title, out_dir)
    try:
        add_to_report(rep, result, runs, movements=movements)
        rep.out.write_json("crossval.json", result)
        arrays = {}
        for k, r in runs.items():
            key = k.replace("-", "_")
            arrays.update({f"spikes_{key}": r.spikes, f"v_{key}": r.v, f"g_{key}": r.g})
        with open(rep.out.path("runs.npz"), "wb") as f:
            np.savez_compressed(f, **arrays)
        return rep.write("crossval")
    except BaseException:
        rep.discard()
        raise
