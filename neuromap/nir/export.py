r"""A trained neuromap model directory -> a NIR graph (``neuromap export MODEL_DIR --format nir``).

The graph (NIR 1.0 nodes, C-order flattening, dt in the graph's metadata)::

    input   Input (1, H, W)                 the ROI's binary event frame I0 (one per dt)
    andpool SumPool2d(kernel b, stride b)    per-block count of lit pixels
    andpool_fire Threshold(k - 1/2)          fires iff >= k of the b^2 pixels are lit: the Andpool as a neuron
                                             (k = neuromap.pooling.and_threshold(b, and_fraction); k = b^2: all)
    flatten Flatten (1, H/b, W/b) -> N       C order (row-major), the I10 pixel order of neuromap
    synapses Affine(weight (6, N), bias 0)   the trained weights as Loihi holds them (8-bit mantissas x q)
    neurons CubaLIF(6)                       the fixed-point CUBA mapping of the paper's neuron
    output  Output (6,)

NIR has no conductance-based neuron, so the neurons are the CUBA form of
:mod:`neuromap.loihi.mapping` (the driving force V_exc - V replaced by the constant E_eff, the
shunting term dropped), with Loihi's own decays and the weights rounded to 8 bits, in NIR's
units (volts, seconds; a spike is a unit impulse):

- ``tau_syn = dt * 4096 / (du + 1)``, ``tau_mem = dt * 4096 / dv`` (the decays Loihi applies; under
  neuromap's forward-Euler reading of NIR they give exactly Loihi's factors ``1 - (du+1)/4096`` and
  ``1 - dv/4096``);
- ``w_in = tau_syn``: one input spike of weight w raises I by w (the conductance increment of
  the paper's model); ``r = E_eff (dt/tau) / (dv/4096)`` (V per unit of g: E_eff, times the ratio
  of the model's dt/tau, which the mapping folds into the weights, to Loihi's decay dv/4096, so the
  per-step gain is the mapping's exactly); ``v_leak = v_reset = V_rest``,
  ``v_threshold = V_thresh``;
- the 2 s refractory period has no NIR parameter: it is written in the node's metadata
  (``neuromap_refractory_s``), which other NIR tools ignore (their neuron can fire again at once).
- the model's ``reset_conductance`` (g_e <- 0 at a spike, held at 0 while refractory) has no NIR
  parameter either: it is written in the node's metadata (``neuromap_reset_current``: I <- 0 at a
  spike and held at 0 while refractory), which neuromap's import runs and other NIR tools ignore
  (their I integrates through the period).

What this approximates is measured by :func:`agreement` and written into the graph's metadata
when a recording is given (``neuromap export --check REC``). The check is judged by the target of
the fixed-point mapping the graph is (:func:`neuromap.crossval.verdict.meets_within1`: 95 % of the
conductance model's spikes within +-1 step, at most 5 % extra; spikes in one and none in the other
fail it), and a check that fails it is refused: one ``error:`` line, exit 2, nothing written
(measured before: v_thresh 0.1 mV below v_exc passed its own check with "0/0 spikes at the same
step, 12 NIR spikes", exit 0). A model whose CUBA form does not fire like it
(:func:`neuromap.loihi.driving_force.firing_mismatch`, which ``lava-fixed`` refuses) is exported
with a ``warning:`` line and the reason in the approximation's metadata.
"""
from __future__ import annotations

import json
import warnings

import numpy as np

from neuromap.errors import UserError
from neuromap.nir.nodes import REFRACTORY_KEY, RESET_CURRENT_KEY

CONVENTIONS = ("neuromap NIR conventions: one step per dt (metadata 'dt', seconds); a spike is a unit "
               "impulse landing whole in its step; forward Euler; I before v in a step; spike iff v > "
               "v_threshold, then v = v_reset; feed-forward edges have no delay; refractory steps in node "
               "metadata 'neuromap_refractory_s' (NIR has none); initial v = v_leak (IF: v_reset), I = 0")


def export_graph(model_dir, *, check: dict | None = None):
    """The NIR graph of the trained model in ``model_dir``; ``check`` (from :func:`agreement`) goes
    into the metadata."""
    from neuromap.nir import require_nir

    nir = require_nir()

    from neuromap import __version__
    from neuromap.loihi.driving_force import firing_mismatch
    from neuromap.loihi.mapping import DECAY_UNITY, map_model
    from neuromap.rundir import load_trained

    cfg, w = load_trained(model_dir)
    if check is not None and not check.get("meets_target", True):
        raise UserError(f"export --check: the NIR graph does not reproduce the conductance model on "
                        f"{check['recording']}: {check['judged']}; nothing written")
    m = map_model(cfg, w, chip_limits=False)   # (NIR is not Loihi 1: its refractory limit does not apply)
    mismatch = firing_mismatch(cfg, m.e_eff)
    if mismatch:
        warnings.warn(f"export: the graph's CubaLIF neurons do not fire like the model: {mismatch}", stacklevel=2)
    wq = m.weights_from_mantissa(m.quantize(w))
    b, k = cfg.and_block, cfg.and_threshold
    x, y, rw, rh = cfg.roi
    n, N = w.shape
    if m.dv <= 0:
        raise UserError("model: tau is so long that Loihi's voltage decay is 0; NIR needs a finite tau_mem")
    tau_syn = cfg.dt * DECAY_UNITY / (m.du + 1)
    tau_mem = cfg.dt * DECAY_UNITY / m.dv
    one = np.ones(n)
    # the mapping's input gain per step is (dt/tau) E_eff per unit g, its decay dv/4096: NIR's gain
    # (dt/tau_mem) r with tau_mem = dt 4096/dv needs r = E_eff (dt/tau) / (dv/4096)
    r = m.e_eff * (cfg.dt / cfg.tau) / (m.dv / DECAY_UNITY)
    neurons = nir.CubaLIF(tau_syn=tau_syn * one, tau_mem=tau_mem * one, r=r * one, v_leak=cfg.v_rest * one,
                          v_threshold=cfg.v_thresh * one, v_reset=cfg.v_rest * one, w_in=tau_syn * one,
                          metadata={REFRACTORY_KEY: float(m.refractory_steps * cfg.dt),
                                    RESET_CURRENT_KEY: bool(m.reset_current),
                                    "neuromap_role": "the paper's six leg neurons, Loihi CUBA mapping"})
    nodes = {
        "input": nir.Input(input_type={"input": np.array([1, rh, rw])}),
        "andpool": nir.SumPool2d(kernel_size=np.array([b, b]), stride=np.array([b, b]), padding=np.array([0, 0])),
        "andpool_fire": nir.Threshold(threshold=np.full((1, rh // b, rw // b), k - 0.5),
                                      metadata={"neuromap_role": f"Andpool: fires iff {_lit(k, b)} pixels are lit"}),
        "flatten": nir.Flatten(input_type={"input": np.array([1, rh // b, rw // b])}, start_dim=0, end_dim=-1),
        "synapses": nir.Affine(weight=wq, bias=np.zeros(n)),
        "neurons": neurons,
        "output": nir.Output(output_type={"output": np.array([n])}),
    }
    edges = [("input", "andpool"), ("andpool", "andpool_fire"), ("andpool_fire", "flatten"),
             ("flatten", "synapses"), ("synapses", "neurons"), ("neurons", "output")]
    approx = {
        "neuron": "conductance LIF -> CUBA LIF: g (V_exc - V) ~ g E_eff, E_eff = %.6g V (true driving force "
                  "%.6g..%.6g V); shunting term -g (V - V_rest) dropped" % (
                      m.e_eff, cfg.v_exc - cfg.v_thresh, cfg.v_exc - cfg.v_rest)
                  + ("" if mismatch is None else f"; does NOT fire like the model: {mismatch}"),
        "decays": f"tau_syn {tau_syn:.6g} s (model {cfg.tau_ge}), tau_mem {tau_mem:.6g} s (model {cfg.tau}): Loihi's 12-bit decays",
        "weights": f"8-bit mantissas x q = {m.q:.6g} (max rel. rounding error "
                   f"{_max_rel(w, wq):.3g})",
        "refractory": f"{m.refractory_steps} steps ({m.refractory_steps * cfg.dt:g} s) in node metadata only",
        "conductance_reset": ("I <- 0 at a spike and held at 0 while refractory (the model's reset_conductance) "
                              "in node metadata only" if cfg.reset_conductance else
                              "none (reset_conductance = false): I integrates through the refractory period, as the model's g_e"),
        "spike_agreement": check if check is not None else "not measured (neuromap export --check REC)",
    }
    model = cfg.to_dict()
    meta = {"dt": float(cfg.dt), "generator": f"neuromap {__version__}", "neuromap_conventions": CONVENTIONS,
            "neuromap_approximation": json.dumps(approx), "neuromap_model": json.dumps(model),
            "neuromap_loihi": json.dumps({k: v for k, v in m.to_dict().items() if k != "notes"})}
    graph = nir.NIRGraph(nodes=nodes, edges=edges, metadata=meta, type_check=True)
    return graph


def _lit(k: int, b: int) -> str:
    return f"all {b * b}" if k == b * b else f"at least {k} of its {b * b}"


def _max_rel(w, wq) -> float:
    nz = w > 0
    return float(np.max(np.abs(wq[nz] - w[nz]) / w[nz])) if nz.any() else 0.0


def agreement(model_dir, recording) -> dict:
    """Spikes of the exported graph (numpy reference of :mod:`neuromap.snn.graph`) against the
    paper's conductance model (numpy reference) on ``recording``'s I10 frames, judged by the
    fixed-point target (``meets_target``, ``judged``: module docstring)."""
    from neuromap.crossval.compare import compare_pair
    from neuromap.crossval.verdict import TARGETS, meets_within1
    from neuromap.frames.roi import roi_from_arg
    from neuromap.nir.import_ import network_from_graph
    from neuromap.preprocess import input_frames
    from neuromap.rundir import load_trained
    from neuromap.snn import graph, reference

    cfg, w = load_trained(model_dir)
    frames, _ = input_frames(recording, cfg, roi_from_arg(None, cfg.and_block))
    net, _ = network_from_graph(export_graph(model_dir))
    g = graph.run(frames, net)
    ref = reference.run(frames, w, cfg)
    sr = graph.snn_run(g, net)
    p = compare_pair(ref, sr, cfg.dt, refractory_steps=cfg.refractory_steps, names=("conductance", "nir"))
    na, nb, m1 = p["totals"]["a_spikes"], p["totals"]["b_spikes"], p["within"]["pm1"]["matched"]
    ok = bool(meets_within1(m1, na, nb))
    return {"recording": str(recording), "frames": int(len(frames)), "conductance_spikes": na,
            "nir_spikes": nb, "same_step": p["totals"]["matches"],
            "within_1_step": m1, "within_2_steps": p["within"]["pm2"]["matched"],
            "identical": p["identical_spikes"], "van_rossum_total": p["van_rossum"]["total"],
            "meets_target": ok, "target": TARGETS["within1"],
            "judged": (f"conductance model {na} spikes, NIR graph {nb}, {m1} paired within ±1 step: "
                       f"{'meets' if ok else 'fails'} the target ({TARGETS['within1']})")}


def write_nir(graph, path) -> None:
    """Write ``graph`` to ``path`` whole or not at all."""
    from neuromap.nir import require_nir

    nir = require_nir()

    from neuromap.atomic import atomic_path

    with atomic_path(path) as tmp:
        nir.write(str(tmp), graph)
