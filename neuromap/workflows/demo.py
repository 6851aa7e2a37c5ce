"""``neuromap demo``: the whole story on the built-in synthetic recordings.

1. Render the expert's one-leg-at-a-time training recording (and the same at other noise levels
   and robot poses), train the SNN on each (``--roi auto``).
2. Make the paper's test videos (tripod, wave, ripple) by cutting the training recording into
   per-leg pieces and OR-superimposing them; let the student imitate them from video alone.
3. Run the default condition on every backend, cross-validate them, account for the energy.
4. Write the report (Markdown + HTML + CSV tables + figures) into the output folder.

Every step calls the same workflow functions as the ``neuromap`` subcommands
(:mod:`neuromap.workflows`: train, imitate, validate, energy) and runs as a task on
``dask.distributed``, the machinery of ``neuromap sweep`` (so the demo gets faster with more
cores: ``--workers``, ``--scheduler``); Lava steps run in a fresh process each. Intermediate
recordings and run directories go to ``--work`` (default ``build/demo``).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from neuromap.workflows.conditions import CONDITIONS, TEST_GAITS, Condition, make_recordings
from neuromap.workflows.conditions import slug as _slug


def _log(msg: str) -> None:
    print(f"[demo] {msg}", file=sys.stderr, flush=True)


def _pick(d: dict, key):
    return d[key]


def train_paper_regime(paths: dict, out) -> dict:
    """Train the default condition's recording with ``models/hexapod_gait_paper.toml`` (the paper's
    tau_ge and slow learning, issue 10); returns its training.json (kept even if unconverged)."""
    import json

    from neuromap.workflows.train import train_to_dir

    train_to_dir(paths["train"], out, roi="auto", config="hexapod_gait_paper")
    return json.loads((Path(out) / "training.json").read_text())


def train_condition(cond: Condition, work: Path, paths: dict) -> Path:
    """Train (``--roi auto``) on the condition's training recording; return the model directory."""
    from neuromap.workflows.train import train_to_dir

    model = work / "runs" / _slug(cond.name) / "model"
    res = train_to_dir(paths["train"], model, roi="auto")
    _log(f"  {cond.name}: trained on {paths['train']}: " + (
        f"converged at loop {res.iterations_to_converge}" if res.iterations_to_converge
        else f"did not converge in {res.loops} loops"))
    return model


def imitate_gait(recording, model: Path, run_dir: Path, backend: str) -> Path:
    """One test run. Lava backends run in a fresh ``python -m neuromap imitate`` process: Lava
    forks its own workers, which must not happen inside a Dask worker."""
    from neuromap.workflows.tasks import FRESH_PROCESS_BACKENDS, run_cli

    if backend in FRESH_PROCESS_BACKENDS:
        run_cli(["imitate", recording, "--model", model, "--out", run_dir, "--backend", backend], fresh_process=True)
        _log(f"  imitate {Path(recording).stem} [{backend}]: wrote {run_dir}")
        return run_dir
    from neuromap.workflows.imitate import imitate_to_dir

    summary = imitate_to_dir(recording, model, run_dir, backend=backend)
    g = summary.get("gait")
    _log(f"  imitate {Path(recording).stem} [{backend}]: {summary['output_spikes']} output spikes"
         + (f"; {g['hits']}/{g['movements']} movements hit, {g['false_spikes']} false spikes" if g else ""))
    return run_dir


def validate_gait(recording, model: Path, out: Path, loihi: bool) -> Path:
    """``neuromap validate`` (every backend, Lava included) in a fresh process."""
    from neuromap.workflows.tasks import run_cli

    run_cli(["validate", recording, "--model", model, "--out", out, *([] if loihi else ["--no-loihi-check"])],
            fresh_process=True)
    _log(f"  validated {Path(recording).stem}: wrote {out}")
    return out


def energy_of(run_dir: Path, profile: str, out: Path) -> Path:
    """``neuromap energy`` of the default tripod run; the SANA-FE check (it runs the network on
    SANA-FE and Lava) in a fresh process."""
    if profile == "loihi1-sanafe":
        from neuromap.workflows.tasks import run_cli

        run_cli(["energy", run_dir, "--profile", profile, "--out", out, "--sanafe-check"], fresh_process=True)
    else:
        from neuromap.workflows.energy import write_energy

        write_energy(run_dir, profile, out, sanafe_check=False)
    return out


def animate_run(run_dir: Path, out: Path) -> tuple:
    """The report's animation: the first 4.8 s of a run (4 tripod steps), every second frame, at
    low resolution (GIF ~0.26 MB), and a still of a leg moving as a poster PNG."""
    from neuromap.report.animate import load_run, render

    poster = out.with_name(out.stem + "_poster.png")
    render(load_run(run_dir), out, duration_s=4.8, step=2, dpi=50, poster=poster)
    return out, poster


def run(out_dir="reports", work_dir="build/demo", *, quick: bool = False,
        backends=("numpy", "brian2", "lava", "lava-fixed"), workers: int | None = None,
        scheduler: str | None = None) -> Path:
    """Run the demo; write the report into ``out_dir``. ``quick``: default condition only.

    Every step is a task on ``dask.distributed`` (:func:`neuromap.workflows.tasks.dask_client`:
    a LocalCluster of ``workers`` processes, default one per core, or the ``scheduler`` at an
    address): per condition, rendering its recordings, training, and each test run, then the
    cross-validations, the energy accounting and the animation; the report is written here once
    they have all finished. A failed step fails the demo (its error is raised here)."""
    from neuromap.energy.profile import SHIPPED
    from neuromap.workflows.tasks import dask_client

    t0 = time.perf_counter()
    work = Path(work_dir).resolve()
    work.mkdir(parents=True, exist_ok=True)
    conditions = CONDITIONS[:1] if quick else CONDITIONS
    with dask_client(workers, scheduler) as client:
        n = len(client.scheduler_info()["workers"])
        _log(f"{len(conditions)} condition(s) on {n} Dask worker(s)")

        def submit(name, fn, *args):
            return client.submit(fn, *args, key=f"demo-{name}", pure=False)

        rec_f, model_f, run_f = {}, {}, {}
        for i, cond in enumerate(conditions):
            slug = _slug(cond.name)
            rec_f[cond.name] = submit(f"recordings-{slug}", make_recordings, cond, work)
            model_f[cond.name] = submit(f"train-{slug}", train_condition, cond, work, rec_f[cond.name])
            for gait in TEST_GAITS:
                for be in (backends if i == 0 else ("numpy",)):
                    run_dir = work / "runs" / slug / f"{gait}_{be}"
                    run_f[(cond.name, gait, be)] = submit(
                        f"imitate-{slug}-{gait}-{be}", imitate_gait,
                        client.submit(_pick, rec_f[cond.name], gait, pure=False),
                        model_f[cond.name], run_dir, be)
        c0 = conditions[0].name
        default_paths = rec_f[c0]
        val_f = {gait: submit(f"validate-{gait}", validate_gait,
                              client.submit(_pick, default_paths, gait, pure=False), model_f[c0],
                              work / "validate" / gait, gait == "tripod")
                 for gait in TEST_GAITS}
        tripod = run_f[(c0, "tripod", "numpy")]
        en_f = {prof: submit(f"energy-{prof}", energy_of, tripod, prof, work / "energy" / prof) for prof in SHIPPED}
        anim_f = submit("animation", animate_run, tripod, work / "animation" / "tripod.gif")
        from neuromap.workflows.demo_lava import lava_part  # training in Lava, both Andpools, fixed-point sweep

        lava_f = submit("lava", lava_part, default_paths, model_f[c0], tripod, run_f[(c0, "tripod", "lava")], work) \
            if "lava" in backends else None
        paper_f = submit("train-paper-regime", train_paper_regime, default_paths, work / "runs" / "paper_regime")
        recordings, models, runs, validate_dirs, energy_dirs, animation, lava, paper_regime = client.gather(
            [rec_f, model_f, run_f, val_f, en_f, anim_f, lava_f, paper_f])
    results = {c.name: {"paths": recordings[c.name], "model": Path(models[c.name]), "runs": {}} for c in conditions}
    for (name, gait, be), d in runs.items():
        results[name]["runs"][(gait, be)] = Path(d)
    _log(f"  all runs, cross-validations and energy accounts done at {time.perf_counter() - t0:.0f} s")
    _log("writing the report")
    from neuromap.report.demo import build_report

    path = build_report(out_dir, conditions, results, {g: Path(d) for g, d in validate_dirs.items()},
                        {p: Path(d) for p, d in energy_dirs.items()}, elapsed_s=time.perf_counter() - t0,
                        animation=animation, workers=n, lava=lava,
                        paper_regime=paper_regime)
    _log(f"report written to {path} in {time.perf_counter() - t0:.0f} s")
    return path
