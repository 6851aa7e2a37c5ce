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


def test_population_fidelity(benchmark):
    from population_runs import benchmark_population

    from neuromap.workflows.population_fidelity import RUN_COLUMNS, run_fidelity_robot, summarise

    robots, runs, summ = benchmark_population(benchmark, run_fidelity_robot, summarise, RUN_COLUMNS, "fidelity",
                                              "fidelity", "FID", 40)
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
