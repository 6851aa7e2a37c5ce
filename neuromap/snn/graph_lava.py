r"""A generic :class:`~neuromap.snn.graph.Network` on Lava's CPU simulator, float or Loihi fixed point.

One Lava process per population, Lava's own ``Dense`` (or ``Sparse``, for large sparse maps such as
a composed SumPool2d/Conv2d) per projection::

    FrameSource --Dense/Sparse--> RefractoryLIF (pop 1) --Dense--> RefractoryLIF (pop 2) ... (each records itself)
                                        ^--Dense (recurrent, same population)--'

``RefractoryLIF`` is Lava's LIF (``u <- u(1 - du) + a``, ``v <- v(1 - dv) + u + bias``, spike iff
``v > vth``, ``v <- 0``) plus Loihi's refractory delay (:mod:`neuromap.lava_net.procs.procs`). The
float network (``floating_pt``) runs the normalised form of :func:`neuromap.snn.graph.lava_form`;
the fixed network (``fixed_pt``, Lava's bit-accurate models) the integers of
:func:`neuromap.loihi.graph_mapping.map_network`.

Timing: every Lava synapse delivers on step t+1 what it received on step t, so a population at
feed-forward depth d (:meth:`~neuromap.snn.graph.Network.depth`) sees frame k at Lava step k+d; it
idles (``start`` = d) until then and is read from there, which gives the reference's zero-delay
feed-forward steps exactly; a same-depth recurrent edge then has the reference's one-step delay.
"""
from __future__ import annotations

import numpy as np

from neuromap.lava_net.runner import deadline_for, run_supervised
from neuromap.snn.graph import GraphRun, Network, as_input, is_sparse, lava_form



def _spec(net: Network, fixed: bool) -> dict:
    """Plain data for the child: per population its Lava parameters, per projection its weights."""
    depth = net.depth()
    pops, projs = [], []
    if fixed:
        from neuromap.loihi.graph_mapping import check_loihi_weights, map_network, proj_key

        maps = map_network(net)
        check_loihi_weights(maps)
    for p in net.populations:
        f = lava_form(p, net.dt)
        d = {"name": p.name, "n": p.n, "depth": depth[p.name], "refractory": p.refractory_steps,
             "reset_current": bool(p.cuba and p.reset_current), "spiking": p.spiking}
        if fixed:
            m = maps[p.name]
            d.update(du=m.du, dv=m.dv, vth=m.vth, bias_mant=m.bias_mant, bias_exp=m.bias_exp, v0=m.v0,
                     scale=m.scale)
        else:
            d.update(du=f.du, dv=f.dv, vth=1.0 if p.spiking else 1e300, bias_mant=f.bias, bias_exp=0, v0=f.v0)
        d["offset"], d["theta"], d["i_scale"] = f.offset, f.theta, f.i_scale
        pops.append(d)
        for pr in net.into(p.name):
            if fixed:
                w, e = maps[p.name].weights[proj_key(pr)]
            else:
                w, e = pr.weight * f.row_scale[:, None], 0
            projs.append({"src": pr.src, "dst": pr.dst, "w": w, "weight_exp": e})
    return {"pops": pops, "projs": projs, "n_inputs": net.n_inputs, "fixed": fixed,
            "mapping": {k: v.to_dict() for k, v in maps.items()} if fixed else None}


def _graph_child(ctx, frames, spec):
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config
    from lava.proc.dense.process import Dense

    from neuromap.lava_net.procs.procs import FrameSource, RefractoryLIF
    from neuromap.snn.lava_float import Recorder

    T = len(frames)
    fixed = spec["fixed"]
    lead = max(p["depth"] for p in spec["pops"])
    steps = T + lead
    src = FrameSource(shape=(spec["n_inputs"],), frames=frames, num_frames=T, name="frames")
    procs = {}
    for p in spec["pops"]:
        n = p["n"]
        procs[p["name"]] = RefractoryLIF(shape=(n,), u=0, v=p["v0"], du=p["du"], dv=p["dv"], vth=p["vth"],
                                         bias_mant=p["bias_mant"], bias_exp=p["bias_exp"],
                                         refractory_period=p["refractory"], reset_current=p["reset_current"],
                                         start=p["depth"],
                                         name=f"pop_{p['name']}")
    for i, pr in enumerate(spec["projs"]):
        w = pr["w"]
        kw = {"weight_exp": pr["weight_exp"], "num_weight_bits": 8} if fixed else {}
        if is_sparse(w):
            import scipy.sparse as sp
            from lava.proc.sparse.process import Sparse

            conn = Sparse(weights=sp.csr_matrix(w), name=f"syn{i}", **kw)
        else:
            conn = Dense(weights=w, name=f"syn{i}", **kw)
        (src.s_out if pr["src"] == "input" else procs[pr["src"]].s_out).connect(conn.s_in)
        conn.a_out.connect(procs[pr["dst"]].a_in)
    rec = Recorder(ctx, steps)
    vdt = "int64" if fixed else "float64"
    for p in spec["pops"]:
        pr = procs[p["name"]]
        rec.own(pr, "s_out", f"s_{p['name']}")
        rec.own(pr, "v_out", f"v_{p['name']}", vdt)
        rec.own(pr, "u_out", f"u_{p['name']}", vdt)
    tag = "fixed_pt" if fixed else "floating_pt"
    src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(tag, src))
    out = {}
    for p in spec["pops"]:
        d = p["depth"]
        out[p["name"]] = {k: rec.read(f"{k}_{p['name']}", d, T) for k in ("s", "v", "u")}
    ctx.deliver(out)
    src.stop()


def _run(frames, net: Network, fixed: bool, deadline_s=None) -> GraphRun:
    s = as_input(frames, net)
    net.validate()
    spec = _spec(net, fixed)
    T = len(s)
    res = GraphRun({}, {}, {})
    if T == 0:
        for p in net.populations:
            res.spikes[p.name] = np.zeros((0, p.n), bool)
            res.v[p.name] = np.zeros((0, p.n))
            res.i[p.name] = np.zeros((0, p.n))
        return res
    out = run_supervised(_graph_child, s, spec, deadline_s=deadline_s or deadline_for(T + 10),
                         label="Lava network run (" + ("fixed point" if fixed else "float") + ")")
    for p in spec["pops"]:
        o = out[p["name"]]
        vl = np.asarray(o["v"], np.float64)
        ul = np.asarray(o["u"], np.float64)
        if fixed:
            vl = vl / (64.0 * p["scale"])
            ul = ul / (64.0 * p["scale"])
        res.spikes[p["name"]] = np.asarray(o["s"]).astype(bool) if p["spiking"] else np.zeros(vl.shape, bool)
        res.v[p["name"]] = p["offset"] + p["theta"] * vl
        res.i[p["name"]] = ul * p["i_scale"]
    res.mapping = spec["mapping"]
    return res


def run_float(frames, net: Network, *, deadline_s: float | None = None) -> GraphRun:
    """``net`` on Lava, ``floating_pt``."""
    return _run(frames, net, False, deadline_s)


def run_fixed(frames, net: Network, *, deadline_s: float | None = None) -> GraphRun:
    """``net`` on Lava's bit-accurate Loihi models (``fixed_pt``)."""
    return _run(frames, net, True, deadline_s)
