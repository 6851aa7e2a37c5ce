r"""Leg estimator (paper Algorithm 2): which leg made the lit pixels of a training frame.

For frame t, with :math:`I_0` the cropped binary frame and :math:`I_{10} = \mathrm{Andpool}_{10}(I_0)`:

.. math::

    B[t] = \mathrm{Orpool}_{5}(\mathrm{Andpool}_{2}(I_0[t]))  \quad (60\times60, \text{on the } I_{10} \text{ grid}) \\
    I_{body}[t] = \neg I_{10}[t] \wedge \bigvee_{i=0}^{h} B[t-i] \qquad (h = \texttt{body\_history} = 10) \\
    c = \mathrm{centroid}(I_{body}[t]), \quad l = \mathrm{centroid}(I_{10}[t]), \quad
    \theta = \mathrm{atan2}(c_y - l_y,\; c_x - l_x) \\
    \mathrm{leg} = \arg\max_L\; \mathcal{N}(\mathrm{wrap}(\theta - \mu_L);\, 0, \sigma_L)

With ``label_vote`` (the default), every frame of one movement then gets the majority label of
the movement's frames (:func:`vote_labels`): in a one-leg-at-a-time training video a movement is
one leg, and a frame misclassified at the end of a sweep would otherwise be taught to the wrong
neuron again on every pass of the looped video.

(The paper's 10x10 Orpool after a 2x2 Andpool lands on 30x30; a 5x5 Orpool keeps I_body on
I10's 60x60 grid.) ``wrap`` maps an angle difference to [-pi, pi). Centroids are (x, y) =
(column, row) means of the lit cells, in I10 cells. Leg numbering: see
``models/hexapod_gait.toml`` (1 left-front ... 6 right-front, going round the body).

Priors are either fixed (``prior_means`` shifted by ``prior_rotation``) or fitted from the
training recording (:func:`fit_priors`): its legs move one at a time in the order 1..6, so the
k-th run of lit frames is leg k mod 6 + 1 (or, when the runs are not clear, the theta clusters
on the circle numbered in order of appearance); each leg's Gaussian is the circular mean and
standard deviation of its frames' theta.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuromap.errors import UserError


def wrap(a):
    """Wrap angles (or angle differences) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def body_history(body: np.ndarray, h: int) -> np.ndarray:
    """OR of ``body[t-h .. t]`` for each t (frames before the start count as empty)."""
    out = body.copy()
    for i in range(1, h + 1):
        out[i:] |= body[:-i]
    return out


def centroid(img: np.ndarray) -> tuple[float, float] | None:
    """(x, y) mean of lit cells of a 2-D bool image, or None if none is lit."""
    ys, xs = np.nonzero(img)
    if xs.size == 0:
        return None
    return float(xs.mean()), float(ys.mean())


def leg_angles(i10: np.ndarray, body: np.ndarray, h: int) -> np.ndarray:
    """theta per frame (NaN where I10 or I_body is empty). ``i10``, ``body``: (T, H, W) bool."""
    ib = body_history(body, h) & ~i10
    theta = np.full(len(i10), np.nan)
    for t in np.flatnonzero(i10.reshape(len(i10), -1).any(axis=1)):
        l, c = centroid(i10[t]), centroid(ib[t])
        if c is not None:
            theta[t] = np.arctan2(c[1] - l[1], c[0] - l[0])
    return theta


@dataclass(frozen=True)
class Priors:
    means: np.ndarray   # (6,) rad
    widths: np.ndarray  # (6,) rad

    def log_likelihood(self, theta) -> np.ndarray:
        d = wrap(np.asarray(theta, dtype=float)[..., None] - self.means)
        return -0.5 * (d / self.widths) ** 2 - np.log(self.widths)

    def classify(self, theta) -> np.ndarray:
        """Leg 1..6 of each theta (argmax of the Gaussians); 0 where theta is NaN."""
        theta = np.asarray(theta, dtype=float)
        legs = np.argmax(self.log_likelihood(np.nan_to_num(theta)), axis=-1) + 1
        return np.where(np.isnan(theta), 0, legs).astype(np.int8)


def fixed_priors(cfg) -> Priors:
    return Priors(wrap(np.asarray(cfg.prior_means) + cfg.prior_rotation), np.asarray(cfg.prior_widths, float))


def movement_runs(active: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """Group steps where ``active`` is True into runs, joining runs separated by <= max_gap idle steps.
    Returns [(first, last)] inclusive step indices."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    return list(zip(starts.tolist(), ends.tolist()))


def vote_labels(labels: np.ndarray, max_gap: int) -> np.ndarray:
    """Give every frame of a movement (a run of labelled frames, gaps of <= ``max_gap`` idle frames
    joined) the most common label of its frames (ties: the smaller leg number)."""
    out = labels.copy()
    for a, b in movement_runs(labels > 0, max_gap):
        seg = labels[a:b + 1]
        votes = np.bincount(seg[seg > 0], minlength=7)
        out[a:b + 1][seg > 0] = int(np.argmax(votes))
    return out


def fit_priors(theta: np.ndarray, active: np.ndarray, dt: float, *, n_legs: int = 6,
               max_gap_s: float = 0.6, min_separation: float = 0.1,
               min_width: float = 0.05) -> tuple[Priors, np.ndarray]:
    """Fit one Gaussian per leg from a one-leg-at-a-time training recording (legs in order 1..n).

    Which frames belong to which leg, two ways, the first that applies:

    1. *in time*: the lit frames form runs (gaps of at most ``max_gap_s`` joined; a training video
       pauses between legs). If their number is a multiple of ``n_legs``, run k is leg
       k mod n + 1 (the training video moves legs 1..n in that order).
    2. *in angle*: otherwise the theta of all lit frames are sorted round the circle and cut at
       the ``n_legs`` widest gaps into clusters, numbered by the time of their first frame.

    Each leg's Gaussian is the circular mean and circular standard deviation of its frames' theta.
    Returns the priors and the leg (1..n, 0 = none) assigned to every frame.
    """
    ok = active & ~np.isnan(theta)
    idx = np.flatnonzero(ok)
    if idx.size < n_legs:
        raise UserError(f"cannot fit leg priors: only {idx.size} frames of the training recording show a leg; "
                        f"need at least {n_legs} (or use priors = \"fixed\" in the model file)")
    legs = np.zeros(len(theta), dtype=np.int8)
    runs = movement_runs(ok, int(round(max_gap_s / dt)))
    if len(runs) % n_legs == 0:
        for k, (a, b) in enumerate(runs):
            legs[a:b + 1][ok[a:b + 1]] = k % n_legs + 1
    else:
        legs[idx] = _angle_clusters(theta[idx], idx, n_legs, min_separation)
    means, widths = np.zeros(n_legs), np.zeros(n_legs)
    for leg in range(1, n_legs + 1):
        z = np.exp(1j * theta[legs == leg]).mean()
        means[leg - 1] = np.angle(z)
        widths[leg - 1] = max(float(np.sqrt(max(-2 * np.log(max(abs(z), 1e-12)), 0.0))), min_width)
    return Priors(means, widths), legs


def _angle_clusters(th, times, n_legs, min_separation) -> np.ndarray:
    """Leg 1..n of each angle: cut the sorted circle at the n widest gaps, number by first time."""
    th = wrap(th)
    order = np.argsort(th)
    srt = th[order]
    gaps = np.diff(np.r_[srt, srt[0] + 2 * np.pi])       # gap after each sorted value
    cut = np.sort(np.argsort(gaps)[-n_legs:])             # the n widest gaps
    if gaps[cut].min() < min_separation:
        raise UserError(f"cannot fit leg priors: the training recording is not one leg at a time with pauses, "
                        f"and the legs' angles are not separated (narrowest gap {gaps[cut].min():.2f} rad); "
                        f"use priors = \"fixed\" in the model file")
    cluster_sorted = np.zeros(th.size, dtype=np.int64)
    for c, (a, b) in enumerate(zip(cut, np.r_[cut[1:], cut[0] + th.size])):
        cluster_sorted[np.arange(a + 1, b + 1) % th.size] = c
    cluster = np.empty(th.size, dtype=np.int64)
    cluster[order] = cluster_sorted
    first_time = [times[cluster == c].min() for c in range(n_legs)]
    leg_of_cluster = np.empty(n_legs, dtype=np.int64)
    leg_of_cluster[np.argsort(first_time)] = np.arange(1, n_legs + 1)
    return leg_of_cluster[cluster]
