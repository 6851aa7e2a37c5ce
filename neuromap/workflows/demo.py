"""``neuromap demo``: the whole story on the built-in synthetic recordings.

1. Render the expert's one-leg-at-a-time training recording (and the same at other noise levels
   and robot poses), train the SNN on each (``--roi auto``).
2. Make the paper's test videos (tripod, wave, ripple) by cutting the training recording into
   per-leg pieces and OR-superimposing them; let the student imitate them from video alone.
3. Run the default condition on every backend, cross-validate them, account for the energy.
4. Write the report (Markdown + HTML + CSV tables + figures) into the output folder.

Every step calls the same workflow functions as the ``neuromap`` subcommands
(:mod:`neuromap.workflows`: train, imitate, validate, energy); intermediate
recordings and run directories go to ``--work`` (default ``build/demo``).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TEST_GAITS = ("tripod", "wave", "ripple")
#: repetitions of each test gait's sequence: 12 movements each, 8-12 s of video (at 5 Hz noise a
#: second of 1280x800 video is ~5 M events, so the test videos are kept short)
TEST_LOOPS = {"tripod": 2, "wave": 1, "ripple": 2}


@dataclass(frozen=True)
class Condition:
    name: str
    noise_hz: float = 0.1
    centre: tuple | None = None
    rotation_deg: float = 0.0
    seed: int = 1


CONDITIONS = (
    Condition("default (0.1 Hz noise, centred)"),
    Condition("1 Hz noise", noise_hz=1.0, seed=2),
    Condition("5 Hz noise", noise_hz=5.0, seed=3),
    Condition("pose A: left, rotated +30 deg", centre=(420, 380), rotation_deg=30.0, seed=4),
    Condition("pose B: right, rotated -60 deg", centre=(880, 420), rotation_deg=-60.0, seed=5),
    Condition("pose C: centre, rotated 135 deg", centre=(640, 400), rotation_deg=135.0, seed=6),
)


def _log(msg: str) -> None:
    print(f"[demo] {msg}", file=sys.stderr, flush=True)


def _write_rec(rec, truth, path: Path) -> Path:
    from neuromap.events.io import write_recording
    from neuromap.events.truth import save_truth

    write_recording(rec, path)
    save_truth(truth, path)
    return path


def make_recordings(cond: Condition, work: Path) -> dict:
    """Training recording + the paper's re-cut test recordings for ``cond``.

    The test videos are re-cuts (the paper's method) of the *noise-free* rendering of the same
    training video (same seed: same robot, pixels and signal events), with the condition's
    background noise added once: re-cutting the noisy video would add up the pieces' noise where
    legs move together (3x the rate during a tripod step), so the noise level would not mean what
    the table says. Recordings are written as uncompressed HDF5 (fast to write and stream).
    """
    from neuromap.events.synth import add_noise, recut, synthesize

    d = work / "recordings" / _slug(cond.name)
    d.mkdir(parents=True, exist_ok=True)
    kw = dict(loops=1, seed=cond.seed, centre=cond.centre, rotation=np.deg2rad(cond.rotation_deg))
    train_rec, train_truth = synthesize("train", noise_hz=cond.noise_hz, **kw)
    paths = {"train": _write_rec(train_rec, train_truth, d / "train.h5")}
    del train_rec
    clean_rec, clean_truth = synthesize("train", noise_hz=0.0, hot_pixels=False, **kw)
    for i, gait in enumerate(TEST_GAITS):
        rec, truth = recut(clean_rec, clean_truth, gait, loops=TEST_LOOPS[gait])
        rec = add_noise(rec, cond.noise_hz, seed=1000 * cond.seed + i)
        truth.params["noise_hz"] = cond.noise_hz
        paths[gait] = _write_rec(rec, truth, d / f"{gait}_recut.h5")
    return paths


def _slug(s: str) -> str:
    import re

    return re.sub(r"[^a-z0-9]+", "_", s.lower()).strip("_")


def make_all_recordings(conditions, work: Path, workers: int = 2) -> dict:
    """:func:`make_recordings` of every condition, ``workers`` at a time (separate processes)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if workers <= 1 or len(conditions) == 1:
        return {c.name: make_recordings(c, work) for c in conditions}
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {c.name: pool.submit(make_recordings, c, work) for c in conditions}
        return {name: f.result() for name, f in futures.items()}


def run_condition(cond: Condition, work: Path, paths: dict, backends=("numpy",)) -> dict:
    """Train (``--roi auto``) on the condition's recordings, imitate every test gait on each backend."""
    base = work / "runs" / _slug(cond.name)
    model = base / "model"
    from neuromap.workflows.imitate import imitate_to_dir
    from neuromap.workflows.train import train_to_dir

    res = train_to_dir(paths["train"], model, roi="auto")
    _log(f"  trained on {paths['train']}: " + (f"converged at loop {res.iterations_to_converge}"
                                               if res.iterations_to_converge else f"did not converge in {res.loops} loops"))
    out = {"paths": paths, "model": model, "runs": {}}
    for gait in TEST_GAITS:
        for be in backends:
            run_dir = base / f"{gait}_{be}"
            summary = imitate_to_dir(paths[gait], model, run_dir, backend=be)
            g = summary.get("gait")
            _log(f"  imitate {gait} [{be}]: {summary['output_spikes']} output spikes"
                 + (f"; {g['hits']}/{g['movements']} movements hit, {g['false_spikes']} false spikes" if g else ""))
            out["runs"][(gait, be)] = run_dir
    return out


def run(out_dir="reports", work_dir="build/demo", *, quick: bool = False,
        backends=("numpy", "brian2", "lava", "lava-fixed")) -> Path:
    """Run the demo; write the report into ``out_dir``. ``quick``: default condition only."""
    t0 = time.perf_counter()
    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    conditions = CONDITIONS[:1] if quick else CONDITIONS
    _log(f"rendering the synthetic recordings of {len(conditions)} condition(s)")
    recordings = make_all_recordings(conditions, work)
    _log(f"  rendered in {time.perf_counter() - t0:.0f} s")
    results = {}
    for i, cond in enumerate(conditions):
        _log(f"condition {i + 1}/{len(conditions)}: {cond.name}")
        results[cond.name] = run_condition(cond, work, recordings[cond.name],
                                           backends=backends if i == 0 else ("numpy",))
        _log(f"  done at {time.perf_counter() - t0:.0f} s")
    default = results[conditions[0].name]
    _log("cross-validating the backends on the default tripod, wave and ripple")
    from neuromap.workflows.validate import validate_to_dir

    validate_dirs = {}
    for gait in TEST_GAITS:
        validate_dirs[gait] = work / "validate" / gait
        validate_to_dir(default["paths"][gait], default["model"], validate_dirs[gait], loihi=gait == "tripod",
                        log=lambda msg, gait=gait: _log(f"  validate {gait}: {msg}"))
    _log("energy accounting")
    energy_dirs = {}
    from neuromap.energy.profile import SHIPPED
    from neuromap.workflows.energy import write_energy

    tripod_run = default["runs"][("tripod", "numpy")]
    for prof in SHIPPED:
        d = work / "energy" / prof
        write_energy(tripod_run, prof, d, sanafe_check=prof == "loihi1-sanafe")
        energy_dirs[prof] = d
    _log("writing the report")
    from neuromap.report.demo import build_report

    path = build_report(out_dir, conditions, results, validate_dirs, energy_dirs, elapsed_s=time.perf_counter() - t0)
    _log(f"report written to {path} in {time.perf_counter() - t0:.0f} s")
    return path
