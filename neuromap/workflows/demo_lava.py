"""The demo's Lava part: training inside Lava (float and the learning engine), both Andpool forms,
and the fixed-point accuracy sweep, on the default condition.

:func:`run` trains on the default training recording with ``--backend lava`` and ``lava-fixed``
(one Lava network per pass from events to weights: framing, Andpool, learning), imitates the
tripod with each Lava-trained model on its own backend, runs the tripod once more with the
Andpool as Lava neurons (the default runs used the logic form), and sweeps the two fixed-point
mappings over input density, weight scale and refractory period
(:func:`neuromap.loihi.accuracy.sweep`, the stress case on the tripod's movement frames). The
report section is :func:`neuromap.report.lava_section.add_lava_section`.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path


def _log(msg: str) -> None:
    print(f"[demo] {msg}", file=sys.stderr, flush=True)


def lava_part(paths: dict, model, tripod_numpy, tripod_lava, work) -> dict:
    """:func:`run` as one task of the demo's Dask graph (its inputs are other tasks' results)."""
    default = {"paths": paths, "model": Path(model),
               "runs": {("tripod", "numpy"): Path(tripod_numpy), ("tripod", "lava"): Path(tripod_lava)}}
    return run(default, Path(work))


def run(default: dict, work: Path) -> dict:
    """``default``: the default condition's results (``paths``, ``model``, ``runs``) from
    :func:`neuromap.workflows.demo.run_condition`. Returns what the report section reads."""
    from neuromap.config import load_model
    from neuromap.loihi.accuracy import sweep
    from neuromap.preprocess import preprocess_path
    from neuromap.workflows.imitate import imitate_to_dir
    from neuromap.workflows.train import train_to_dir

    base = Path(work) / "lava"
    out = {"numpy_model": default["model"], "models": {}, "tripod": {}, "andpool": {}, "timing_s": {}}
    for be in ("lava", "lava-fixed"):
        t0 = time.perf_counter()
        model = base / f"model_{be}"
        res = train_to_dir(default["paths"]["train"], model, roi="auto", backend=be)
        out["timing_s"][f"train {be}"] = time.perf_counter() - t0
        _log(f"  trained in Lava [{be}]: converged at loop {res.iterations_to_converge} "
             f"({out['timing_s'][f'train {be}']:.0f} s)")
        out["models"][be] = model
        run_dir = base / f"tripod_{be}_lava_model"
        imitate_to_dir(default["paths"]["tripod"], model, run_dir, backend=be)
        out["tripod"][be] = run_dir
    run_dir = base / "tripod_lava_andpool_neurons"
    t0 = time.perf_counter()
    imitate_to_dir(default["paths"]["tripod"], default["model"], run_dir, backend="lava", andpool="neurons")
    out["timing_s"]["imitate tripod lava, neurons Andpool"] = time.perf_counter() - t0
    out["andpool"]["neurons"] = run_dir
    out["andpool"]["logic"] = default["runs"][("tripod", "lava")]
    out["numpy_tripod"] = default["runs"][("tripod", "numpy")]
    cfg = load_model(default["model"])
    pre = preprocess_path(default["paths"]["tripod"], cfg)  # the model's ROI
    t0 = time.perf_counter()
    out["sweep"] = sweep(cfg, stress_frames=pre.flat)
    out["timing_s"]["fixed-point sweep"] = time.perf_counter() - t0
    _log(f"  fixed-point sweep: {len(out['sweep'])} regimes, Loihi 2 conductance neuron meets the target in "
         f"{int(out['sweep']['loihi2_cond_meets_target'].sum())}")
    return out
