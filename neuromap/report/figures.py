"""Matplotlib figures of the pipeline (headless: Agg backend). Each function writes one PNG.

The cross-validation figures (:func:`raster_figure`, :func:`traces_figure`) draw a
``neuromap validate`` result (:func:`neuromap.crossval.compare.compare`) and its runs."""
from __future__ import annotations

from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LEG_COLORS = plt.cm.tab10(np.arange(6))


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gait_diagram(movements, student, duration_s, path, title=""):
    """Per leg, swing (bar) vs stance (blank) over time: expert (truth) above, student below."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 4.2), sharex=True)
    ax = axes[0]
    if movements is not None:
        for m in movements:
            ax.broken_barh([(m["start_us"] / 1e6, (m["end_us"] - m["start_us"]) / 1e6)], (m["leg"] - 0.4, 0.8),
                           color=LEG_COLORS[m["leg"] - 1])
    ax.set_title(f"expert (ground truth) {title}".strip(), fontsize=9)
    ax = axes[1]
    for leg, s, e in student.cycles:
        ax.broken_barh([(s, e - s)], (leg - 0.4, 0.8), color=LEG_COLORS[leg - 1])
    ax.set_title("student: one CPG cycle per output spike", fontsize=9)
    for ax in axes:
        ax.set_yticks(range(1, 7))
        ax.set_ylim(0.4, 6.6)
        ax.invert_yaxis()
        ax.set_ylabel("leg")
        ax.set_xlim(0, duration_s)
    axes[1].set_xlabel("time (s)")
    _save(fig, path)


def pooling_words(pre) -> tuple[str, str]:
    """(I0, I10) of the frames ``pre`` in words, with their own sizes and Andpool block: the paper's
    600x600 crop and 10x10 Andpool to 60x60 for the default model, the run's for any other."""
    h, w = pre.i10.shape[1:]
    b = int(pre.roi[2]) // w
    return f"I0 ({int(pre.roi[2])}x{int(pre.roi[3])} crop)", f"I10 ({b}x{b} Andpool -> {w}x{h})"


def lit_pixels(pre, path, movements=None):
    """Paper Fig. 5: lit pixels per frame of I0 (the ROI crop) and I10 (after the Andpool), with the
    run's frame length and sizes (:func:`pooling_words`)."""
    t = np.arange(pre.n_frames) * pre.dt
    fig, axes = plt.subplots(2, 1, figsize=(10, 4.5), sharex=True)
    axes[0].plot(t, pre.i0_lit_per_frame, lw=0.7, color="0.3")
    axes[0].set_ylabel("lit pixels in I0")
    axes[1].bar(t, pre.i10_lit_per_frame, width=pre.dt, color="C3")
    axes[1].set_ylabel("lit pixels in I10")
    axes[1].set_xlabel("time (s)")
    if movements is not None:
        for ax in axes:
            for m in movements:
                ax.axvspan(m["start_us"] / 1e6, m["end_us"] / 1e6, color=LEG_COLORS[m["leg"] - 1], alpha=0.12, lw=0)
    i0, i10 = pooling_words(pre)
    axes[0].set_title(f"lit pixels per {pre.dt * 1e3:g} ms frame: {i0} vs {i10} (shaded: leg movements)", fontsize=9)
    _save(fig, path)


def leg_frames(pre, labels, path):
    """Paper Fig. 4: for each leg, the OR of the I10 frames labelled with that leg, over the body."""
    fig, axes = plt.subplots(1, 6, figsize=(13, 2.6))
    body = pre.body.any(axis=0)
    for leg in range(1, 7):
        ax = axes[leg - 1]
        sel = labels == leg
        img = np.zeros(pre.i10.shape[1:] + (3,))
        img[body] = 0.25
        if sel.any():
            img[pre.i10[sel].any(axis=0)] = LEG_COLORS[leg - 1][:3]
        ax.imshow(img, interpolation="nearest")
        ax.set_title(f"leg {leg}: {int(pre.i10[sel].sum())} lit", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{pooling_words(pre)[1]} pixels of each leg, over the Orpooled body (grey)", fontsize=9)
    _save(fig, path)


def priors_theta(theta, labels, priors, path):
    """Paper Fig. 8: the six Gaussian priors and the measured theta of every lit frame."""
    fig, ax = plt.subplots(figsize=(8, 3.2))
    grid = np.linspace(-np.pi, np.pi, 721)
    ll = np.exp(priors.log_likelihood(grid))
    for leg in range(6):
        ax.plot(grid, ll[:, leg] / ll[:, leg].max(), color=LEG_COLORS[leg], label=f"leg {leg + 1}")
        th = theta[labels == leg + 1]
        ax.plot(th, np.full(th.size, -0.05 - 0.03 * leg), "|", color=LEG_COLORS[leg], ms=6)
    ax.set_xlabel("theta = atan2(c_y - l_y, c_x - l_x) (rad)")
    ax.set_ylabel("prior (scaled)")
    ax.legend(fontsize=7, ncol=6, loc="upper center")
    ax.set_title("leg priors and measured theta (ticks, coloured by the label given)", fontsize=9)
    _save(fig, path)


def membrane_raster(runs, cfg, path, neuron=1, titles=("before training (first pass)", "after training (last pass)")):
    """Paper Fig. 9: membrane potential of one neuron and the raster of all six, before/after."""
    fig, axes = plt.subplots(2, len(runs), figsize=(6 * len(runs), 4.8), squeeze=False, sharey="row")
    for j, run in enumerate(runs):
        t = np.arange(len(run.v)) * cfg.dt
        ax = axes[0, j]
        ax.plot(t, run.v[:, neuron - 1] * 1e3, lw=0.8, color=LEG_COLORS[neuron - 1])
        ax.axhline(cfg.v_thresh * 1e3, ls="--", color="0.5", lw=0.7)
        ax.set_ylabel(f"V of neuron {neuron} (mV)")
        ax.set_title(titles[j] if j < len(titles) else "", fontsize=9)
        ax = axes[1, j]
        for k, steps in enumerate(run.spike_steps):
            ax.plot(steps * cfg.dt, np.full(len(steps), k + 1), "|", ms=9, color=LEG_COLORS[k])
        ax.set_yticks(range(1, 7))
        ax.set_ylim(0.5, 6.5)
        ax.invert_yaxis()
        ax.set_ylabel("neuron")
        ax.set_xlabel("time (s)")
    _save(fig, path)


# ---------------------------------------------------------------------------------------------
# cross-validation

def _disagreement_steps(result: dict, ref: str) -> dict:
    """backend -> list of (neuron 0-based, step, kind) where it disagrees with ``ref``."""
    out = {}
    for p in result["pairs"]:
        if p["a"] == ref:
            out[p["b"]] = [(d["neuron"] - 1, d["step"], d["kind"]) for d in p["disagreements"]]
    return out


def raster_figure(runs: Mapping[str, SnnRun], result: dict, dt: float, path, *, movements=None, ref=None) -> None:
    """Output spikes of every backend, one sub-row per backend inside each neuron's row; spikes
    that disagree with the reference backend circled red; ground-truth movements shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(runs)
    ref = ref or names[0]
    T, n = runs[names[0]].spikes.shape
    dis = _disagreement_steps(result, ref)
    fig, ax = plt.subplots(figsize=(11, 1.0 + 0.55 * n))
    colors = plt.cm.tab10(np.arange(len(names)))
    if movements is not None:
        for mv in movements:
            ax.broken_barh([(mv["start_us"] / 1e6, (mv["end_us"] - mv["start_us"]) / 1e6)],
                           (mv["leg"] - 0.45, 0.9), color="0.9", zorder=0)
    for b, name in enumerate(names):
        off = -0.35 + 0.7 * (b + 0.5) / len(names)
        k, j = np.nonzero(runs[name].spikes)
        ax.scatter(k * dt, j + 1 + off, marker="|", s=60, color=colors[b], label=name, zorder=2)
        d = dis.get(name, [])
        if d:
            # a miss sits on the reference's sub-row step, an extra on this backend's
            ref_off = -0.35 + 0.7 * 0.5 / len(names)
            xs = [s * dt for (_, s, _) in d]
            ys = [jj + 1 + (off if kind == "extra" else ref_off) for (jj, _, kind) in d]
            ax.scatter(xs, ys, s=120, facecolors="none", edgecolors="red", linewidths=1.2, zorder=3)
    ax.scatter([], [], s=120, facecolors="none", edgecolors="red", label=f"disagrees with {ref}")
    ax.set_yticks(range(1, n + 1))
    ax.set_ylim(0.4, n + 0.6)
    ax.invert_yaxis()
    ax.set_xlim(0, T * dt)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("neuron (leg)")
    ax.legend(loc="upper right", fontsize=7, ncol=len(names) + 1)
    ax.set_title("output spikes per backend" + (" (grey: ground-truth movements)" if movements is not None else ""),
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def traces_figure(runs: Mapping[str, SnnRun], result: dict, dt: float, path, *, v_thresh=None, ref=None) -> None:
    """Left: membrane potential (mV) of each neuron, every backend overlaid. Right: |v - v_ref|
    (mV, log scale) of each backend. Red ticks: steps where a backend's spikes disagree with the
    reference's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullLocator

    names = list(runs)
    ref = ref or names[0]
    T, n = runs[names[0]].spikes.shape
    t = np.arange(T) * dt
    dis = _disagreement_steps(result, ref)
    colors = plt.cm.tab10(np.arange(len(names)))
    styles = ["-", "--", ":", "-."]
    fig, axes = plt.subplots(n, 2, figsize=(12, 1.5 * n + 0.8), sharex=True, squeeze=False)
    for j in range(n):
        ax, axd = axes[j]
        any_diff = False
        for b, name in enumerate(names):
            ax.plot(t, runs[name].v[:, j] * 1e3, styles[b % 4], color=colors[b], lw=0.9, label=name)
            if name != ref:
                d = np.abs(runs[name].v[:, j] - runs[ref].v[:, j]) * 1e3
                any_diff |= bool((d > 0).any())
                axd.plot(t, np.where(d > 0, d, np.nan), color=colors[b], lw=0.8, label=name)
        steps = sorted({s for name in names for (jj, s, _) in dis.get(name, []) if jj == j})
        if steps:
            for a_ in (ax, axd):
                a_.vlines(np.array(steps) * dt, 0, 1, transform=a_.get_xaxis_transform(), color="red", lw=0.6,
                          alpha=0.6)
        if v_thresh is not None:
            ax.axhline(v_thresh * 1e3, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(f"n{j + 1} mV", fontsize=8)
        axd.set_ylabel("|dv| mV", fontsize=8)
        ax.tick_params(labelsize=7)
        axd.tick_params(labelsize=7)
        if any_diff:
            axd.set_yscale("log")
            axd.yaxis.set_major_locator(LogLocator(numticks=4))
            axd.yaxis.set_minor_locator(NullLocator())
        else:
            axd.text(0.5, 0.5, "identical traces", transform=axd.transAxes, ha="center", va="center", fontsize=8)
    axes[0][0].legend(fontsize=7, ncol=len(names), loc="upper right")
    if len(names) > 1:
        axes[0][1].legend(fontsize=7, ncol=len(names) - 1, loc="upper right")
    axes[0][0].set_title("membrane potential (dashed grey: threshold; red: spike disagreements)", fontsize=9)
    axes[0][1].set_title(f"|v - v[{ref}]| (empty: identical)", fontsize=9)
    axes[-1][0].set_xlabel("time (s)")
    axes[-1][1].set_xlabel("time (s)")
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.05, top=0.96, wspace=0.18, hspace=0.12)
    fig.savefig(path, dpi=100)
    plt.close(fig)
