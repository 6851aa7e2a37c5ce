r"""Cross-validation of backend runs: the same input frames, every pair of backends compared.

Given ``runs = {backend: SnnRun}`` (same frames, same weights), :func:`compare` measures for
each ordered pair (a, b) -- a is the earlier backend in ``runs``, taken as the reference:

* **identical spike steps** per neuron: *matches* (a step where both fired), *misses* (a fired,
  b not, at that step), *extras* (b fired, a not);
* **agreement within +-k steps** (k = 1, 2): a one-to-one matching of a's and b's spikes of each
  neuron with ``|step_a - step_b| <= k`` (greedy in time order, which is maximal for this
  interval matching); ``recall_k`` = matched / spikes of a, ``extra_k`` = (spikes of b -
  matched) / spikes of a (b's spikes that match none of a's, relative to a's count);
* **van Rossum distance** (tau = :data:`VAN_ROSSUM_TAU_S` = 0.2 s unless given): each spike
  train convolved with ``exp(-t/tau) H(t)``; ``D^2 = (2/tau) * integral (f_a - f_b)^2 dt``,
  which in closed form is ``sum_ij e^{-|a_i-a_j|/tau} + sum_ij e^{-|b_i-b_j|/tau} - 2 sum_ij
  e^{-|a_i-b_j|/tau}``. Normalised so that one unmatched spike gives D = 1; a spike moved by one
  40 ms step gives ``sqrt(2 (1 - e^{-0.04/0.2})) = 0.43``. Per neuron and in total (root of the
  sum of squares);
* **membrane potential**: ``max |v_b - v_a|`` and RMS over all steps and neurons, in mV, and
  the largest relative difference ``|v_b - v_a| / |v_a|``; the same for g (absolute and relative);
* **gait accuracy** of each backend when ground-truth movements are given
  (:func:`neuromap.task.metrics.score`, or any ``score_fn(spikes, movements, dt) -> dict``), and
  whether the pair scores the same.

Each disagreement is listed where it happens (neuron, step, time, miss/extra, the offset of the
nearest spike of the other run, and for the run that did not fire at that step whether it was
refractory after a spike of its own -- the same spike shifted -- or else how far below threshold
it was: a miss within :data:`NEAR_THRESHOLD_MV` is a rounding or quantization effect, a far one a
model difference); ``disagreement_kinds`` counts them: shifted by <= 2 steps, a miss within
:data:`NEAR_THRESHOLD_MV` of threshold, shifted further (nearest spike of the other run within the
refractory period, default 10 steps), unpaired. (Misses and extras both have a silent run.) :func:`add_to_report` puts tables and figures (raster with disagreements circled,
overlaid membrane traces with disagreement steps marked, |dv| per backend) into a
:class:`neuromap.report.page.Report`; :func:`write` writes ``crossval.json`` and that report.
"""
from __future__ import annotations

from itertools import combinations
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from neuromap.snn.reference import SnnRun

VAN_ROSSUM_TAU_S = 0.2
TOLERANCES = (1, 2)
MAX_LISTED = 200  # disagreements listed per pair in crossval.json
NEAR_THRESHOLD_MV = 0.5  # a silent run this close below threshold: a rounding/quantization effect


# ---------------------------------------------------------------------------------------------
# spike-train measures (plain functions on step arrays)

def match_within(a: np.ndarray, b: np.ndarray, k: int) -> int:
    """Size of a maximal one-to-one matching of sorted steps ``a`` and ``b`` with |a_i - b_j| <= k."""
    i = j = m = 0
    a = np.sort(np.asarray(a))
    b = np.sort(np.asarray(b))
    while i < len(a) and j < len(b):
        if b[j] < a[i] - k:
            j += 1
        elif b[j] > a[i] + k:
            i += 1
        else:
            m += 1
            i += 1
            j += 1
    return m


def van_rossum(a_s: np.ndarray, b_s: np.ndarray, tau: float) -> float:
    """van Rossum distance between spike times ``a_s`` and ``b_s`` (seconds); see module docstring."""
    a_s = np.asarray(a_s, dtype=np.float64)
    b_s = np.asarray(b_s, dtype=np.float64)

    def k(x, y):
        if len(x) == 0 or len(y) == 0:
            return 0.0
        return float(np.exp(-np.abs(x[:, None] - y[None, :]) / tau).sum())

    d2 = k(a_s, a_s) + k(b_s, b_s) - 2.0 * k(a_s, b_s)
    return float(np.sqrt(max(d2, 0.0)))


def _nearest_offset(step: int, others: np.ndarray) -> int | None:
    if len(others) == 0:
        return None
    d = others - step
    return int(d[np.argmin(np.abs(d))])


# ---------------------------------------------------------------------------------------------
# comparison

def compare_pair(a: SnnRun, b: SnnRun, dt: float, *, v_thresh: float | None = None,
                 refractory_steps: int | None = None, tau_vr: float = VAN_ROSSUM_TAU_S, names=("a", "b")) -> dict:
    """All pairwise measures of run ``b`` against run ``a`` (see module docstring)."""
    if a.spikes.shape != b.spikes.shape:
        raise ValueError(f"runs have different shapes {a.spikes.shape} and {b.spikes.shape}")
    T, n = a.spikes.shape
    per = []
    dis = []
    tot = {"a_spikes": 0, "b_spikes": 0, "matches": 0, "misses": 0, "extras": 0}
    matched = {k: 0 for k in TOLERANCES}
    vr = []
    for j in range(n):
        sa, sb = np.flatnonzero(a.spikes[:, j]), np.flatnonzero(b.spikes[:, j])
        both = np.intersect1d(sa, sb)
        miss = np.setdiff1d(sa, sb)
        extra = np.setdiff1d(sb, sa)
        row = {"neuron": j + 1, "a_spikes": len(sa), "b_spikes": len(sb), "matches": len(both),
               "misses": len(miss), "extras": len(extra)}
        for key in tot:
            tot[key] += row[key]
        for k in TOLERANCES:
            m = match_within(sa, sb, k)
            row[f"matched_pm{k}"] = m
            matched[k] += m
        row["van_rossum"] = van_rossum(sa * dt, sb * dt, tau_vr)
        vr.append(row["van_rossum"])
        per.append(row)
        for kind, steps, other, quiet in (("miss", miss, sb, b), ("extra", extra, sa, a)):
            for s in steps:
                d = {"neuron": j + 1, "step": int(s), "time_s": round(float(s * dt), 6), "kind": kind,
                     "nearest_offset_steps": _nearest_offset(int(s), other)}
                own = np.flatnonzero(quiet.spikes[:max(0, s), j])
                clamped = (refractory_steps is not None and len(own) > 0 and s - own[-1] <= refractory_steps)
                d["silent_refractory"] = bool(clamped)  # the silent run was clamped after its own spike
                if v_thresh is not None and quiet.v.shape == (T, n) and not clamped:
                    # how far below threshold the run that did not fire was at that step (mV)
                    d["silent_margin_mV"] = float((v_thresh - quiet.v[s, j]) * 1e3)
                dis.append(d)
    dis.sort(key=lambda d: (d["step"], d["neuron"]))
    kinds = {"shifted_le2": 0, "shifted_more": 0, "near_threshold": 0, "other": 0}
    far = refractory_steps if refractory_steps is not None else 10
    for d in dis:
        off = d["nearest_offset_steps"]
        if off is not None and abs(off) <= 2:
            kinds["shifted_le2"] += 1
        elif d.get("silent_margin_mV") is not None and d["silent_margin_mV"] < NEAR_THRESHOLD_MV:
            kinds["near_threshold"] += 1
        elif off is not None and abs(off) <= far:
            kinds["shifted_more"] += 1
        else:
            kinds["other"] += 1
    na = max(tot["a_spikes"], 1)
    within = {}
    for k in TOLERANCES:
        within[f"pm{k}"] = {"matched": matched[k], "recall": matched[k] / na if tot["a_spikes"] else 1.0,
                            "extra": (tot["b_spikes"] - matched[k]) / na if tot["a_spikes"] else float(tot["b_spikes"] > 0)}
    out = {"a": names[0], "b": names[1], "identical_spikes": bool(np.array_equal(a.spikes, b.spikes)),
           "totals": tot, "within": within, "per_neuron": per,
           "van_rossum": {"tau_s": tau_vr, "total": float(np.sqrt(np.sum(np.square(vr)))), "per_neuron": vr},
           "disagreements": dis[:MAX_LISTED], "n_disagreements": len(dis), "disagreement_kinds": kinds}
    out["v_mV"] = _trace_diff(a.v, b.v, 1e3)
    out["g"] = _trace_diff(a.g, b.g, 1.0)
    return out


def _trace_diff(x: np.ndarray, y: np.ndarray, scale: float) -> dict:
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.size == 0:
        return {"max_abs": None, "rms": None, "max_rel": None, "per_neuron_max_abs": None}
    d = np.abs(y - x)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(d == 0, 0.0, d / np.abs(x))
    return {"max_abs": float(d.max() * scale), "rms": float(np.sqrt(np.mean(d ** 2)) * scale),
            "max_rel": float(np.nanmax(rel)), "per_neuron_max_abs": (d.max(axis=0) * scale).tolist()}


def _default_score(spikes, movements, dt) -> dict:
    from neuromap.task.metrics import score

    return score(spikes, movements, dt).to_dict()


def compare(runs: Mapping[str, SnnRun], dt: float, *, movements=None, v_thresh: float | None = None,
            refractory_steps: int | None = None, score_fn: Callable | None = None, tau_vr: float = VAN_ROSSUM_TAU_S,
            notes: Mapping | None = None) -> dict:
    """Compare every pair of ``runs`` (insertion order; the first of a pair is its reference).

    ``movements``: ground truth (MOVEMENT_DTYPE rows) for gait accuracy, scored with ``score_fn``
    (default :func:`neuromap.task.metrics.score`). ``notes``: backend -> why it is missing, kept in the
    result. Returns a JSON-ready dict (the content of ``crossval.json``)."""
    names = list(runs)
    if not names:
        raise ValueError("no runs to compare")
    shapes = {runs[k].spikes.shape for k in names}
    if len(shapes) != 1:
        raise ValueError(f"runs cover different inputs: spike arrays of shapes {sorted(shapes)}")
    T, n = runs[names[0]].spikes.shape
    score_fn = score_fn or _default_score
    backends = {}
    for k in names:
        r = runs[k]
        backends[k] = {"spikes": int(r.spikes.sum()), "spikes_per_neuron": r.spikes.sum(axis=0).astype(int).tolist(),
                       "gait": score_fn(r.spikes, movements, dt) if movements is not None else None}
    pairs = []
    for a, b in combinations(names, 2):
        p = compare_pair(runs[a], runs[b], dt, v_thresh=v_thresh, refractory_steps=refractory_steps, tau_vr=tau_vr,
                         names=(a, b))
        if movements is not None:
            ga, gb = backends[a]["gait"], backends[b]["gait"]
            p["same_gait_accuracy"] = all(ga.get(k) == gb.get(k) for k in ("hits", "false_spikes", "movements"))
        pairs.append(p)
    return {"n_steps": int(T), "n_neurons": int(n), "dt": float(dt), "backends": backends,
            "missing": dict(notes or {}),
            "params": {"van_rossum_tau_s": tau_vr, "tolerances_steps": list(TOLERANCES),
                       "v_thresh": v_thresh, "refractory_steps": refractory_steps,
                       "reference_of_a_pair": "the earlier backend (a)"},
            "pairs": pairs}


def pair(result: dict, a: str, b: str) -> dict | None:
    """The comparison of ``a`` and ``b`` in ``result`` (either order given; returned as stored)."""
    for p in result["pairs"]:
        if {p["a"], p["b"]} == {a, b}:
            return p
    return None


# ---------------------------------------------------------------------------------------------
# the Loihi check: Lava fixed-point integer traces vs brian2-loihi

def loihi_check(frames: np.ndarray, w: np.ndarray, fixed_run: SnnRun) -> dict:
    """Re-run the integer parameters of a ``lava-fixed`` run (``fixed_run.raw``: u, v, mapping)
    on brian2-loihi and compare u, v and spikes step by step (must be identical).

    The Lava fixed backend uses Lava's ``du`` register (Loihi adds ``ds_offset`` 1) and feeds
    frame k into u[k] (its Dense delay is absorbed), so brian2-loihi runs with ``du_offset=1`` and
    ``delay=0``."""
    from neuromap.loihi.emulation import compare_integer_runs, run_loihi_emulation
    from neuromap.loihi.mapping import LoihiMapping

    raw = getattr(fixed_run, "raw", None)
    if not raw or "mapping" not in raw:
        return {"done": False, "why": "the lava-fixed run carries no integer traces"}
    mp = dict(raw["mapping"])
    m = LoihiMapping(**mp)
    mant = m.quantize(w)
    params = {"weight_exp": m.weight_exp, "du": m.du, "du_offset": 1, "dv": m.dv, "vth": m.vth,
              "refractory_steps": m.refractory_steps, "delay": 0}
    emu = run_loihi_emulation(frames, mant, **params)
    res = compare_integer_runs({"u": raw["u"], "v": raw["v"], "spikes": fixed_run.spikes}, emu)
    res.update(done=True, params=params, n_spikes=int(emu["spikes"].sum()),
               max_abs_u=int(np.abs(emu["u"]).max(initial=0)), max_abs_v=int(np.abs(emu["v"]).max(initial=0)))
    return res


# ---------------------------------------------------------------------------------------------
# figures and report

def _disagreement_steps(result: dict, ref: str) -> dict:
    """backend -> list of (neuron 0-based, step, kind) where it disagrees with ``ref``."""
    out = {}
    for p in result["pairs"]:
        if p["a"] == ref:
            out[p["b"]] = [(d["neuron"] - 1, d["step"], d["kind"]) for d in p["disagreements"]]
    return out


def raster_figure(runs: Mapping[str, SnnRun], result: dict, dt: float, path, *, movements=None, ref=None) -> None:
    """Output spikes of every backend, one sub-row per backend inside each neuron's row; spikes
    that disagree with the reference backend circled red; ground-truth movements shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(runs)
    ref = ref or names[0]
    T, n = runs[names[0]].spikes.shape
    dis = _disagreement_steps(result, ref)
    fig, ax = plt.subplots(figsize=(11, 1.0 + 0.55 * n))
    colors = plt.cm.tab10(np.arange(len(names)))
    if movements is not None:
        for mv in movements:
            ax.broken_barh([(mv["start_us"] / 1e6, (mv["end_us"] - mv["start_us"]) / 1e6)],
                           (mv["leg"] - 0.45, 0.9), color="0.9", zorder=0)
    for b, name in enumerate(names):
        off = -0.35 + 0.7 * (b + 0.5) / len(names)
        k, j = np.nonzero(runs[name].spikes)
        ax.scatter(k * dt, j + 1 + off, marker="|", s=60, color=colors[b], label=name, zorder=2)
        d = dis.get(name, [])
        if d:
            # a miss sits on the reference's sub-row step, an extra on this backend's
            ref_off = -0.35 + 0.7 * 0.5 / len(names)
            xs = [s * dt for (_, s, _) in d]
            ys = [jj + 1 + (off if kind == "extra" else ref_off) for (jj, _, kind) in d]
            ax.scatter(xs, ys, s=120, facecolors="none", edgecolors="red", linewidths=1.2, zorder=3)
    ax.scatter([], [], s=120, facecolors="none", edgecolors="red", label=f"disagrees with {ref}")
    ax.set_yticks(range(1, n + 1))
    ax.set_ylim(0.4, n + 0.6)
    ax.invert_yaxis()
    ax.set_xlim(0, T * dt)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("neuron (leg)")
    ax.legend(loc="upper right", fontsize=7, ncol=len(names) + 1)
    ax.set_title("output spikes per backend" + (" (grey: ground-truth movements)" if movements is not None else ""),
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def traces_figure(runs: Mapping[str, SnnRun], result: dict, dt: float, path, *, v_thresh=None, ref=None) -> None:
    """Left: membrane potential (mV) of each neuron, every backend overlaid. Right: |v - v_ref|
    (mV, log scale) of each backend. Red ticks: steps where a backend's spikes disagree with the
    reference's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullLocator

    names = list(runs)
    ref = ref or names[0]
    T, n = runs[names[0]].spikes.shape
    t = np.arange(T) * dt
    dis = _disagreement_steps(result, ref)
    colors = plt.cm.tab10(np.arange(len(names)))
    styles = ["-", "--", ":", "-."]
    fig, axes = plt.subplots(n, 2, figsize=(12, 1.5 * n + 0.8), sharex=True, squeeze=False)
    for j in range(n):
        ax, axd = axes[j]
        any_diff = False
        for b, name in enumerate(names):
            ax.plot(t, runs[name].v[:, j] * 1e3, styles[b % 4], color=colors[b], lw=0.9, label=name)
            if name != ref:
                d = np.abs(runs[name].v[:, j] - runs[ref].v[:, j]) * 1e3
                any_diff |= bool((d > 0).any())
                axd.plot(t, np.where(d > 0, d, np.nan), color=colors[b], lw=0.8, label=name)
        steps = sorted({s for name in names for (jj, s, _) in dis.get(name, []) if jj == j})
        if steps:
            for a_ in (ax, axd):
                a_.vlines(np.array(steps) * dt, 0, 1, transform=a_.get_xaxis_transform(), color="red", lw=0.6,
                          alpha=0.6)
        if v_thresh is not None:
            ax.axhline(v_thresh * 1e3, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(f"n{j + 1} mV", fontsize=8)
        axd.set_ylabel("|dv| mV", fontsize=8)
        ax.tick_params(labelsize=7)
        axd.tick_params(labelsize=7)
        if any_diff:
            axd.set_yscale("log")
            axd.yaxis.set_major_locator(LogLocator(numticks=4))
            axd.yaxis.set_minor_locator(NullLocator())
        else:
            axd.text(0.5, 0.5, "identical traces", transform=axd.transAxes, ha="center", va="center", fontsize=8)
    axes[0][0].legend(fontsize=7, ncol=len(names), loc="upper right")
    if len(names) > 1:
        axes[0][1].legend(fontsize=7, ncol=len(names) - 1, loc="upper right")
    axes[0][0].set_title("membrane potential (dashed grey: threshold; red: spike disagreements)", fontsize=9)
    axes[0][1].set_title(f"|v - v[{ref}]| (empty: identical)", fontsize=9)
    axes[-1][0].set_xlabel("time (s)")
    axes[-1][1].set_xlabel("time (s)")
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.05, top=0.96, wspace=0.18, hspace=0.12)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def pairs_table(result: dict):
    import pandas as pd

    rows = []
    for p in result["pairs"]:
        t = p["totals"]
        rows.append({"a": p["a"], "b": p["b"], "identical": "yes" if p["identical_spikes"] else "no",
                     "spikes a": t["a_spikes"], "spikes b": t["b_spikes"], "matches": t["matches"],
                     "misses": t["misses"], "extras": t["extras"],
                     "within ±1": p["within"]["pm1"]["recall"], "extra ±1": p["within"]["pm1"]["extra"],
                     "within ±2": p["within"]["pm2"]["recall"],
                     "van Rossum": p["van_rossum"]["total"],
                     "v max |d| mV": p["v_mV"]["max_abs"], "v RMS mV": p["v_mV"]["rms"],
                     "v max rel": p["v_mV"]["max_rel"],
                     "same gait": {True: "yes", False: "no"}.get(p.get("same_gait_accuracy"), "-")})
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

    rows = []
    for p in result["pairs"]:
        for d in p["disagreements"][:limit]:
            rows.append({"a": p["a"], "b": p["b"], "neuron": d["neuron"], "step": d["step"], "time s": d["time_s"],
                         "kind": d["kind"] + (" (b missed a's spike)" if d["kind"] == "miss" else " (b only)"),
                         "nearest other spike (steps)": d["nearest_offset_steps"],
                         "silent run": "refractory" if d.get("silent_refractory") else (
                             f"{d['silent_margin_mV']:.3g} mV below threshold" if "silent_margin_mV" in d else "-")})
    return pd.DataFrame(rows)


def summary_lines(result: dict) -> list[str]:
    """One line per pair, in words."""
    out = []
    for p in result["pairs"]:
        t = p["totals"]
        if p["identical_spikes"]:
            s = f"{p['a']} vs {p['b']}: identical spike steps ({t['a_spikes']} spikes)"
        else:
            s = (f"{p['a']} vs {p['b']}: {t['matches']} of {t['a_spikes']} spikes at the same step, {t['misses']} missed, "
                 f"{t['extras']} extra; {100 * p['within']['pm1']['recall']:.1f}% within ±1 step "
                 f"({100 * p['within']['pm1']['extra']:.1f}% extra); of {p['n_disagreements']} disagreements "
                 f"{p['disagreement_kinds']['shifted_le2']} are a spike shifted by 1-2 steps, "
                 f"{p['disagreement_kinds']['near_threshold']} where the silent run was within {NEAR_THRESHOLD_MV} mV "
                 f"of threshold, "
                 f"{p['disagreement_kinds']['shifted_more']} shifted further, {p['disagreement_kinds']['other']} "
                 f"unpaired")
        if p["v_mV"]["max_abs"] is not None:
            s += f"; v max |dv| {p['v_mV']['max_abs']:.3g} mV (rel {p['v_mV']['max_rel']:.2g})"
        out.append(s)
    return out


def add_to_report(report, result: dict, runs: Mapping[str, SnnRun], *, movements=None, prefix: str = "crossval",
                  level: int = 2) -> None:
    """Add the cross-validation section (text, tables, raster and trace figures) to ``report``
    (a :class:`neuromap.report.page.Report`)."""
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
        "that one unmatched spike counts 1; membrane differences over all steps and neurons.")
    report.table(f"{prefix} pairs", pairs_table(result), caption="every pair of backends, same input frames")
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
    dt_ = disagreements_table(result)
    if len(dt_):
        report.table(f"{prefix} disagreements", dt_,
                     caption="where spikes differ (first 40 per pair); 'silent run' is the run without a spike at that "
                             "step: refractory (it had fired shortly before: the same spike, shifted), or how far below "
                             "threshold it was (a fraction of a mV: rounding/quantization; mV: a model difference)")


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
