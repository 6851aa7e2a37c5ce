r"""How well the two fixed-point mappings keep the float model's spikes, regime by regime.

:func:`sweep` runs, for every regime of a grid (input density x weight scale x refractory
period, plus the stress case), the float reference (:mod:`neuromap.snn.reference`), the Loihi 1
CUBA mapping (the ``lava-fixed`` backend's integers, by its integer twin
:func:`neuromap.loihi.mapping.loihi_run`, which the backend conformance suite checks equal to
Lava's bit-accurate LIF bit for bit) and the Loihi 2 fixed-point conductance neuron (:mod:`neuromap.snn.lava_loihi2`, by its integer
twin :func:`neuromap.loihi.cond_fixed.run_int`), on the same frames and weights, and measures per
mapping, relative to the float spikes: ``within1`` = share of float spikes matched one-to-one by a
spike of the same neuron at most 1 step away, ``extra`` = unmatched fixed-point spikes / float
spikes (:func:`neuromap.crossval.compare.match_within`); where the float model is silent,
``within1`` is 1 and ``extra`` is the number of fixed-point spikes (0 meets the target).

Inputs (deterministic, seeded): T frames of N = 3600 inputs in which 40 % of the frames are
"movement" frames (bursts of 3-8 frames, like a leg's) with a share ``density`` of the inputs lit
at random, the other frames empty; weights either ``trained`` (30 random inputs per neuron,
uniform in [0, w_max], like a trained model's) or ``dense`` uniform in [0, ``scale``]. The
*stress* regime is the one the Loihi 1 mapping failed on: dense weights in [0, 5], 30 % of the
inputs lit, a 3-step refractory period, ~200 frames (here: ``stress_frames``, the movement frames
of a real tripod recording when given, else the synthetic bursts). *Activity* (x axis of
:func:`figure`) is float output spikes per neuron per step.

Targets (issue 11): the Loihi 2 conductance neuron >= 95 % within +-1 step and <= 5 % extra in
every regime; the Loihi 1 mapping's numbers are reported, not targeted.
"""
from __future__ import annotations

import itertools

import numpy as np

from neuromap.config import ModelConfig

TARGET_WITHIN1 = 0.95
TARGET_EXTRA = 0.05
DENSITIES = (0.003, 0.01, 0.03, 0.3)
WEIGHTS = (("trained", 1.0), ("trained", 5.0), ("dense", 0.005), ("dense", 0.05), ("dense", 0.5), ("dense", 5.0))
REFRACTORY_STEPS = (3, 10, 50)


def burst_frames(rng, T: int, N: int, density: float, active_share: float = 0.4) -> np.ndarray:
    """(T, N) bool: bursts of 3-8 movement frames covering ~``active_share`` of T, ``density`` lit."""
    active = np.zeros(T, bool)
    k = 0
    while k < T:
        gap = int(rng.integers(3, 9) * (1 - active_share) / active_share)
        k += gap
        n = int(rng.integers(3, 9))
        active[k:k + n] = True
        k += n
    return (rng.random((T, N)) < density) & active[:, None]


def weights(rng, kind: str, scale: float, n: int, N: int) -> np.ndarray:
    if kind == "trained":
        w = np.zeros((n, N))
        for j in range(n):
            w[j, rng.choice(N, 30, replace=False)] = rng.uniform(0, scale, 30)
        return w
    return rng.random((n, N)) * scale


def agreement(ref: np.ndarray, other: np.ndarray) -> dict:
    from neuromap.crossval.compare import match_within

    tot = nb = m = 0
    for j in range(ref.shape[1]):
        a, b = np.flatnonzero(ref[:, j]), np.flatnonzero(other[:, j])
        tot, nb, m = tot + len(a), nb + len(b), m + match_within(a, b, 1)
    return {"float_spikes": int(tot), "spikes": int(nb),
            "within1": float(m / tot) if tot else (1.0 if nb == 0 else 0.0),
            "extra": float((nb - m) / tot) if tot else float(nb)}


def cuba_spikes(frames: np.ndarray, w: np.ndarray, cfg: ModelConfig) -> np.ndarray:
    """Spikes of the Loihi 1 CUBA mapping (``lava-fixed``'s integers) by the numpy integer model."""
    from neuromap.loihi.mapping import loihi_run, map_model

    m = map_model(cfg, w)
    return loihi_run(frames, m.quantize(w), m)[0]


def cond_spikes(frames: np.ndarray, w: np.ndarray, cfg: ModelConfig) -> np.ndarray:
    """Spikes of the Loihi 2 fixed-point conductance neuron (its integer twin)."""
    from neuromap.loihi.cond_fixed import map_cond, run_int

    p = map_cond(cfg, w)
    return run_int(frames, p.quantize(w), p)["spikes"]


def regime(cfg: ModelConfig, frames: np.ndarray, w: np.ndarray, refractory_steps: int, **label) -> dict:
    from neuromap.snn import reference

    c = cfg.replace(refractory=refractory_steps * cfg.dt)
    ref = reference.run(frames, w, c).spikes
    row = dict(label, refractory_steps=int(refractory_steps), frames=int(len(frames)),
               activity=float(ref.mean()), lit_per_frame=float(frames.sum(axis=1).mean()))
    for name, fn in (("loihi1_cuba", cuba_spikes), ("loihi2_cond", cond_spikes)):
        a = agreement(ref, fn(frames, w, c))
        row.update({f"{name}_{k}": v for k, v in a.items() if k != "float_spikes"})
        row["float_spikes"] = a["float_spikes"]
    row["loihi2_cond_meets_target"] = bool(row["loihi2_cond_within1"] >= TARGET_WITHIN1
                                           and row["loihi2_cond_extra"] <= TARGET_EXTRA)
    return row


def sweep(cfg: ModelConfig, *, T: int = 250, seed: int = 7, stress_frames: np.ndarray | None = None,
          densities=DENSITIES, weight_kinds=WEIGHTS, refractory=REFRACTORY_STEPS):
    """The grid plus the stress regime; a pandas DataFrame, one row per regime (module docstring)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    n, N = cfg.n_neurons, cfg.n_inputs
    rows = []
    for (kind, scale), dens, refr in itertools.product(weight_kinds, densities, refractory):
        fr = burst_frames(rng, T, N, dens)
        rows.append(regime(cfg, fr, weights(rng, kind, scale, n, N), refr, weights=f"{kind} [0, {scale:g}]",
                           density=dens, case="grid"))
    if stress_frames is not None:
        act = np.asarray(stress_frames).reshape(len(stress_frames), -1).any(axis=1)
        fr = (rng.random((len(act), N)) < 0.3) & act[:, None]
        case = "stress (tripod movement frames)"
    else:
        fr = burst_frames(rng, 200, N, 0.3)
        case = "stress (synthetic bursts)"
    rows.append(regime(cfg, fr, weights(rng, "dense", 5.0, n, N), 3, weights="dense [0, 5]", density=0.3, case=case))
    return pd.DataFrame(rows)


def figure(table, path) -> None:
    """Error against activity, both mappings: share of float spikes missed (1 - within +-1) and
    extra spikes, per regime."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharex=True)
    x = np.maximum(table["activity"].to_numpy(), 1e-4)
    for ax, what, ttl, tgt in ((axes[0], "within1", "float spikes not matched within ±1 step", 1 - TARGET_WITHIN1),
                               (axes[1], "extra", "extra spikes (share of float spikes)", TARGET_EXTRA)):
        for name, mk, lab in (("loihi1_cuba", "o", "Loihi 1 CUBA mapping (lava-fixed)"),
                              ("loihi2_cond", "s", "Loihi 2 fixed-point conductance neuron")):
            y = table[f"{name}_{what}"].to_numpy()
            y = 1 - y if what == "within1" else y
            ax.scatter(x, 100 * y, marker=mk, label=lab, alpha=0.8)
        st = table["case"].str.startswith("stress").to_numpy()
        ax.scatter(x[st], 100 * (1 - table["loihi1_cuba_within1"][st] if what == "within1"
                                 else table["loihi1_cuba_extra"][st]), s=160, facecolors="none",
                   edgecolors="k", label="stress case")
        ax.axhline(100 * tgt, color="r", lw=0.8, ls="--", label="target (Loihi 2 mapping)")
        ax.set_xscale("log")
        ax.set_xlabel("activity (float output spikes per neuron per step)")
        ax.set_ylabel("%")
        ax.set_title(ttl, fontsize=10)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
