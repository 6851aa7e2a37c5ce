"""Training labels: where they come from and how good they are.

A training pass teaches neuron k the lit I10 pixels of the frames labelled leg k. Labels come from

* ``estimator`` (default): the model's leg estimator, ``leg_estimator = "clusters"``
  (:mod:`neuromap.task.leg_clusters`, robust) or ``"paper"`` (Algorithm 2, :mod:`neuromap.task.legs`);
* ``truth``: the recording's ground truth (``<stem>.truth.json``: servo logs or annotations); every
  frame inside a movement of leg k is labelled k. With truth labels an estimator failure and a
  learning failure can be told apart.

:func:`label_report` says, per leg, how many movements and frames carry its label and with which
confidence, and, when the ground truth is known, how many frames and movements were labelled
right and the confusion matrix (rows: true leg 1..6, then "none" for lit frames outside every
movement; columns: label 0 = none, 1..6). A movement is labelled right when the most common
label of its labelled lit frames is its leg (a movement with no labelled lit frame is wrong).
A movement with no lit frame at all is also *unseen* (``movements_unseen``, ``unseen_legs``): no
label can be right there, whatever the source, because I10 never lit while it ran (the region of
interest or the Andpool block miss that leg); with ``truth`` labels these are the only movements
that are not right. A leg whose label no lit frame carries has no confidence (None), for every source.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuromap.config import window_us
from neuromap.errors import UserError
from neuromap.events.truth import MOVEMENT_DTYPE

LABEL_SOURCES = ("estimator", "truth")
#: Algorithm 2 baseline: lit frames closer than this belong to one movement (a leg's lit frames
#: come in bursts up to ~0.5 s apart within a 1.2 s cycle; neuromap's video pauses 0.8 s between legs).
MOVEMENT_GAP_S = 0.6


@dataclass
class Labels:
    labels: np.ndarray           # (T,) leg 1..6 per frame, 0 = none
    theta: np.ndarray            # (T,) rad, NaN where no leg
    priors: object               # neuromap.task.legs.Priors (fitted, fixed or from the clusters)
    movements: np.ndarray        # MOVEMENT_DTYPE, the labelled movements
    source: str                  # "estimator: clusters", "estimator: paper", "truth"
    per_leg: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)


def frames_of(movements: np.ndarray, T: int, dt: float) -> np.ndarray:
    """(T,) true leg of each frame (0 outside every movement; later movements win overlaps)."""
    win = window_us(dt)
    truth = np.zeros(T, dtype=np.int8)
    for m in movements:
        # (a re-cut can start a movement before t = 0: a negative start would index from the end)
        truth[max(int(m["start_us"] // win), 0): min(int(m["end_us"] // win) + 1, T)] = m["leg"]
    return truth


def _movements(runs, dt) -> np.ndarray:
    win = window_us(dt)
    return np.array([(leg, a * win, b * win + win - 1) for leg, a, b in runs], dtype=MOVEMENT_DTYPE)


def estimated(pre, cfg) -> Labels:
    """Labels of the model's leg estimator."""
    from neuromap.task import legs

    if cfg.leg_estimator == "paper":
        theta = legs.leg_angles(pre.i10, pre.body, cfg.body_history)
        active = pre.i10.reshape(len(pre.i10), -1).any(axis=1)
        priors = legs.fit_priors(theta, active, cfg.dt)[0] if cfg.priors == "fit" else legs.fixed_priors(cfg)
        lab = priors.classify(theta)
        gap = int(round(MOVEMENT_GAP_S / cfg.dt))
        if cfg.label_vote:
            lab = legs.vote_labels(lab, gap)
        runs = [(k, a, b) for k in range(1, 7) for a, b in legs.movement_runs(lab == k, gap)]
        per = [{"leg": k, "movements": sum(1 for r in runs if r[0] == k), "frames": int((lab == k).sum()),
                "confidence": None} for k in range(1, 7)]
        return Labels(lab, theta, priors, _movements(sorted(runs, key=lambda r: r[1]), cfg.dt),
                      "estimator: paper", per)
    from neuromap.task.leg_clusters import estimate

    est = estimate(pre.i10, cfg.dt)
    widths = []
    for k in range(1, 7):
        th = est.theta[est.labels == k]
        z = np.exp(1j * th).mean() if th.size else 1.0
        widths.append(max(float(np.sqrt(max(-2 * np.log(max(abs(z), 1e-12)), 0.0))), 0.05))
    c0 = est.centres.mean(axis=0)
    means = np.arctan2(c0[1] - est.centres[:, 1], c0[0] - est.centres[:, 0])
    priors = legs.Priors(np.asarray(means), np.asarray(widths))
    return Labels(est.labels, est.theta, priors, _movements([m[:3] for m in est.movements], cfg.dt),
                  "estimator: clusters", est.per_leg(),
                  {"heading_xy": est.heading.tolist(), "heading_consistency": est.heading_consistency,
                   "multi_blob_fraction": est.multi_blob_fraction,
                   "leg_centres_i10": est.centres.round(2).tolist()})


def from_truth(pre, cfg, movements) -> Labels:
    """Labels from ground-truth movements (every frame of a movement, lit or not, gets its leg;
    only lit frames teach anything)."""
    from neuromap.task.legs import Priors

    if movements is None or len(movements) == 0:
        raise UserError("--labels truth needs the recording's ground truth (<stem>.truth.json beside it) "
                        "with at least one movement")
    lab = frames_of(movements, pre.n_frames, cfg.dt)
    lit = pre.flat.any(axis=1)
    per = []
    for k in range(1, 7):
        n = int(((lab == k) & lit).sum())
        per.append({"leg": k, "movements": int((movements["leg"] == k).sum()), "frames": n,
                    "confidence": 1.0 if n else None})
    theta = np.full(pre.n_frames, np.nan)
    return Labels(lab, theta, Priors(np.asarray(cfg.prior_means, float), np.asarray(cfg.prior_widths, float)),
                  np.asarray(movements, MOVEMENT_DTYPE), "truth", per)


def get_labels(pre, cfg, source: str = "estimator", truth_movements=None) -> Labels:
    if source not in LABEL_SOURCES:
        raise UserError(f"labels must be one of {', '.join(LABEL_SOURCES)}, got {source!r}")
    return from_truth(pre, cfg, truth_movements) if source == "truth" else estimated(pre, cfg)


def label_report(lab: Labels, lit: np.ndarray, dt: float, truth_movements=None) -> dict:
    """Per-leg counts and confidence; with ground truth: frame and movement accuracy, confusion."""
    rep = {"source": lab.source, "per_leg": lab.per_leg, **lab.extra}
    if truth_movements is None:
        return rep
    T = len(lab.labels)
    true = frames_of(truth_movements, T, dt)
    conf = np.zeros((7, 7), dtype=np.int64)          # rows: true leg 1..6, none; cols: label 0..6
    for t in np.flatnonzero(lit):
        conf[(true[t] - 1) if true[t] else 6, lab.labels[t]] += 1
    sel = lit & (true > 0) & (lab.labels > 0)
    win = window_us(dt)
    right, unseen = [], []
    for m in truth_movements:
        a, b = max(int(m["start_us"] // win), 0), min(int(m["end_us"] // win) + 1, T)
        seg = lab.labels[a:b][lit[a:b] & (lab.labels[a:b] > 0)]
        right.append(bool(seg.size) and int(np.bincount(seg, minlength=7).argmax()) == int(m["leg"]))
        if not lit[a:b].any():
            unseen.append(int(m["leg"]))
    rep.update({
        "frame_accuracy": float((lab.labels[sel] == true[sel]).mean()) if sel.any() else None,
        "lit_frames_in_movements": int((lit & (true > 0)).sum()),
        "lit_frames_in_movements_unlabelled": int((lit & (true > 0) & (lab.labels == 0)).sum()),
        "movement_accuracy": float(np.mean(right)) if right else None,
        "movements_right": int(np.sum(right)), "movements": len(right),
        "movements_unseen": len(unseen), "unseen_legs": sorted(set(unseen)),
        "confusion": {"rows": ["true leg 1", "2", "3", "4", "5", "6", "none (outside movements)"],
                      "columns": ["label none", "1", "2", "3", "4", "5", "6"], "lit_frames": conf.tolist()},
    })
    return rep
