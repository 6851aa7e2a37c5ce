"""The loop the per-robot population benchmarks share: robots in worker processes
(:func:`neuromap.workflows.population.each_robot`), their rows written to a CSV and a summary JSON
as each robot finishes (so a run cut short leaves what it measured), one progress line a robot."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path


def run_population(fn, summarise, columns, n: int, workers: int, out: Path, stem: str, tag: str):
    """Run ``fn(seed)`` (-> ``{"robot": row, "runs": [rows]}``) for seeds 0 .. n-1; write
    ``out/<stem>.csv`` (the runs, ``columns``) and ``out/<stem>_summary.json`` (``summarise(robots,
    runs)`` plus the run's wall time, workers, load and the robot rows). Returns (robots, runs)."""
    import pandas as pd

    from neuromap.workflows.population import each_robot

    out.mkdir(parents=True, exist_ok=True)
    robots, runs, t0 = [], [], time.perf_counter()

    def write(complete: bool) -> dict:
        pd.DataFrame(sorted(runs, key=lambda r: r["seed"]), columns=list(columns)).to_csv(out / f"{stem}.csv",
                                                                                         index=False)
        summ = summarise(robots, runs)
        summ.update(wall_s=round(time.perf_counter() - t0, 1), workers=workers, planned=n, complete=complete,
                    seeds_done=[r["seed"] for r in robots], cpu_count=os.cpu_count(),
                    load_average=list(os.getloadavg()), robot_rows=robots)
        (out / f"{stem}_summary.json").write_text(json.dumps(summ, indent=1, default=to_json) + "\n")
        return summ

    crashed = lambda seed, why: {"robot": {"seed": seed, "failure": why}, "runs": []}  # noqa: E731
    for res in each_robot(fn, range(n), workers, crashed):
        robots.append(res["robot"])
        robots.sort(key=lambda r: r["seed"])
        runs.extend(res["runs"])
        write(False)
        row = res["robot"]
        verdicts = ", ".join(f"{k[:-6]} {'ok' if v else 'MISSES'}" for k, v in row.items() if k.endswith("_meets"))
        print(f"[{tag}] {len(robots)}/{n} robots, {time.perf_counter() - t0:.0f} s; seed {row['seed']} "
              f"({row.get('cpu_s', '?')} CPU s): {row['failure'] or verdicts}", flush=True)
    write(True)
    return robots, runs


def benchmark_population(benchmark, fn, summarise, columns, stem: str, tag: str, env: str, default_n: int):
    """A population benchmark's common part: N robots (``NEUROMAP_<env>_N``, default ``default_n``)
    on ``NEUROMAP_<env>_WORKERS`` (default 2) workers into ``NEUROMAP_<env>_OUT`` (default
    ``reports/population/``), one pytest-benchmark round; checks every seed ran and the files are
    complete. Returns (robots, runs, summary)."""
    n = int(os.environ.get(f"NEUROMAP_{env}_N", str(default_n)))
    workers = int(os.environ.get(f"NEUROMAP_{env}_WORKERS", "2"))
    out = Path(os.environ.get(f"NEUROMAP_{env}_OUT", Path(__file__).resolve().parents[1] / "reports" / "population"))
    robots, runs = benchmark.pedantic(run_population, args=(fn, summarise, columns, n, workers, out, stem, tag),
                                      rounds=1, iterations=1)
    assert sorted(r["seed"] for r in robots) == list(range(n))
    summ = json.loads((out / f"{stem}_summary.json").read_text())
    assert summ["complete"] and (out / f"{stem}.csv").is_file()
    benchmark.extra_info.update({k: v for k, v in summ.items() if k != "robot_rows"})
    return robots, runs, summ


def to_json(x):
    import numpy as np

    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")
