r"""A generic :class:`~neuromap.snn.graph.Network` written as Brian2 equations (the independent check).

Each population is a ``NeuronGroup`` with NIR's own differential equations, integrated by Brian2
with ``method='euler'`` at ``dt`` (dimensionless v and I; times in seconds)::

    CubaLIF/CubaLI: dv/dt = ((v_leak - v) + r*I) / tau_mem   dI/dt = -I / tau_syn
                    on_pre: I_post += w * w_in_post / tau_syn_post     (a unit impulse of weight w)
    LIF/LI:         dv/dt = ((v_leak - v) + r*b) / tau_mem      on_pre: v_post += w * r_post / tau_mem_post
    IF:             dv/dt = r*b                                 on_pre: v_post += w * r_post
    threshold: v > v_threshold   reset: v = v_reset   refractory: (refractory_steps + 1) * dt
    reset_current (Cuba*):  reset: v = v_reset; I = 0
                    on_pre: I_post += ... * int(timestep(t - lastspike_post, dt) > refractory_steps)

Order of operations. Everything runs in Brian2's ``groups`` slot, population by population in
feed-forward order: for population j, the synapses into it (order 10j when they feed I; the input
generator fires in ``start``), its state update (10j+2), the synapses that feed v directly (LIF,
IF: 10j+3, after the leak of the step, as the reference adds the impulse), threshold (10j+4) and
reset (10j+5); monitors read I at 10j+1 and v at 10j+6. So a feed-forward synapse
sees the spikes its source emitted in this very step (the reference's zero-delay projections) and a
recurrent one, pushed before its source's threshold ran, the spikes of the previous step. As in
:mod:`neuromap.snn.brian2_backend`, Brian2's Euler step updates v from I *after* this step's
impulses and *before* its decay, and I decays at the end of the step: exactly the reference's
:math:`I[k]`; I is therefore read before the state update and v after the reset.
"""
from __future__ import annotations

import numpy as np

from neuromap.snn.graph import GraphRun, Network, as_input

EQ_CUBA = """
dv/dt = ((v_leak - v) + r * I) / tau_mem : 1 {unless}
dI/dt = -I / tau_syn : 1
tau_mem : second (constant)
tau_syn : second (constant)
tau_syn_s : 1 (constant)
r : 1 (constant)
v_leak : 1 (constant)
w_in : 1 (constant)
v_threshold : 1 (constant)
v_reset : 1 (constant)
"""
EQ_LIF = """
dv/dt = ((v_leak - v) + r * b) / tau_mem : 1 {unless}
tau_mem : second (constant)
tau_mem_s : 1 (constant)
r : 1 (constant)
b : 1 (constant)
v_leak : 1 (constant)
v_threshold : 1 (constant)
v_reset : 1 (constant)
"""
EQ_IF = """
dv/dt = r * b / second : 1 {unless}
r : 1 (constant)
b : 1 (constant)
v_threshold : 1 (constant)
v_reset : 1 (constant)
"""


def run(frames, net: Network) -> GraphRun:
    """``net`` in Brian2 (numpy code generation) over ``frames`` (T, N)."""
    import brian2 as b2

    s_in = as_input(frames, net)
    net.validate()
    T = len(s_in)
    res = GraphRun({}, {}, {})
    if T == 0:
        for p in net.populations:
            for d in (res.spikes, res.v, res.i):
                d[p.name] = np.zeros((0, p.n), bool if d is res.spikes else float)
        return res
    prefs = b2.prefs
    old = (prefs.codegen.target, prefs.legacy.refractory_timing)
    prefs.codegen.target = "numpy"
    prefs.legacy.refractory_timing = False
    try:
        return _simulate(b2, s_in, net, res)
    finally:
        prefs.codegen.target, prefs.legacy.refractory_timing = old


def _simulate(b2, s_in, net, res):
    from brian2 import Network as BNet, NeuronGroup, SpikeGeneratorGroup, SpikeMonitor, StateMonitor, Synapses, second

    T = len(s_in)
    # not named dt: Brian2 resolves the code strings' names in this frame too, and a local dt
    # beside the groups' own dt (timestep(t - lastspike_post, dt) below) made it warn at every run
    step = net.dt * second
    objs, groups, mons = [], {}, {}
    k_idx, i_idx = np.nonzero(s_in)
    gen = SpikeGeneratorGroup(net.n_inputs, i_idx.astype(np.int64), k_idx * step, dt=step, when="start",
                              sorted=True, name="frames")
    objs.append(gen)
    for j, p in enumerate(net.populations):
        unless = "(unless refractory)" if p.spiking and p.refractory_steps > 0 else ""
        eq = (EQ_CUBA if p.cuba else EQ_LIF if p.kind in ("LIF", "LI") else EQ_IF).format(unless=unless)
        kw = {}
        reset_i = p.cuba and p.spiking and p.reset_current
        if p.spiking:
            kw = {"threshold": "v > v_threshold", "reset": "v = v_reset\nI = 0" if reset_i else "v = v_reset"}
            if p.refractory_steps > 0:
                kw["refractory"] = (p.refractory_steps + 1) * step
        g = NeuronGroup(p.n, eq, method="euler", dt=step, name=f"pop{j}", **kw)
        g.r = p.r
        if p.spiking:
            g.v_threshold = p.v_threshold
            g.v_reset = p.v_reset
        if p.cuba:
            g.tau_mem = p.tau_mem * second
            g.tau_syn = p.tau_syn * second
            g.tau_syn_s = p.tau_syn
            g.w_in = p.w_in
            g.v_leak = p.v_leak
        elif p.kind in ("LIF", "LI"):
            g.tau_mem = p.tau_mem * second
            g.tau_mem_s = p.tau_mem
            g.v_leak = p.v_leak
            g.b = p.bias
        else:
            g.b = p.bias
        g.v = p.v_init()
        g.state_updater.when, g.state_updater.order = "groups", 10 * j + 2
        if p.spiking:
            g.thresholder["spike"].when, g.thresholder["spike"].order = "groups", 10 * j + 4
            g.resetter["spike"].when, g.resetter["spike"].order = "groups", 10 * j + 5
        groups[p.name] = g
        objs.append(g)
        mons[p.name] = (StateMonitor(g, "v", record=True, when="groups", order=10 * j + 6, dt=step, name=f"vmon{j}"),
                        StateMonitor(g, "I", record=True, when="groups", order=10 * j + 1, dt=step, name=f"imon{j}")
                        if p.cuba else None,
                        SpikeMonitor(g, name=f"smon{j}") if p.spiking else None)
        objs.extend(m for m in mons[p.name] if m is not None)
    for q, pr in enumerate(net.projections):
        p = net.pop(pr.dst)
        src = gen if pr.src == "input" else groups[pr.src]
        on_pre = ("I_post += w * w_in_post / tau_syn_s_post" if p.cuba else
                  "v_post += w * r_post / tau_mem_s_post" if p.kind in ("LIF", "LI") else "v_post += w * r_post")
        if not p.cuba and p.spiking and p.refractory_steps > 0:
            on_pre += " * int(not_refractory_post)"   # v is clamped while refractory
        if p.cuba and p.spiking and p.reset_current and p.refractory_steps > 0:
            # I held at 0 while refractory: written out, not_refractory is updated after this slot
            on_pre += f" * int(timestep(t - lastspike_post, dt) > {int(p.refractory_steps)})"
        syn = Synapses(src, groups[pr.dst], model="w : 1 (constant)", on_pre=on_pre, dt=step, name=f"syn{q}")
        jj, ii = np.nonzero(pr.weight)
        syn.connect(i=ii.astype(np.int64), j=jj.astype(np.int64))
        syn.w = pr.weight[jj, ii]
        syn.pre.when, syn.pre.order = "groups", 10 * net.index(pr.dst) + (0 if p.cuba else 3)
        objs.append(syn)
    bnet = BNet(*objs)
    bnet.run(T * step)
    for p in net.populations:
        vm, im, sm = mons[p.name]
        res.v[p.name] = np.asarray(vm.v).T.copy()
        res.i[p.name] = np.asarray(im.I).T.copy() if im is not None else np.zeros((T, p.n))
        sp = np.zeros((T, p.n), bool)
        if sm is not None:
            ks = np.rint(np.asarray(sm.t_) / net.dt).astype(np.int64)
            sp[ks, np.asarray(sm.i_, dtype=np.int64)] = True
        res.spikes[p.name] = sp
        if p.cuba and p.spiking and p.reset_current:
            res.i[p.name][sp] = 0.0      # I is read before the step's reset; the reference's after it
        if res.v[p.name].shape != (T, p.n):
            raise RuntimeError(f"Brian2 recorded {res.v[p.name].shape[0]} steps of {T}")
    return res
