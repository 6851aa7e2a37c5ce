"""The population's backend fidelity in a report: per backend, how many random robots it runs as
numpy does (from ``fidelity_summary.json`` and ``fidelity.csv``, which
``benchmarks/test_bench_population_fidelity.py`` writes; the measures and targets are
:mod:`neuromap.workflows.population_fidelity`'s), and how many it trains as numpy does (from
``lava_training_summary.json``, ``benchmarks/test_bench_population_training.py``;
:mod:`neuromap.workflows.population_training`)."""
from __future__ import annotations

import json
from pathlib import Path

SUMMARY = "fidelity_summary.json"
RUNS = "fidelity.csv"
TRAINING = "lava_training_summary.json"

_TARGET_TEXT = {"identical": "identical to numpy, spike for spike",
                "within1": ">= 95 % of numpy's spikes within ±1 step, <= 5 % extra"}


def fidelity_dir(candidates) -> Path | None:
    """The first of ``candidates`` (folders) that holds the fidelity benchmark's files."""
    for d in candidates:
        if (Path(d) / SUMMARY).is_file() and (Path(d) / RUNS).is_file():
            return Path(d)
    return None


def targets_table(summ: dict):
    """One row per backend: target, robots meeting it, the bar and the verdict, the spikes matched."""
    import pandas as pd

    rows = []
    for b, s in summ["backends"].items():
        ns = s["numpy_spikes"]
        rows.append({"backend": b, "target (per robot, every gait)": _TARGET_TEXT.get(s["target"], s["target"]),
                     "robots meeting it": f"{s['robots_meeting']}/{s['robots']}", "robots %": 100 * s["fraction"],
                     "bar": f">= {s['bar']:.0%} of robots", "verdict": s["verdict"],
                     "runs identical": f"{s['runs_identical']}/{s['runs']}",
                     "numpy spikes matched exactly %": 100 * s["exact_matched"] / ns if ns else float("nan"),
                     "within ±1 %": 100 * s["pm1_matched"] / ns if ns else float("nan"),
                     "extra %": 100 * (s["spikes"] - s["pm1_matched"]) / ns if ns else float("nan"),
                     "worst run within ±1 %": s["pm1_pct_min"], "worst run extra %": s["extra_pct_max"],
                     "failing seeds": ", ".join(str(v) for v in s["robots_failing"][:12])
                     + (" ..." if len(s["robots_failing"]) > 12 else "")})
    return pd.DataFrame(rows)


def add_section(rep, d: Path | None) -> None:
    """The population fidelity paragraph and table, from the folder ``d`` (None: not run)."""
    if d is None:
        rep.text("**Backend fidelity on the population**: not measured here "
                 "(`benchmarks/test_bench_population_fidelity.py` writes `reports/population/fidelity.csv`).")
        return
    summ = json.loads((Path(d) / SUMMARY).read_text())
    done = "" if summ.get("complete") else f" (INCOMPLETE: {summ['robots']} of {summ.get('planned')} planned robots)"
    seeds = summ.get("seeds_done") or [0]
    rep.text(f"""**Backend fidelity on the population.** {summ['robots']} random robots{done} (seeds
{min(seeds)}..{max(seeds)}, the population's own), each trained on numpy as above; its tripod, wave and ripple
recordings run on every backend (Brian2 on the host's I10 frames, Lava float and fixed point through the Lava
pipeline with the Andpool in Lava, and the Loihi 2 integer conductance neuron `cond-fixed` by its integer twin) and
are compared with numpy by the cross-validation code (`neuromap.workflows.population_fidelity`). A robot meets a
target when all three gaits do. {summ['compared_robots']} robots were compared; {len(summ['refused'])} refused by the
leg estimator have no test run, {len(summ['crashed'])} crashed (a crash fails every target);
{summ.get('wall_s', float('nan')):.0f} s on {summ.get('workers')} workers, {summ.get('cpu_s', float('nan')):.0f} CPU s.""")
    rep.table("population_fidelity", targets_table(summ),
              "every backend against numpy on the population (`fidelity.csv`: one row per robot x gait x backend)")


_TRAINING_TEXT = {"identical": "weights identical to numpy's, same loops, same hits and false spikes",
                  "same_scores": "same loops to converge, same hits and false spikes"}


def add_training_section(rep, candidates) -> None:
    """The Lava training paragraph and table, from the first of ``candidates`` holding
    :data:`TRAINING` (none: not run)."""
    d = next((Path(c) for c in candidates if (Path(c) / TRAINING).is_file()), None)
    if d is None:
        rep.text("**Training in Lava on the population**: not measured here "
                 "(`benchmarks/test_bench_population_training.py` writes `reports/population/lava_training.csv`).")
        return
    import pandas as pd

    summ = json.loads((d / TRAINING).read_text())
    done = "" if summ.get("complete") else f" (INCOMPLETE: {summ['robots']} of {summ.get('planned')} planned robots)"
    seeds = summ.get("seeds_done") or [0]
    rep.text(f"""**Training in Lava on the population.** {summ['robots']} random robots{done} (seeds
{min(seeds)}..{max(seeds)}), each trained on numpy as above and again from zero in Lava from its events (Andpool in
Lava; `lava`: Algorithm 1 in the Lava run, `lava-fixed`: Lava's learning engine), then its tripod, wave and ripple
run with each backend's own weights on that backend and scored against the ground truth
(`neuromap.workflows.population_training`). {summ['compared_robots']} robots compared, {len(summ['refused'])}
refused by the leg estimator, {len(summ['crashed'])} crashed; {summ.get('wall_s', float('nan')):.0f} s on
{summ.get('workers')} workers.""")
    rows = [{"backend": b, "target (per robot, every gait)": _TRAINING_TEXT.get(s["target"], s["target"]),
             "robots meeting it": f"{s['robots_meeting']}/{s['robots']}", "robots %": 100 * s["fraction"],
             "bar": f">= {s['bar']:.0%} of robots", "verdict": s["verdict"], "same loops": s["same_loops"],
             "weights identical": s["w_identical"], "same gait scores": s["same_gait_scores"],
             "largest weight difference": s["w_max_abs_diff_max"],
             "failing seeds": ", ".join(str(v) for v in s["robots_failing"][:12])}
            for b, s in summ["backends"].items()]
    rep.table("population_lava_training", pd.DataFrame(rows),
              "training in Lava against numpy on the population (`lava_training.csv`: one row per robot x backend)")
