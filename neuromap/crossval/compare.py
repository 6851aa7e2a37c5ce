r"""Cross-validation of backend runs: the same input frames, every pair of backends compared.

Given ``runs = {backend: SnnRun}`` (same frames, same weights), :func:`compare` measures for
each ordered pair (a, b) -- a is the earlier backend in ``runs``, taken as the reference:

* **identical spike steps** per neuron: *matches* (a step where both fired), *misses* (a fired,
  b not, at that step), *extras* (b fired, a not);
* **agreement within +-k steps** (k = 1, 2): a one-to-one matching of a's and b's spikes of each
  neuron with ``|step_a - step_b| <= k`` (greedy in time order, which is maximal for this
  interval matching); ``recall_k`` = matched / spikes of a, ``extra_k`` = (spikes of b -
  matched) / spikes of a (b's spikes that match none of a's, relative to a's count)
  (:func:`agreement`; a silent a against a b that fired is recall 0, extra 1: disagreement, not a
  vacuous 100 %); whether a pair meets its backends' target is :mod:`neuromap.crossval.verdict`;
* **van Rossum distance** (tau = :data:`VAN_ROSSUM_TAU_S` = 0.2 s unless given): each spike
  train convolved with ``exp(-t/tau) H(t)``; ``D^2 = (2/tau) * integral (f_a - f_b)^2 dt``,
  which in closed form is ``sum_ij e^{-|a_i-a_j|/tau} + sum_ij e^{-|b_i-b_j|/tau} - 2 sum_ij
  e^{-|a_i-b_j|/tau}``. Normalised so that one unmatched spike gives D = 1; a spike moved by one
  40 ms step gives ``sqrt(2 (1 - e^{-0.04/0.2})) = 0.43``. Per neuron and in total (root of the
  sum of squares);
* **membrane potential**: ``max |v_b - v_a|`` and RMS over all steps and neurons, and the
  largest relative difference ``|v_b - v_a| / |v_a|`` (``v``, with its ``unit``); the same for g
  (absolute and relative). The unit follows the model (``v_unit``): neuromap's conductance model
  (and a graph it exported) holds v in volts, reported in mV (also as ``v_mV``, as before); a
  network imported from a foreign NIR graph holds v in the graph's own units (``v_unit`` None:
  "units of v", the numbers as they are, and ``v_mV``'s values None: they are no millivolts);
* **gait accuracy** of each backend when ground-truth movements are given
  (:func:`neuromap.task.metrics.score`, or any ``score_fn(spikes, movements, dt) -> dict``), and
  whether the pair scores the same.

Each disagreement is listed where it happens (neuron, step, time, miss/extra, the offset of the
nearest spike of the other run, and for the run that did not fire at that step whether it was
refractory after a spike of its own -- the same spike shifted -- or else how far below threshold
it was, ``silent_margin_mV`` in mV for a model in volts, ``silent_margin`` in units of v for a
dimensionless one: a miss within :data:`NEAR_THRESHOLD_MV` (the same number, 5e-4, in units of v
for a dimensionless model: :func:`near_threshold`) is a rounding or quantization effect, a far one a
model difference);
``disagreement_kinds`` counts them: shifted by <= 2 steps, a miss within that margin of threshold,
shifted further (nearest spike of the other run within the
refractory period, default 10 steps), unpaired. (Misses and extras both have a silent run.)

The lava-fixed run is checked against brian2-loihi in :mod:`neuromap.crossval.loihi_check`; the
tables, figures and report section are :mod:`neuromap.report.crossval` and
:mod:`neuromap.report.figures`; ``neuromap validate`` is :mod:`neuromap.workflows.validate`.
"""
from __future__ import annotations

from itertools import combinations
from typing import Callable, Mapping

import numpy as np

from neuromap.snn.backend import SnnRun

VAN_ROSSUM_TAU_S = 0.2
TOLERANCES = (1, 2)
MAX_LISTED = 200  # disagreements listed per pair in crossval.json
NEAR_THRESHOLD_MV = 0.5  # a silent run this close below threshold: a rounding/quantization effect
VOLTS = "V"              # v_unit of neuromap's own model


def v_scale(v_unit: str | None) -> tuple[str, float]:
    """(the unit v differences are reported in, the factor from v's own unit to it)."""
    return ("mV", 1e3) if v_unit == VOLTS else ("units of v", 1.0)


def near_threshold(v_unit: str | None) -> tuple[str, float, str]:
    """(the key of a disagreement's silent margin, the margin below which a silent run counts as
    near threshold, the unit both are in): 0.5 mV for a model in volts, the same number 5e-4 in
    units of v for a dimensionless one (there is no millivolt to speak of). One rule, read by the
    comparison and by the words and tables of the report."""
    if v_unit == VOLTS:
        return "silent_margin_mV", NEAR_THRESHOLD_MV, "mV"
    return "silent_margin", NEAR_THRESHOLD_MV * 1e-3, v_scale(v_unit)[0]


def agreement(matched: int, na: int, nb: int) -> dict:
    """``matched`` of run a's ``na`` spikes paired one-to-one with spikes of run b (``nb`` spikes):
    ``recall`` = matched / na and ``extra`` = b's unpaired spikes (nb - matched) / na. Where a fired
    nothing there is no share of it to recall: both silent is full agreement (recall 1, extra 0),
    b firing against a silent a none at all (recall 0, extra 1) -- spikes in one run and none in the
    other must read as disagreement, never as a vacuous 100 % within +-k."""
    if na:
        return {"matched": int(matched), "recall": matched / na, "extra": (nb - matched) / na}
    return {"matched": int(matched), "recall": float(nb == 0), "extra": float(nb > 0)}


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
                 refractory_steps: int | None = None, tau_vr: float = VAN_ROSSUM_TAU_S, names=("a", "b"),
                 v_unit: str | None = VOLTS) -> dict:
    """All pairwise measures of run ``b`` against run ``a`` (see module docstring); ``v_unit``: the
    unit of the runs' v ("V", neuromap's model) or None (dimensionless, a foreign NIR graph's)."""
    unit, scale = v_scale(v_unit)
    margin_key, near, _ = near_threshold(v_unit)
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
                    # how far below threshold the run that did not fire was at that step (mV or units of v)
                    d[margin_key] = float((v_thresh - quiet.v[s, j]) * scale)
                dis.append(d)
    dis.sort(key=lambda d: (d["step"], d["neuron"]))
    kinds = {"shifted_le2": 0, "shifted_more": 0, "near_threshold": 0, "other": 0}
    far = refractory_steps if refractory_steps is not None else 10
    for d in dis:
        off = d["nearest_offset_steps"]
        if off is not None and abs(off) <= 2:
            kinds["shifted_le2"] += 1
        elif d.get(margin_key) is not None and d[margin_key] < near:
            kinds["near_threshold"] += 1
        elif off is not None and abs(off) <= far:
            kinds["shifted_more"] += 1
        else:
            kinds["other"] += 1
    within = {f"pm{k}": agreement(matched[k], tot["a_spikes"], tot["b_spikes"]) for k in TOLERANCES}
    out = {"a": names[0], "b": names[1], "identical_spikes": bool(np.array_equal(a.spikes, b.spikes)),
           "totals": tot, "within": within, "per_neuron": per,
           "van_rossum": {"tau_s": tau_vr, "total": float(np.sqrt(np.sum(np.square(vr)))), "per_neuron": vr},
           "disagreements": dis[:MAX_LISTED], "n_disagreements": len(dis), "disagreement_kinds": kinds}
    out["v"] = {"unit": unit, **_trace_diff(a.v, b.v, scale)}
    out["v_mV"] = _trace_diff(a.v, b.v, 1e3) if v_unit == VOLTS else dict(NO_DIFF)   # no millivolts
    out["g"] = _trace_diff(a.g, b.g, 1.0)
    return out


NO_DIFF = {"max_abs": None, "rms": None, "max_rel": None, "per_neuron_max_abs": None}


def _trace_diff(x: np.ndarray, y: np.ndarray, scale: float) -> dict:
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.size == 0:
        return dict(NO_DIFF)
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
            notes: Mapping | None = None, v_unit: str | None = VOLTS) -> dict:
    """Compare every pair of ``runs`` (insertion order; the first of a pair is its reference).

    ``movements``: ground truth (MOVEMENT_DTYPE rows) for gait accuracy, scored with ``score_fn``
    (default :func:`neuromap.task.metrics.score`). ``notes``: backend -> why it is missing, kept in the
    result. ``v_unit``: the unit of the runs' v, "V" (neuromap's model; the default) or None (a
    network imported from a foreign NIR graph: ``Network.meta["v_unit"]``). Returns a JSON-ready
    dict (the content of ``crossval.json``)."""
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
                         names=(a, b), v_unit=v_unit)
        if movements is not None:
            ga, gb = backends[a]["gait"], backends[b]["gait"]
            p["same_gait_accuracy"] = all(ga.get(k) == gb.get(k) for k in ("hits", "false_spikes", "movements"))
        pairs.append(p)
    return {"n_steps": int(T), "n_neurons": int(n), "dt": float(dt), "backends": backends,
            "missing": dict(notes or {}),
            "params": {"van_rossum_tau_s": tau_vr, "tolerances_steps": list(TOLERANCES),
                       "v_thresh": v_thresh, "refractory_steps": refractory_steps,
                       "v_unit": v_unit, "v_reported_in": v_scale(v_unit)[0],
                       "near_threshold": near_threshold(v_unit)[1],
                       "reference_of_a_pair": "the earlier backend (a)"},
            "pairs": pairs}


def pair(result: dict, a: str, b: str) -> dict | None:
    """The comparison of ``a`` and ``b`` in ``result`` (either order given; returned as stored)."""
    for p in result["pairs"]:
        if {p["a"], p["b"]} == {a, b}:
            return p
    return None
