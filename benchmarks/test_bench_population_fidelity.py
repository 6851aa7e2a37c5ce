"""Population fidelity benchmark: every backend against numpy on random robots, not one recording.

For seeds 0 .. N-1 (N = ``NEUROMAP_FID_N``, default 40: the population benchmark's first N
seeds, so the same robots) :func:`neuromap.workflows.population_fidelity.run_fidelity_robot`
renders and trains each robot on numpy as ``benchmarks/test_bench_population.py`` does, runs its
tripod, wave and ripple test recordings on numpy, brian2, lava and lava-fixed (the Lava backends
through the Lava pipeline, Andpool ``logic`` in Lava, as ``neuromap imitate --backend ...``) and the
Loihi 2 integer conductance neuron's twin (``cond-fixed``), and compares each with numpy
(:func:`neuromap.crossval.compare.compare`). Robots run in ``NEUROMAP_FID_WORKERS`` (default 2)
processes. Results go to ``NEUROMAP_FID_OUT`` (default ``reports/population/``):
``fidelity.csv`` (one row per robot x gait x backend, rewritten as robots finish) and
``fidelity_summary.json`` (per backend: robots meeting its target, the fraction, the verdict
against its bar, and per robot its row). The demo's report shows them.

    .venv/bin/python -m pytest -q benchmarks/test_bench_population_fidelity.py --benchmark-only -s
"""
from __future__ import annotations

import json
import os
from pathlib import Path


def _run(n: int, workers: int, out: Path) -> tuple[list[dict], list[dict]]:
    from population_runs import run_population

    from neuromap.workflows.population_fidelity import RUN_COLUMNS, run_fidelity_robot, summarise

    return run_population(run_fidelity_robot, summarise, RUN_COLUMNS, n, workers, out, "fidelity", "fidelity")


def test_population_fidelity(benchmark):
    n = int(os.environ.get("NEUROMAP_FID_N", "40"))
    workers = int(os.environ.get("NEUROMAP_FID_WORKERS", "2"))
    out = Path(os.environ.get("NEUROMAP_FID_OUT", Path(__file__).resolve().parents[1] / "reports" / "population"))
    robots, runs = benchmark.pedantic(_run, args=(n, workers, out), rounds=1, iterations=1)
    assert sorted(r["seed"] for r in robots) == list(range(n))
    summ = json.loads((out / "fidelity_summary.json").read_text())
    assert summ["complete"] and (out / "fidelity.csv").is_file()
    benchmark.extra_info.update({k: v for k, v in summ.items() if k != "robot_rows"})
    print(f"[fidelity] {summ['compared_robots']} of {summ['robots']} robots compared (refused: {summ['refused']}, "
          f"crashed: {summ['crashed']}); {summ['cpu_s']:.0f} CPU s in all, {summ['wall_s']:.0f} s wall")
    for b, s in summ["backends"].items():
        print(f"[fidelity] {b}: {s['target']} on {s['robots_meeting']}/{s['robots']} robots ({s['fraction']:.0%}; "
              f"bar {s['bar']:.0%}: {s['verdict']}); runs identical {s['runs_identical']}/{s['runs']}, "
              f"worst +-1 {s['pm1_pct_min']}, worst extra {s['extra_pct_max']}; failing seeds {s['robots_failing']}")
    # every compared robot has every backend's three gaits (a failed run is a row with its error)
    compared = {r["seed"] for r in robots if not str(r.get("failure", "")).startswith(("refused", "crashed"))}
    per = {s: set() for s in compared}
    for r in runs:
        if r["seed"] in compared:
            per[r["seed"]].add((r["gait"], r["backend"]))
    assert all(len(v) == 3 * (1 + len(summ["backends"])) for v in per.values()), per
