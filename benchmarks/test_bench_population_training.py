"""Training inside Lava on the population: random robots trained in Lava against numpy.

For seeds 0 .. N-1 (N = ``NEUROMAP_TRAIN_N``, default 20: the population benchmark's first N
seeds, so the same robots) :func:`neuromap.workflows.population_training.run_training_robot`
trains each robot on numpy as ``benchmarks/test_bench_population.py`` does, trains it again from
zero with ``lava`` (Algorithm 1 in the Lava run) and ``lava-fixed`` (Lava's learning engine), both
from the events through the Lava pipeline (Andpool ``logic`` in Lava, as ``neuromap train
--backend ...``), and runs its tripod, wave and ripple test recordings with each backend's own
weights. Robots run in ``NEUROMAP_TRAIN_WORKERS`` (default 2) processes. Results go to
``NEUROMAP_TRAIN_OUT`` (default ``reports/population/``): ``lava_training.csv`` (one row per robot
x Lava backend) and ``lava_training_summary.json`` (per backend: robots meeting its target, the
fraction and the verdict against its bar).

    .venv/bin/python -m pytest -q benchmarks/test_bench_population_training.py --benchmark-only -s
"""
from __future__ import annotations


def test_population_lava_training(benchmark):
    from population_runs import benchmark_population

    from neuromap.workflows.population_training import COLUMNS, TRAIN_BACKENDS, run_training_robot, summarise

    robots, runs, summ = benchmark_population(benchmark, run_training_robot, summarise, COLUMNS, "lava_training",
                                              "lava-training", "TRAIN", 20)
    print(f"[lava-training] {summ['compared_robots']} of {summ['robots']} robots compared (refused: "
          f"{summ['refused']}, crashed: {summ['crashed']}); {summ['wall_s']:.0f} s wall")
    for b, s in summ["backends"].items():
        print(f"[lava-training] {b}: {s['target']} on {s['robots_meeting']}/{s['robots']} robots "
              f"({s['fraction']:.0%}; bar {s['bar']:.0%}: {s['verdict']}); same loops {s['same_loops']}, weights "
              f"identical {s['w_identical']}, same gait scores {s['same_gait_scores']}, largest weight difference "
              f"{s['w_max_abs_diff_max']}; failing seeds {s['robots_failing']}")
    compared = {r["seed"] for r in robots if not str(r.get("failure", "")).startswith(("refused", "crashed"))}
    assert all(sum(r["seed"] == s for r in runs) == len(TRAIN_BACKENDS) for s in compared)
