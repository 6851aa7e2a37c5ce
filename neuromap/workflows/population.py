"""Imitation on a population of random robots (issue 10): for each seed, draw a robot
(:func:`neuromap.events.synth.population.draw_robot`), render its training video (one leg at a time in
its own order, ``train_loops`` loops), train from zero with the default pipeline (auto ROI and
pooling, the model's leg estimator, estimator labels), re-cut the training video into tripod,
wave and ripple the paper's way (:func:`neuromap.events.synth.edit.recut`), let the trained SNN
imitate them and score every output spike (:func:`neuromap.task.metrics.score`).

One row per robot (:func:`run_robot`): the robot's main parameters, label accuracy (frames and
movements, against the ground truth), loops to converge, hits / false spikes per gait, timing,
and ``failure``: the first thing that went wrong, in words (a refused recording, labels below
target, no convergence, a gait below target). :func:`summarise` gives the population's
fractions against the targets of issue 10. The three gait runs of a robot that was not refused are
also counted and priced, and the paper's energy claims judged on them
(:mod:`neuromap.workflows.population_energy`: arithmetic on the runs' counters, no further
simulation). Nothing is written here; the benchmark (``benchmarks/test_bench_population.py``)
writes the CSVs and the plots. Its pieces -- the robot's row (:func:`robot_row`), rendering and
training (:func:`train_robot`), a gait's test recording (:func:`gait_input`) -- are also what the
population fidelity benchmark (:mod:`neuromap.workflows.population_fidelity`) runs.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

#: Targets of issue 10 (per robot), checked on >= 95 % of robots.
TARGETS = {"label_movement_accuracy": 0.98, "loops": 10, "hit_rate": 0.98, "false_rate": 0.02,
           "robot_fraction": 0.95}
GAITS = ("tripod", "wave", "ripple")


def run_robot(seed: int, *, train_loops: int = 1, config="hexapod_gait", population=None, energy: bool = True) -> dict:
    """Draw, render, train, imitate and score one robot; never raises for a robot's failure.

    ``energy``: also count and price its three gait runs (:func:`neuromap.workflows.population_energy.robot_energy`):
    the row then holds ``energy`` and ``energy_claims`` (lists of rows for energy.csv and
    energy_claims.csv, which the caller takes out of the row), or ``energy_failure``."""
    from neuromap.errors import UserError
    from neuromap.events.synth.population import draw_robot
    from neuromap.task.metrics import score
    from neuromap.workflows.population_energy import robot_energy

    t0 = time.perf_counter()
    runs = []
    rob = draw_robot(seed, population)
    row = robot_row(rob, seed)
    try:
        tr = train_robot(rob, seed, row, train_loops=train_loops, config=config)
        cfg, res, be = tr.cfg, tr.result, tr.backend
        for gait in GAITS:
            _, t2r, p2 = gait_input(tr, gait)
            run = be.run(p2.flat, res.w, cfg)
            sc = score(run.spikes, t2r.movements, cfg.dt)
            row.update({f"{gait}_hits": sc.hits, f"{gait}_movements": sc.movements,
                        f"{gait}_false": sc.false_spikes, f"{gait}_spikes": sc.spikes,
                        f"{gait}_hit_rate": sc.hit_rate, f"{gait}_false_rate": sc.false_rate})
            runs.append((gait, p2, run, len(t2r.movements)))
        row["render_s"] = tr.render_s
        row["train_s"] = tr.train_s
    except UserError as exc:
        row["failure"] = f"refused: {exc}"
    if energy and runs and not row["failure"]:
        t3 = time.perf_counter()
        try:
            row["energy"], row["energy_claims"] = robot_energy(seed, runs, cfg, res.w)
        except UserError as exc:
            row["energy_failure"] = str(exc)
        row["energy_s"] = round(time.perf_counter() - t3, 2)
    del runs
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    if not row["failure"]:
        row["failure"] = failure_reason(row)
    return row


def each_robot(fn, seeds, workers: int, crashed):
    """Run ``fn(seed)`` for every seed on ``workers`` processes and yield the results as they finish;
    a robot whose run raises is yielded as ``crashed(seed, "crashed: <type>: <message>")``: a failure
    to report, not a lost run (the benchmarks' population loop)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = {ex.submit(fn, s): s for s in seeds}
        for f in as_completed(futs):
            try:
                yield f.result()
            except Exception as exc:
                yield crashed(futs[f], f"crashed: {type(exc).__name__}: {exc}")


def robot_row(rob, seed: int) -> dict:
    """The start of a robot's row: its seed and main drawn parameters, ``failure`` empty."""
    g = rob.geometry
    return {"seed": seed, "sensor": f"{rob.sensor[0]}x{rob.sensor[1]}", "shape": g.body_shape,
            "tone": rob.draw.get("tone"), "scale": round(rob.draw.get("scale", 1.0), 3),
            "extent_px": round(rob.extent_px(), 1), "cycle_s": rob.cycle_s, "pause_s": rob.pause_s,
            "leg_order": rob.train_gait, "noise_hz": round(rob.noise_hz, 3),
            "rotation_deg": rob.rotation_deg, "centre": f"{rob.centre[0]:.0f},{rob.centre[1]:.0f}",
            "failure": ""}


@dataclass
class TrainedRobot:
    """A robot trained by :func:`train_robot`: its model (``cfg`` with the training's ROI and
    pooling; ``result`` the :class:`~neuromap.task.training.TrainingResult`, weights ``result.w``),
    the numpy ``backend`` it trained on, the training video cropped to the ROI (``src``, from
    which the gaits are re-cut) with its ground ``truth`` and ``roi``, and the seconds spent rendering and
    training."""

    seed: int
    cfg: object
    result: object
    backend: object
    src: object
    truth: object
    roi: tuple
    render_s: float
    train_s: float


def train_robot(rob, seed: int, row: dict, *, train_loops: int = 1, config="hexapod_gait") -> TrainedRobot:
    """Render ``rob``'s training video (``train_loops`` loops, noise seeded by ``seed``), preprocess
    it with the default pipeline (auto ROI and pooling) and train from zero on numpy with the
    model's leg estimator. ``row`` gains ``events``, ``and_block``, ``roi`` and the label accuracy
    and loops. A refused recording raises :class:`~neuromap.errors.UserError`."""
    from neuromap.config import load_model
    from neuromap.events.synth.robot import render_robot
    from neuromap.preprocess import preprocess
    from neuromap.snn import get_backend
    from neuromap.task.training import train

    t0 = time.perf_counter()
    rec, truth = render_robot(rob, "train", train_loops, seed)
    row["events"] = len(rec)
    t1 = time.perf_counter()
    cfg = load_model(config)
    pre = preprocess(rec, cfg, "auto")
    cfg = pre.config(cfg)
    row.update(and_block=cfg.and_block, roi=",".join(str(v) for v in pre.roi))
    be = get_backend("numpy")
    res = train(pre, cfg, be, movements=truth.movements)
    t2 = time.perf_counter()
    rep = res.label_report
    roi = pre.roi
    src = crop_to_roi(rec, roi)
    del rec, pre
    row.update(label_frame_accuracy=rep.get("frame_accuracy"), label_movement_accuracy=rep.get("movement_accuracy"),
               loops_to_converge=res.iterations_to_converge, loops_run=res.loops)
    return TrainedRobot(seed, cfg, res, be, src, truth, roi, round(t1 - t0, 2), round(t2 - t1, 2))


def gait_input(tr: TrainedRobot, gait: str, loops: int = 1):
    """One test recording of a trained robot: ``gait`` re-cut from its training video the paper's
    way (:func:`neuromap.events.synth.edit.recut`, ``loops`` loops), preprocessed with the
    training's ROI and pooling. Returns ``(recording, truth, preprocessed)``."""
    from neuromap.events.synth.edit import recut
    from neuromap.preprocess import preprocess

    r2, t2r = recut(tr.src, tr.truth, gait, loops)
    return r2, t2r, preprocess(r2, tr.cfg, tr.roi)


def crop_to_roi(rec, roi):
    """``rec`` with only the events inside ``roi`` = (x0, y0, w, h) (same sensor, duration, meta).

    The re-cut test videos are preprocessed with the training's ROI, which drops every event
    outside it; cropping the source first gives bit-for-bit the same frames (the re-cut moves
    events in time only) from a third to two thirds of the events."""
    from neuromap.events import Recording

    x0, y0, w, h = (int(v) for v in roi)
    e = rec.events
    inside = (e["x"] >= x0) & (e["x"] < x0 + w) & (e["y"] >= y0) & (e["y"] < y0 + h)
    return Recording(e[inside], rec.sensor_size, rec.duration_us, meta=dict(rec.meta))


def failure_reason(row: dict) -> str:
    """The targets a robot misses, in words ('' when it meets all)."""
    out = []
    acc = row.get("label_movement_accuracy")
    if acc is None or acc < TARGETS["label_movement_accuracy"]:
        out.append(f"labels: {0 if acc is None else acc:.0%} of movements right")
    lp = row.get("loops_to_converge")
    if lp is None or (isinstance(lp, float) and np.isnan(lp)):
        out.append(f"not converged in {row.get('loops_run')} loops")
    elif lp > TARGETS["loops"]:
        out.append(f"converged at loop {lp}")
    for g in GAITS:
        h, f = row.get(f"{g}_hit_rate"), row.get(f"{g}_false_rate")
        if h is None:
            continue
        if h < TARGETS["hit_rate"] or f > TARGETS["false_rate"]:
            out.append(f"{g}: {row[f'{g}_hits']}/{row[f'{g}_movements']} hit, {row[f'{g}_false']} false")
    return "; ".join(out)


def meets(row: dict, what: str) -> bool:
    """Whether ``row`` meets the target ``what``: labels, loops, or a gait name."""
    if row.get("failure", "").startswith("refused"):
        return False
    if what == "labels":
        a = row.get("label_movement_accuracy")
        return a is not None and a >= TARGETS["label_movement_accuracy"]
    if what == "loops":
        lp = row.get("loops_to_converge")
        return lp is not None and not (isinstance(lp, float) and np.isnan(lp)) and lp <= TARGETS["loops"]
    h, f = row.get(f"{what}_hit_rate"), row.get(f"{what}_false_rate")
    return h is not None and h >= TARGETS["hit_rate"] and f <= TARGETS["false_rate"]


def summarise(rows: list[dict], energy_claims=None) -> dict:
    """Fractions of robots meeting each target, and whether the population meets issue 10's bar;
    given the robots' ``energy_claims`` rows, also ``energy``: the paper's energy claims on the
    population (:func:`neuromap.workflows.population_energy.summarise_energy`, the same bar)."""
    n = len(rows)
    out = {"robots": n, "refused": sum(1 for r in rows if r.get("failure", "").startswith("refused"))}
    for what in ("labels", "loops") + GAITS:
        frac = sum(meets(r, what) for r in rows) / n if n else float("nan")
        out[f"{what}_fraction"] = frac
        out[f"{what}_holds"] = bool(frac >= TARGETS["robot_fraction"])
    out["all_targets_fraction"] = sum(all(meets(r, w) for w in ("labels", "loops") + GAITS) for r in rows) / n if n else float("nan")
    if energy_claims is not None:
        from neuromap.workflows.population_energy import summarise_energy

        out["energy"] = summarise_energy(energy_claims, n, bar=TARGETS["robot_fraction"])
    return out
