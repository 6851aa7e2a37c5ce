"""Backend fidelity on the random population: does every backend run a trained robot as numpy does?

For each robot (:func:`run_fidelity_robot`; seeds drawn as in :mod:`neuromap.workflows.population`)
the robot is rendered and trained on numpy exactly as the population benchmark trains it
(:func:`neuromap.workflows.population.train_robot`), then each gait's test recording (tripod, wave,
ripple re-cut from its training video: :func:`neuromap.workflows.population.gait_input`) runs on
every registered backend (:data:`neuromap.snn.backend.REGISTRY`) with the trained weights:

* ``numpy`` (the reference) and ``brian2`` on the host's I10 frames, as ``neuromap imitate
  --backend numpy|brian2`` runs them;
* ``lava`` and ``lava-fixed`` through the Lava pipeline from the recording's events (the Andpool
  in Lava, form ``andpool``, default ``logic``: :func:`neuromap.snn.lava_pipeline.backend_for`), as
  ``neuromap imitate --backend lava|lava-fixed`` runs them; the pipeline checks that its I10
  frames equal the host's. The lava-fixed spikes are also checked against its integer numpy twin
  (:func:`neuromap.loihi.mapping.loihi_run`, column ``equals_integer_twin``);
* ``cond-fixed``: the Loihi 2 integer conductance neuron (:mod:`neuromap.loihi.cond_fixed`) by its
  integer numpy twin :func:`~neuromap.loihi.cond_fixed.run_int` on the same I10 frames (the Lava
  ``CondLIFInt`` network equals it bit for bit, ``tests/test_cond_fixed.py``; it is not a
  registered backend, having no training pass).

The runs of one gait are compared with numpy by the cross-validation code
(:func:`neuromap.crossval.compare.compare`): spikes, numpy's spikes matched at the same step
(``exact``) and within +-1 step (``pm1``, a one-to-one matching), the other backend's spikes
matched by none of numpy's within +-1 step (``extra``), and each run's gait score (hits, false
spikes: :func:`neuromap.task.metrics.score`). One row per robot x gait x backend (:func:`run_rows`).

**Targets**, judged per robot (a robot meets a backend's target when all three gaits do):

* ``brian2``, ``lava``: identical to numpy, spike for spike (``arithmetic = "float"`` in the
  registry: these backends claim to restate the reference exactly);
* ``lava-fixed`` and ``cond-fixed``: >= 95 % of numpy's spikes within +-1 step and <= 5 % extra
  (issue 11's fixed-point target, :data:`neuromap.loihi.accuracy.TARGET_WITHIN1` and
  :data:`~neuromap.loihi.accuracy.TARGET_EXTRA`; issue 11 set it for the Loihi 2 conductance
  neuron, here it is asked of the Loihi 1 mapping ``lava-fixed`` too).

:func:`summarise` gives, per backend, the fraction of the compared robots meeting its target, and
the population's verdict: the float backends must be identical on every compared robot (bar 1.0:
one differing robot refutes "identical"), the fixed-point ones meet theirs on >= 95 % of them
(issue 10's population bar). A robot the leg estimator refuses has no test run and is not
compared (counted as ``refused``); a backend that fails on a robot fails that robot's target.
Nothing is written here; ``benchmarks/test_bench_population_fidelity.py`` writes the files.
"""
from __future__ import annotations

import os
import time

import numpy as np

from neuromap.loihi.accuracy import TARGET_EXTRA, TARGET_WITHIN1  # issue 11's fixed-point targets, per robot x gait
from neuromap.workflows.population import GAITS

#: the Loihi 2 integer conductance neuron's twin, compared beside the registered backends
COND = "cond-fixed"
#: the population's bars: the share of compared robots that must meet a backend's target
BAR_IDENTICAL = 1.0      # "identical to numpy" is refuted by a single robot
BAR_FIXED = 0.95         # issue 10's bar (neuromap.workflows.population.TARGETS["robot_fraction"])

RUN_COLUMNS = ("seed", "gait", "backend", "arithmetic", "target", "steps", "input_spikes", "numpy_spikes", "spikes",
               "identical", "exact_matched", "exact_pct", "pm1_matched", "pm1_pct", "extra_spikes", "extra_pct",
               "misses_exact", "extras_exact", "van_rossum", "v_max_abs_mV", "movements", "hits", "false_spikes",
               "same_gait_score", "meets_target", "andpool", "i10_equal_host", "equals_integer_twin", "cpu_s",
               "wall_s", "error")


def target_of(backend: str) -> str:
    """``reference`` (numpy), ``identical`` (the float backends) or ``within1`` (fixed point)."""
    from neuromap.snn.backend import REGISTRY

    if backend == "numpy":
        return "reference"
    if backend == COND or REGISTRY[backend].arithmetic == "fixed":
        return "within1"
    return "identical"


def meets(row: dict) -> bool:
    """Whether one robot x gait x backend row meets its backend's target (see the module docstring)."""
    if row.get("error"):
        return False
    t = row["target"]
    if t == "reference":
        return True
    if t == "identical":
        return bool(row["identical"])
    return row["pm1_pct"] >= 100 * TARGET_WITHIN1 and row["extra_pct"] <= 100 * TARGET_EXTRA


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (the Lava runs' supervised children
    and, through them, the Lava workers they wait for)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _run_backends(tr, rec, pre, backends, andpool: str) -> tuple[dict, dict, dict]:
    """Every backend of ``backends`` (numpy first) plus :data:`COND` on one gait recording.
    Returns (runs: name -> SnnRun, info: name -> dict of extra columns, errors: name -> text)."""
    from neuromap.lava_net.runner import DeadlinePassed
    from neuromap.snn import get_backend
    from neuromap.snn.backend import SnnRun
    from neuromap.snn.lava_pipeline import LAVA_BACKENDS, andpool_summary, backend_for

    cfg, w = tr.cfg, tr.result.w
    runs, info, errors = {}, {}, {}
    for name in backends:
        c0, t0 = _cpu(), time.perf_counter()
        extra = {}
        try:
            if name == COND:
                from neuromap.loihi.cond_fixed import map_cond, run_int

                p = map_cond(cfg, w)
                out = run_int(pre.flat, p.quantize(w), p)
                run = SnnRun(out["spikes"], p.volts(out["x"]), p.conductance(out["g"]))
            elif name in LAVA_BACKENDS:
                be, form = backend_for(name, rec, pre, cfg, andpool)
                run = be.run(pre.flat, w, cfg)
                a = andpool_summary(be, form)
                extra.update(andpool=f"{a['form']} ({a['ran_in']})", i10_equal_host=a.get("i10_equal_host"))
                if name == "lava-fixed":
                    from neuromap.loihi.mapping import loihi_run, map_model

                    m = map_model(cfg, w)
                    twin = loihi_run(pre.flat, m.quantize(w), m)[0]
                    extra["equals_integer_twin"] = bool(np.array_equal(np.asarray(twin, bool), run.spikes))
            else:
                run = (tr.backend if name == "numpy" else get_backend(name)).run(pre.flat, w, cfg)
                extra["andpool"] = "host"
        except DeadlinePassed:
            raise
        except Exception as exc:  # noqa: BLE001 - a failing backend fails its target on this robot
            errors[name] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            continue
        extra.update(cpu_s=round(_cpu() - c0, 2), wall_s=round(time.perf_counter() - t0, 2))
        runs[name] = SnnRun(np.asarray(run.spikes, bool), np.asarray(run.v, np.float64), np.asarray(run.g, np.float64))
        info[name] = extra
    return runs, info, errors


def run_rows(seed: int, gait: str, runs: dict, info: dict, errors: dict, cfg, movements, input_spikes: int) -> list[dict]:
    """The rows of one robot x gait: numpy's, then every other backend's comparison with numpy
    (:func:`neuromap.crossval.compare.compare`); a failed backend gets a row with its ``error``."""
    from neuromap.crossval.compare import compare, pair
    from neuromap.snn.backend import REGISTRY

    rows = []
    names = list(runs) + [b for b in errors if b not in runs]
    res = compare(runs, cfg.dt, movements=movements, v_thresh=cfg.v_thresh,
                  refractory_steps=cfg.refractory_steps) if "numpy" in runs else None
    ref_spikes = res["backends"]["numpy"]["spikes"] if res else None
    for name in names:
        row = {"seed": seed, "gait": gait, "backend": name,
               "arithmetic": "fixed" if name == COND else REGISTRY[name].arithmetic, "target": target_of(name),
               "steps": res["n_steps"] if res else None, "input_spikes": input_spikes, "numpy_spikes": ref_spikes,
               "error": errors.get(name, "" if res else "no numpy reference run")}
        row.update(info.get(name, {}))
        if name in runs and res:
            g = res["backends"][name]["gait"]
            row.update(spikes=res["backends"][name]["spikes"], movements=g["movements"], hits=g["hits"],
                       false_spikes=g["false_spikes"])
            if name == "numpy":
                n = row["spikes"]
                row.update(identical=True, exact_matched=n, exact_pct=100.0, pm1_matched=n, pm1_pct=100.0,
                           extra_spikes=0, extra_pct=0.0, misses_exact=0, extras_exact=0, van_rossum=0.0,
                           v_max_abs_mV=0.0, same_gait_score=True)
            else:
                p = pair(res, "numpy", name)
                tot, pm1 = p["totals"], p["within"]["pm1"]
                row.update(identical=p["identical_spikes"], exact_matched=tot["matches"],
                           exact_pct=100.0 * tot["matches"] / tot["a_spikes"] if tot["a_spikes"] else
                           (100.0 if tot["b_spikes"] == 0 else 0.0),
                           pm1_matched=pm1["matched"], pm1_pct=100.0 * pm1["recall"],
                           extra_spikes=tot["b_spikes"] - pm1["matched"], extra_pct=100.0 * pm1["extra"],
                           misses_exact=tot["misses"], extras_exact=tot["extras"],
                           van_rossum=p["van_rossum"]["total"], v_max_abs_mV=p["v_mV"]["max_abs"],
                           same_gait_score=p.get("same_gait_accuracy"))
        row["meets_target"] = meets(row) if name in runs and res else False
        rows.append(row)
    return rows


def run_fidelity_robot(seed: int, *, backends=None, cond: bool = True, gaits=GAITS, andpool: str = "logic",
                       train_loops: int = 1, config="hexapod_gait", population=None) -> dict:
    """One robot: render and train on numpy as the population does, run each gait on every backend
    and compare with numpy. Never raises for a robot's failure. Returns ``{"robot": row, "runs":
    [rows]}``: the robot's row (its drawn parameters, labels and loops as in ``robots.csv``,
    ``failure`` = ``refused: ...`` when there was nothing to compare, per backend ``<name>_meets``,
    ``cpu_s`` and the seconds spent) and the robot x gait x backend rows (:data:`RUN_COLUMNS`)."""
    from neuromap.errors import UserError
    from neuromap.events.synth.population import draw_robot
    from neuromap.snn.backend import BACKENDS
    from neuromap.workflows.population import gait_input, robot_row, train_robot

    backends = list(backends or BACKENDS)
    if backends[0] != "numpy":
        backends = ["numpy"] + [b for b in backends if b != "numpy"]
    if cond:
        backends.append(COND)
    c0, t0 = _cpu(), time.perf_counter()
    rob = draw_robot(seed, population)
    row = robot_row(rob, seed)
    rows = []
    try:
        tr = train_robot(rob, seed, row, train_loops=train_loops, config=config)
        row.update(render_s=tr.render_s, train_s=tr.train_s, train_cpu_s=round(_cpu() - c0, 2))
        for gait in gaits:
            rec, truth, pre = gait_input(tr, gait)
            runs, info, errors = _run_backends(tr, rec, pre, backends, andpool)
            rows.extend(run_rows(seed, gait, runs, info, errors, tr.cfg, truth.movements, int(pre.flat.sum())))
            del rec, pre
    except UserError as exc:
        row["failure"] = f"refused: {exc}"
    if not row["failure"]:
        for b in backends[1:]:
            mine = [r for r in rows if r["backend"] == b]
            row[f"{b}_meets"] = bool(mine) and len(mine) == len(gaits) and all(r["meets_target"] for r in mine)
        row["steps"] = int(sum(r["steps"] or 0 for r in rows if r["backend"] == "numpy"))
    row["cpu_s"] = round(_cpu() - c0, 2)
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return {"robot": row, "runs": rows}


def summarise(robots: list[dict], runs: list[dict]) -> dict:
    """Per backend: compared robots, robots meeting the target, fraction and verdict against its bar,
    and over its runs the worst +-1 match and extra share and how many runs were identical."""
    compared = [r for r in robots if not str(r.get("failure", "")).startswith(("refused", "crashed"))]
    crashed = [r["seed"] for r in robots if str(r.get("failure", "")).startswith("crashed")]
    names = list(dict.fromkeys(r["backend"] for r in runs if r["backend"] != "numpy"))
    out = {"robots": len(robots), "compared_robots": len(compared),
           "refused": [r["seed"] for r in robots if str(r.get("failure", "")).startswith("refused")],
           "crashed": crashed,
           "targets": {"identical": "spike for spike equal to numpy on every gait",
                       "within1": f">= {TARGET_WITHIN1:.0%} of numpy's spikes within +-1 step and <= "
                                  f"{TARGET_EXTRA:.0%} extra on every gait (issue 11)"},
           "bars": {"identical": BAR_IDENTICAL, "within1": BAR_FIXED},
           "backends": {}}
    n = len(compared) + len(crashed)       # a robot that crashed the pipeline fails every target
    for b in names:
        mine = [r for r in runs if r["backend"] == b]
        tgt = mine[0]["target"]
        ok = sum(bool(r.get(f"{b}_meets")) for r in compared)
        frac = ok / n if n else float("nan")
        good = [r for r in mine if not r.get("error")]
        out["backends"][b] = {
            "target": tgt, "robots": n, "robots_meeting": ok, "fraction": frac,
            "bar": BAR_IDENTICAL if tgt == "identical" else BAR_FIXED,
            "verdict": "holds" if n and frac >= (BAR_IDENTICAL if tgt == "identical" else BAR_FIXED) else "FAILS",
            "runs": len(mine), "runs_failed": len(mine) - len(good),
            "runs_identical": sum(bool(r["identical"]) for r in good),
            "pm1_pct_min": min((r["pm1_pct"] for r in good), default=None),
            "extra_pct_max": max((r["extra_pct"] for r in good), default=None),
            "spikes": int(sum(r["spikes"] for r in good)), "numpy_spikes": int(sum(r["numpy_spikes"] for r in good)),
            "pm1_matched": int(sum(r["pm1_matched"] for r in good)),
            "exact_matched": int(sum(r["exact_matched"] for r in good)),
            "robots_failing": sorted({r["seed"] for r in compared if not r.get(f"{b}_meets")} | set(crashed)),
            "cpu_s": round(sum(r.get("cpu_s") or 0 for r in good), 1),
        }
    out["cpu_s"] = round(sum(r.get("cpu_s") or 0 for r in robots), 1)
    return out
