"""Model directories made from a NIR graph (``neuromap import``), and reading them back.

An imported model directory holds ``network.nir`` (the graph, as imported: the definition),
``model.toml`` (how neuromap feeds it: ``dt``, ``roi``, ``and_block``, ``n_neurons`` = the output
population, the student's parameters; the paper's neuron constants in it are not used) and
``import.json`` (what the import found: Andpool, populations, projections, the Loihi mapping,
metadata). ``imitate``, ``validate`` and ``energy`` recognise it by ``network.nir``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from neuromap.errors import UserError

NETWORK_FILE = "network.nir"


def is_network_model(model_dir) -> bool:
    return (Path(model_dir) / NETWORK_FILE).is_file()


def _exported_model(graph) -> dict:
    """The model parameters in the metadata ``neuromap_model`` of a graph neuromap exported (a JSON
    object), {} for a foreign graph. Refused when it is anything else: nir gives back whatever the
    writer stored, and a number or a list there would be ignored or fail as a traceback."""
    from neuromap.nir.nodes import meta

    v = meta(graph).get("neuromap_model")
    if v is None:
        return {}
    if not isinstance(v, str):
        raise UserError(f"graph metadata 'neuromap_model' must be a JSON object (a string), got {type(v).__name__}")
    try:
        src = json.loads(v)
    except ValueError:
        raise UserError("graph metadata 'neuromap_model' is not JSON") from None
    if not isinstance(src, dict):
        raise UserError(f"graph metadata 'neuromap_model' must be a JSON object, got JSON {type(src).__name__}")
    return src


def _config(info: dict, net, *, and_block: int | None, roi, exported: dict | None = None) -> "object":
    from neuromap.config import N_LEGS, load_model, model_from_dict

    base = load_model("hexapod_gait").to_dict()
    src = exported or {}   # a graph neuromap exported: its framing and student
    for k in ("roi", "roi_size", "cpg_cycle", "hip_amplitude", "lift_amplitude", "name"):
        if k in src:
            base[k] = src[k]
    shp = info["network_input_shape"]
    if len(shp) == 3 and shp[0] == 1:
        h, w = shp[1], shp[2]
    elif len(shp) == 2:
        h, w = shp
    elif len(shp) == 1 and math.isqrt(shp[0]) ** 2 == shp[0]:
        h = w = math.isqrt(shp[0])
    else:
        raise UserError(f"graph: input shape {info['input_shape']} is not one binary image (1, H, W)")
    if h != w:  # ModelConfig frames a square ROI (n_inputs = (roi width / and_block)^2): H x W could not run
        after = f", {h}x{w} after its Andpool" if info["andpool_block"] else ""
        raise UserError(f"graph: input {tuple(info['input_shape'])}{after} is not square; neuromap runs a network "
                        "on a square region of interest (--roi X,Y,S,S or auto), so only square inputs "
                        "(1, N, N) are supported")
    b = info["andpool_block"] or and_block or base["and_block"]
    if info["andpool_block"] and and_block and and_block != info["andpool_block"]:
        raise UserError(f"--and-block {and_block}: the graph has its own Andpool of block {info['andpool_block']}")
    base["and_block"] = b
    # the graph's own Andpool fires at >= k of b^2 pixels: and_fraction k / b^2 gives k back
    # (neuromap.pooling.and_threshold); a graph without one is fed the default model's Andpool
    if info["andpool_block"] and info.get("andpool_threshold"):
        base["and_fraction"] = info["andpool_threshold"] / (b * b)
    base["body_and_block"], base["body_or_block"] = (1, b) if b != 10 else (2, 5)
    if roi is not None:
        base["roi"] = list(roi) if roi != "auto" else "auto"
    if base["roi"] == "auto":
        base["roi_size"] = h * b
        # an auto ROI may take its Andpool block from the robot's extent (auto_pool), keeping the
        # image input_side square: that side must be the graph's (the default 60 gave other sides
        # an input count the graph does not take), and a block that is part of the graph (its own
        # Andpool) or was given with --and-block is not to be replaced at run time
        base["input_side"] = h
        if info["andpool_block"] or and_block:
            base["auto_pool"] = False
    elif isinstance(base["roi"], (list, tuple)) and (base["roi"][3] // b, base["roi"][2] // b) != (h, w):
        raise UserError(f"roi {base['roi']} with and_block {b} gives {base['roi'][3] // b}x{base['roi'][2] // b} "
                        f"inputs; the graph takes {h}x{w}")
    out = net.pop(net.output)
    n = out.n
    if n != N_LEGS:     # (model_from_dict would refuse it too, without naming the node)
        raise UserError(f"graph: output {net.output!r} has {n} neuron{'s' * (n != 1)}; neuromap's networks drive "
                        f"the hexapod's {N_LEGS} legs, one output neuron each (the student, the leg labels and the "
                        f"gait scores read them so)")
    # refractory: the output population's own (whole steps of dt, as the model loader wants; the
    # graph's nodes hold the periods the backends run)
    base.update(name=f"nir:{base.get('name', 'network')}"[:60], dt=net.dt, n_neurons=n,
                prior_means=[0.0] * n, prior_widths=[0.35] * n, priors="fixed",
                refractory=int(out.refractory_steps) * float(net.dt))
    if not base["dt"] < base["tau"] or not base["dt"] < base["tau_ge"]:
        base["tau"] = base["tau_ge"] = max(base["tau"], 10 * base["dt"])  # unused by a graph; keeps the file valid
    return model_from_dict(base, "imported model")


def import_to_dir(path, out_dir, *, dt: float | None = None, and_block: int | None = None, roi=None) -> dict:
    """``neuromap import``: read, check and convert the NIR graph at ``path``; write ``out_dir``."""
    from neuromap.nir import require_nir

    nir = require_nir()

    from neuromap.loihi.graph_mapping import describe
    from neuromap.nir.import_ import network_from_graph, read_graph
    from neuromap.atomic import OutputDir

    graph = read_graph(path)
    net, info = network_from_graph(graph, dt=dt)
    cfg = _config(info, net, and_block=and_block, roi=roi, exported=_exported_model(graph))
    info["loihi_mapping"] = describe(net)
    info["source"] = str(path)
    info["and_block"] = cfg.and_block
    info["roi"] = cfg.roi if cfg.roi == "auto" else list(cfg.roi)
    with OutputDir(out_dir) as out:
        nir.write(str(out.path(NETWORK_FILE)), read_graph(path))
        out.write_text("model.toml", cfg.to_toml())
        out.write_json("import.json", info)
    return info


def load_network_model(model_dir):
    """(cfg, Network) of an imported model directory."""
    from neuromap.config import load_model
    from neuromap.nir.import_ import network_from_graph, read_graph

    d = Path(model_dir)
    if not (d / "model.toml").is_file():
        raise UserError(f"{d}: model directory lacks model.toml")
    cfg = load_model(d / "model.toml")
    net, _ = network_from_graph(read_graph(d / NETWORK_FILE), dt=cfg.dt, dt_source=f"{d / 'model.toml'}: dt")
    if net.n_inputs != cfg.n_inputs:
        raise UserError(f"{d}: network.nir takes {net.n_inputs} inputs, model.toml gives {cfg.n_inputs}")
    return cfg, net


def check_network_andpool(andpool: str | None) -> str:
    """An imported network's Andpool (recognised or in front of its input) runs on the host."""
    if andpool not in (None, "host"):
        raise UserError(f"--andpool {andpool}: a network imported from NIR runs its Andpool on the host "
                        "(neuromap.pooling); use --andpool host or leave it out")
    return "host"
