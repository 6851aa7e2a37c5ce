"""Training inside Lava on the random population: does a robot trained in Lava imitate as one
trained on numpy does?

Issue 11 asks that ``neuromap train --backend lava`` give weights identical to numpy's, and that
``--backend lava-fixed`` (Lava's learning engine) converge in the same number of loops and give
the same gait scores, on the default robot and on the randomized robots. For each robot
(:func:`run_training_robot`, seeds drawn as in :mod:`neuromap.workflows.population`):

1. the robot is rendered and trained on numpy exactly as the population benchmark trains it
   (:func:`neuromap.workflows.population.train_robot`): the reference weights ``w_numpy`` and
   loops to converge;
2. its training video is rendered again (the same seed gives the same events) and trained from
   zero with each Lava backend through the Lava pipeline from the events (Andpool in Lava, form
   ``andpool``; Algorithm 1 inside the Lava run, as ``neuromap train --backend lava|lava-fixed``
   runs it: :func:`neuromap.snn.lava_pipeline.backend_for` and
   :func:`neuromap.task.training.train`);
3. each gait's test recording (tripod, wave, ripple re-cut from the training video) runs with the
   numpy-trained weights on numpy, and with each Lava backend's own weights on that backend, and
   both are scored against the ground truth (:func:`neuromap.task.metrics.score`: hits and false
   spikes).

One row per robot x Lava backend (:data:`COLUMNS`): loops to converge (numpy's and Lava's), the
weights' largest absolute difference and whether they are identical, per gait the hits and false
spikes of both, and the verdict. **Targets** per robot: ``lava`` (float) weights identical, the
same loops and the same gait scores; ``lava-fixed`` the same loops and the same gait scores
(weights differ by construction: the learning engine's 8-bit rule, measured as ``w_max_abs_diff``).
:func:`summarise` gives per backend the share of compared robots meeting its target and the
verdict against the bar (float: every robot; fixed: >= 95 %, issue 10's population bar). A robot
the leg estimator refuses is not compared (``refused``); a Lava run that fails fails the robot.
Nothing is written here; ``benchmarks/test_bench_population_training.py`` writes the files.
"""
from __future__ import annotations

import time

import numpy as np

from neuromap.workflows.population import GAITS
from neuromap.workflows.population_fidelity import BAR_FIXED, BAR_IDENTICAL, _cpu

TRAIN_BACKENDS = ("lava", "lava-fixed")
COLUMNS = ("seed", "backend", "andpool", "numpy_loops", "loops", "same_loops", "w_identical", "w_max_abs_diff",
           "w_scale", *(f"{g}_{k}" for g in GAITS for k in ("movements", "numpy_hits", "hits", "numpy_false",
                                                                 "false")),
           "same_gait_scores", "target", "meets_target", "train_wall_s", "cpu_s", "error")


def target_of(backend: str) -> str:
    """``identical`` (float: weights, loops and scores) or ``same_scores`` (fixed: loops and scores)."""
    from neuromap.snn.backend import REGISTRY

    return "same_scores" if REGISTRY[backend].arithmetic == "fixed" else "identical"


def meets(row: dict) -> bool:
    """Whether one robot x backend row meets its target (module docstring)."""
    if row.get("error"):
        return False
    ok = bool(row["same_loops"]) and bool(row["same_gait_scores"])
    return ok and (bool(row["w_identical"]) if row["target"] == "identical" else True)


class _RobotInputs:
    """What every Lava backend of one robot is given, made once: the robot trained on numpy
    (``tr``), its training video again (``rec``, ``truth``, ``pre``: the same seed gives the same
    events), and per gait the test recording and numpy's score with the numpy weights."""

    def __init__(self, rob, seed: int, tr, train_loops: int, gaits):
        from neuromap.events.synth.robot import render_robot
        from neuromap.preprocess import preprocess
        from neuromap.task.metrics import score
        from neuromap.workflows.population import gait_input

        self.seed, self.tr = seed, tr
        self.rec, self.truth = render_robot(rob, "train", train_loops, seed)
        self.pre = preprocess(self.rec, tr.cfg, tr.roi)
        self.gaits = {}
        for gait in gaits:
            rec, truth, pre = gait_input(tr, gait)
            ref = score(np.asarray(tr.backend.run(pre.flat, tr.result.w, tr.cfg).spikes, bool), truth.movements,
                        tr.cfg.dt)
            self.gaits[gait] = (rec, truth, pre, ref)


def train_in_lava(inputs: _RobotInputs, backend: str, *, andpool: str = "logic") -> dict:
    """One robot x Lava backend row (:data:`COLUMNS`)."""
    from neuromap.lava_net.runner import DeadlinePassed
    from neuromap.snn.lava_pipeline import backend_for
    from neuromap.task.metrics import score
    from neuromap.task.training import train

    tr = inputs.tr
    c0, t0 = _cpu(), time.perf_counter()
    w_np = np.asarray(tr.result.w, np.float64)
    row = {"seed": inputs.seed, "backend": backend, "andpool": andpool, "target": target_of(backend),
           "numpy_loops": tr.result.iterations_to_converge, "w_scale": float(np.abs(w_np).max()), "error": ""}
    try:
        be, _ = backend_for(backend, inputs.rec, inputs.pre, tr.cfg, andpool)
        res = train(inputs.pre, tr.cfg, be, movements=inputs.truth.movements)
        row["train_wall_s"] = round(time.perf_counter() - t0, 2)
        w = np.asarray(res.w, np.float64)
        row.update(loops=res.iterations_to_converge, same_loops=res.iterations_to_converge == tr.result.iterations_to_converge,
                   w_identical=bool(w.shape == w_np.shape and np.array_equal(w, w_np)),
                   w_max_abs_diff=float(np.abs(w - w_np).max()) if w.shape == w_np.shape else float("nan"))
        same = True
        for gait, (rec, truth, pre, ref) in inputs.gaits.items():
            be, _ = backend_for(backend, rec, pre, tr.cfg, andpool)
            got = score(np.asarray(be.run(pre.flat, res.w, tr.cfg).spikes, bool), truth.movements, tr.cfg.dt)
            row.update({f"{gait}_movements": ref.movements, f"{gait}_numpy_hits": ref.hits, f"{gait}_hits": got.hits,
                        f"{gait}_numpy_false": ref.false_spikes, f"{gait}_false": got.false_spikes})
            same &= got.hits == ref.hits and got.false_spikes == ref.false_spikes
        row["same_gait_scores"] = bool(same)
    except DeadlinePassed:
        raise
    except Exception as exc:  # noqa: BLE001 - a failing Lava run fails this robot's target
        row["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    row["meets_target"] = meets(row)
    row["cpu_s"] = round(_cpu() - c0, 2)
    return row


def run_training_robot(seed: int, *, backends=TRAIN_BACKENDS, andpool: str = "logic", train_loops: int = 1,
                       gaits=GAITS, config="hexapod_gait", population=None) -> dict:
    """One robot: trained on numpy, then in each Lava backend, compared. Never raises for a robot's
    failure. Returns ``{"robot": row, "runs": [rows]}``: the robot's row (its drawn parameters and
    numpy training as in ``robots.csv``; ``failure`` = ``refused: ...`` when the leg estimator
    refused it; per backend ``<name>_meets``) and one :data:`COLUMNS` row per backend."""
    from neuromap.errors import UserError
    from neuromap.events.synth.population import draw_robot
    from neuromap.workflows.population import robot_row, train_robot

    c0, t0 = _cpu(), time.perf_counter()
    rob = draw_robot(seed, population)
    row = robot_row(rob, seed)
    rows = []
    try:
        tr = train_robot(rob, seed, row, train_loops=train_loops, config=config)
        inputs = _RobotInputs(rob, seed, tr, train_loops, gaits)
    except UserError as exc:
        row["failure"] = f"refused: {exc}"
    else:
        for b in backends:
            rows.append(train_in_lava(inputs, b, andpool=andpool))
            row[f"{b}_meets"] = rows[-1]["meets_target"]
        del inputs
    row["cpu_s"] = round(_cpu() - c0, 2)
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return {"robot": row, "runs": rows}


def summarise(robots: list[dict], runs: list[dict]) -> dict:
    """Per Lava backend: compared robots, robots meeting the target, the fraction, the verdict
    against its bar, the robots failing, and over its rows the loops and weight differences."""
    compared = [r for r in robots if not str(r.get("failure", "")).startswith(("refused", "crashed"))]
    crashed = [r["seed"] for r in robots if str(r.get("failure", "")).startswith("crashed")]
    n = len(compared) + len(crashed)
    out = {"robots": len(robots), "compared_robots": len(compared), "crashed": crashed,
           "refused": [r["seed"] for r in robots if str(r.get("failure", "")).startswith("refused")],
           "targets": {"identical": "weights identical to numpy's, the same loops to converge and the same "
                                    "hits and false spikes on every gait",
                       "same_scores": "the same loops to converge and the same hits and false spikes on every "
                                      "gait as numpy"},
           "bars": {"identical": BAR_IDENTICAL, "same_scores": BAR_FIXED}, "backends": {}}
    for b in dict.fromkeys(r["backend"] for r in runs):
        mine = [r for r in runs if r["backend"] == b]
        good = [r for r in mine if not r.get("error")]
        tgt = mine[0]["target"]
        bar = BAR_IDENTICAL if tgt == "identical" else BAR_FIXED
        ok = sum(bool(r.get(f"{b}_meets")) for r in compared)
        frac = ok / n if n else float("nan")
        out["backends"][b] = {
            "target": tgt, "robots": n, "robots_meeting": ok, "fraction": frac, "bar": bar,
            "verdict": "holds" if n and frac >= bar else "FAILS",
            "failed_runs": len(mine) - len(good),
            "same_loops": sum(bool(r["same_loops"]) for r in good),
            "w_identical": sum(bool(r["w_identical"]) for r in good),
            "same_gait_scores": sum(bool(r["same_gait_scores"]) for r in good),
            "w_max_abs_diff_max": max((r["w_max_abs_diff"] for r in good), default=None),
            "robots_failing": sorted({r["seed"] for r in compared if not r.get(f"{b}_meets")} | set(crashed)),
            "cpu_s": round(sum(r.get("cpu_s") or 0 for r in mine), 1),
        }
    return out
