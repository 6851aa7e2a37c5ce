"""Training loop (paper Algorithm 1 around the leg estimator): loop the training recording
until the SNN has converged or ``max_loops`` passes ran.

Convergence (defined here, reported in ``training.json``): a pass is *correct* when every leg
movement of the training recording fires its own neuron and no other (:func:`neuromap.task.metrics.score`
with zero misses and zero false spikes). ``iterations_to_converge`` is the 1-based pass k from
which every later pass was correct; training stops after ``converged_loops`` correct passes in a
row. Movements come from the recording's ground truth when it has one, else from the leg
estimator (runs of lit I10 frames and their labels).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuromap.config import ModelConfig
from neuromap.task.legs import Priors, fit_priors, fixed_priors, leg_angles, movement_runs, vote_labels
from neuromap.task.metrics import score
from neuromap.preprocess import Preprocessed
from neuromap.events.truth import MOVEMENT_DTYPE


@dataclass
class TrainingResult:
    w: np.ndarray
    priors: Priors
    labels: np.ndarray            # (T,) leg label per frame, 0 = none
    theta: np.ndarray             # (T,) rad, NaN where no leg
    loops: int
    iterations_to_converge: int | None
    per_loop: list = field(default_factory=list)   # GaitScore dicts
    runs: list = field(default_factory=list)       # SnnRun of the first and last pass
    spikes: np.ndarray | None = None               # (loops*T, n) bool, every pass in order
    weight_updates: int = 0
    label_accuracy: float | None = None            # leg estimator vs ground truth, lit frames


#: Lit frames closer than this belong to one movement (a leg's lit frames come in bursts up to
#: ~0.5 s apart within a 1.2 s cycle; the training video pauses 0.8 s between legs).
MOVEMENT_GAP_S = 0.6


def movements_from_labels(labels: np.ndarray, dt: float, max_gap_s: float = MOVEMENT_GAP_S) -> np.ndarray:
    """Movements (MOVEMENT_DTYPE) estimated from per-frame leg labels: runs of one label, joined
    across gaps of up to ``max_gap_s``."""
    win = int(round(dt * 1e6))
    rows = []
    for leg in range(1, 7):
        for a, b in movement_runs(labels == leg, int(round(max_gap_s / dt))):
            rows.append((leg, a * win, b * win + win - 1))
    return np.array(rows, dtype=MOVEMENT_DTYPE)


def estimate_labels(pre: Preprocessed, cfg: ModelConfig) -> tuple[np.ndarray, np.ndarray, Priors]:
    """Leg label per frame (Algorithm 2) and the priors used (fitted or fixed)."""
    theta = leg_angles(pre.i10, pre.body, cfg.body_history)
    active = pre.i10.reshape(len(pre.i10), -1).any(axis=1)
    priors = fit_priors(theta, active, cfg.dt)[0] if cfg.priors == "fit" else fixed_priors(cfg)
    labels = priors.classify(theta)
    if cfg.label_vote:
        labels = vote_labels(labels, int(round(MOVEMENT_GAP_S / cfg.dt)))
    return labels, theta, priors


def label_accuracy(labels: np.ndarray, movements: np.ndarray, dt: float) -> float | None:
    """Fraction of labelled frames inside a ground-truth movement whose label is that leg."""
    win = int(round(dt * 1e6))
    truth = np.zeros(len(labels), dtype=np.int8)
    for m in movements:
        truth[m["start_us"] // win: m["end_us"] // win + 1] = m["leg"]
    sel = (labels > 0) & (truth > 0)
    return float((labels[sel] == truth[sel]).mean()) if sel.any() else None


def train(pre: Preprocessed, cfg: ModelConfig, backend, *, movements: np.ndarray | None = None,
          max_loops: int | None = None, progress=None) -> TrainingResult:
    """Train from zero weights by looping ``pre`` (one pass = the whole recording).

    ``backend`` is a :class:`~neuromap.snn.backend.Backend` (``get_backend(name)``).
    """
    labels, theta, priors = estimate_labels(pre, cfg)
    truth_known = movements is not None
    if movements is None:
        movements = movements_from_labels(labels, cfg.dt)
    frames = pre.flat
    T = len(frames)
    w = np.zeros((cfg.n_neurons, frames.shape[1]))
    state, per_loop, runs, all_spikes = None, [], [], []
    max_loops = max_loops or cfg.max_loops
    correct_since, streak, updates = None, 0, 0
    lit = frames.any(axis=1) & (labels > 0)
    loops = 0
    for loop in range(max_loops):
        run, state = backend.train_pass(frames, labels, w, cfg, state=state, step0=loop * T)
        loops = loop + 1
        all_spikes.append(run.spikes)
        updates += int(lit.sum())
        sc = score(run.spikes, movements, cfg.dt)
        per_loop.append(sc.to_dict())
        if loop == 0:
            runs.append(run)
        if sc.perfect:
            correct_since = loops if correct_since is None else correct_since
            streak += 1
        else:
            correct_since, streak = None, 0
        if progress is not None:
            progress(sc)
        if streak >= cfg.converged_loops:
            break
    runs.append(run)
    return TrainingResult(w=w, priors=priors, labels=labels, theta=theta, loops=loops,
                          iterations_to_converge=correct_since, per_loop=per_loop, runs=runs,
                          spikes=np.concatenate(all_spikes),
                          weight_updates=updates,
                          label_accuracy=label_accuracy(labels, movements, cfg.dt) if truth_known else None)
