"""Lava at its own speed limit: neuromap's Lava pipeline side by side with the bare Lava floor.

Timed in one run, interleaved round-robin, medians of ``NEUROMAP_BENCH_ROUNDS`` (default 3), on
the workload of :mod:`lava_workload` (shared with ``test_bench_lava.py``):

- **floor**: the bare Lava network of the SNN's shape, ``RingBuffer(3600) -> Dense(6x3600) ->
  LIF(6)``, 1000 steps, run in this process exactly as a Lava user writes it (build, run, stop);
  fed the I10 frames of the same workload;
- **pipeline**: :func:`neuromap.snn.lava_float.run_pipeline` (logic Andpool, float): the same
  1000 600x600 frames streamed packed into one Lava network (source, AndPool latched, and the SNN
  as one ``DenseCondLIF`` process, synapses and neurons, without a delay of its own; the AndPool
  and the neuron record I10, spikes, v and g themselves), supervised in a child process group
  (:mod:`neuromap.lava_net.runner`);
- **ablations** (bare, in this process) that add one part of the pipeline at a time to the floor:
  ``+CondLIF`` (the paper's neuron instead of Lava's LIF), ``+packed source+AndPool`` (600x600
  frames from a generator, packed, pooled in Lava), then recording i10, spikes, v and g with
  ``+4 SpikeSinks`` (one process per port, the pipeline's first design), ``+1 TraceSink`` (one
  process for all four, its second) or ``+self-recording`` (in the AndPool and the neuron, with
  Lava's ``Dense`` and ``CondLIF`` two processes), ``+fused SNN`` (the same with ``Dense`` and
  ``CondLIF`` in one ``DenseCondLIF`` process) and ``+latched AndPool`` (the AndPool sending each
  image a step later and the SNN without Dense's delay: the same timing end to end, but the SNN no
  longer waits each step for the pooling; what the pipeline builds now);
- **parts**: build, compile, init (the runtime forks its workers), first step, the other steps
  (``marginal`` steps/s), stop; and the import of Lava in a fresh interpreter (once per command).

``t`` is everything (start-up, the steps, stop), for the floor as for the pipeline, whose call
returns once its workers are gone. ``test_training_20_loops`` times 20 passes of training in Lava
(Algorithm 1, Andpool in Lava, one network per pass) over a 12 s synthetic recording (300 frames),
the way ``neuromap train --backend lava`` runs them. Run::

    .venv/bin/python -m pytest benchmarks/test_bench_lava_floor.py -s --benchmark-disable

(or with ``--benchmark-only``, as ``make bench`` runs it: each test is one pytest-benchmark round
that times its variants itself, side by side, and prints the table.) The measured numbers and where the time goes are in benchmarks/README.md.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np
from lava_workload import frames as frames_of, workload
from neuromap.config import load_model

ROUNDS = int(os.environ.get("NEUROMAP_BENCH_ROUNDS", "3"))
T = 1000
REAL_TIME = 25.0  # steps/s: one 40 ms frame per step

CFG, BASE, W, I10 = workload()


def _frames(n):
    return frames_of(BASE, n)


def bare(variant: str, steps: int) -> tuple[dict, float]:
    """Build and run a bare Lava network in this process; returns (parts in s, total s).
    Start-up = build (the Process objects) + compile + init (the runtime forks the workers) +
    the first step; then the other ``steps - 1`` steps and ``stop`` (total = all of it, as in the
    pipeline, whose time ends when its workers are gone)."""
    from neuromap.lava_net.runner import import_lava

    import_lava()
    from lava.magma.core.run_conditions import RunSteps
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.dense.process import Dense
    from lava.proc.io.source import RingBuffer
    from lava.proc.lif.process import LIF

    from neuromap.lava_net.procs.procs import AndPool, CondLIF, DenseCondLIF, PackedFrameSource, SpikeSink, TraceSink
    from neuromap.snn.lava_float import neuron_kwargs

    import shutil
    import tempfile

    t0 = time.perf_counter()
    tmp = tempfile.mkdtemp(prefix="nm-bench-")
    if variant in ("floor", "+CondLIF"):
        data = I10[np.arange(T) % len(I10)].T.astype(float)  # (3600, T)
        src = RingBuffer(data=data)
        port = src.s_out
        pool = None
    else:
        src = PackedFrameSource(shape=(600, 600), frames=_frames(T), num_frames=T)
        pool = AndPool(in_shape=(600, 600), block=10, packed=True, flat=True, latch=variant == "+latched AndPool")
        src.s_out.connect(pool.s_in)
        port = pool.s_out
    if variant in ("+fused SNN", "+latched AndPool"):
        neu = DenseCondLIF(weights=W, delay=variant == "+fused SNN", **neuron_kwargs(CFG))
        port.connect(neu.s_in)
    else:
        conn = Dense(weights=W)
        port.connect(conn.s_in)
        if variant == "floor":
            neu = LIF(shape=(6,), du=0.1, dv=0.01, vth=10.0)
        else:
            neu = CondLIF(shape=(6,), **neuron_kwargs(CFG))
        conn.a_out.connect(neu.a_in)
    items = (("i10", port, (3600,), "int8"), ("s", neu.s_out, (6,), "int8"),
             ("v", neu.v_out, (6,), "float64"), ("g", neu.g_out, (6,), "float64")) if pool is not None else ()
    if variant == "+4 SpikeSinks":
        for key, p, shape, dt in items:
            sink = SpikeSink(shape=shape, buffer=T, path=f"{tmp}/{key}.npy", dtype=dt)
            p.connect(sink.a_in)
    elif variant == "+1 TraceSink":
        sink = TraceSink(shapes=[s for _, _, s, _ in items], buffer=T, paths=[f"{tmp}/{k}.npy" for k, *_ in items],
                         dtypes=[d for *_, d in items])
        for (_, p, _, _), inp in zip(items, (sink.a0, sink.a1, sink.a2, sink.a3)):
            p.connect(inp)
    elif variant in ("+self-recording", "+fused SNN", "+latched AndPool"):
        pool.record("s_out", f"{tmp}/i10.npy", "int8", T)
        for key, port_name, dt in (("s", "s_out", "int8"), ("v", "v_out", "float64"), ("g", "g_out", "float64")):
            neu.record(port_name, f"{tmp}/{key}.npy", dt, T)
    cfg = Loihi2SimCfg(select_tag="floating_pt")
    t1 = time.perf_counter()
    exe = neu.compile(cfg)
    t2 = time.perf_counter()
    neu.create_runtime(executable=exe)
    t3 = time.perf_counter()
    neu.run(condition=RunSteps(num_steps=1))
    t4 = time.perf_counter()
    neu.run(condition=RunSteps(num_steps=steps - 1))
    t5 = time.perf_counter()
    neu.stop()
    t6 = time.perf_counter()
    shutil.rmtree(tmp, ignore_errors=True)
    parts = {"build": t1 - t0, "compile": t2 - t1, "init": t3 - t2, "step1": t4 - t3, "startup": t4 - t0,
             "steps": t5 - t4, "stop": t6 - t5}
    return parts, t6 - t0


def pipeline(steps: int) -> float:
    from neuromap.snn.lava_float import run_pipeline

    t0 = time.perf_counter()
    run_pipeline(_frames(steps), W, CFG, andpool="logic", num_frames=steps, shape=(600, 600))
    return time.perf_counter() - t0


VARIANTS = ("floor", "+CondLIF", "+packed source+AndPool", "+4 SpikeSinks", "+1 TraceSink", "+self-recording",
            "+fused SNN", "+latched AndPool")


def lava_import_s() -> float:
    """Seconds to import Lava and neuromap's Lava modules (what a command pays once, before its first
    network) in a fresh interpreter."""
    import subprocess
    import sys

    code = ("import time; t = time.perf_counter(); from neuromap.lava_net.runner import import_lava; "
            "import_lava(); import neuromap.snn.lava_pipeline; print(time.perf_counter() - t)")
    return float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)


def test_floor_and_pipeline_side_by_side(benchmark, capsys):
    benchmark.group = "lava-floor"
    benchmark.pedantic(side_by_side, args=(capsys,), rounds=1, iterations=1)


def side_by_side(capsys):
    tot = {k: [] for k in VARIANTS + ("pipeline",)}
    parts = {k: [] for k in VARIANTS + ("pipeline",)}
    imports = []
    load = [os.getloadavg()]
    for _ in range(ROUNDS):  # interleaved: load drift hits every variant alike
        imports.append(lava_import_s())
        for k in VARIANTS:
            p, t = bare(k, T)
            parts[k].append(p)
            tot[k].append(t)
        t1, tT = pipeline(1), pipeline(T)
        parts["pipeline"].append({"startup": t1, "steps": tT - t1})
        tot["pipeline"].append(tT)
        load.append(os.getloadavg())
    med = {k: float(np.median(v)) for k, v in tot.items()}
    st = {k: {p: float(np.median([d[p] for d in v])) for p in v[0]} for k, v in parts.items()}
    rows = [{"variant": k, "t_s": med[k], "steps_per_s": T / med[k], "x_real_time": T / med[k] / REAL_TIME,
             "t_over_t_floor": med[k] / med["floor"], "marginal_steps_per_s": (T - 1) / st[k]["steps"],
             **{f"{p}_s": x for p, x in st[k].items()}} for k in med]
    nan = float("nan")
    with capsys.disabled():
        print(f"\n[lava-floor] {T} steps, medians of {ROUNDS} rounds; t = start-up + steps + stop; "
              f"marginal = the {T - 1} steps after the first; load average (1 min) "
              f"{' -> '.join(f'{x[0]:.2f}' for x in load)}")
        print(f"{'variant':24s} {'t(s)':>6s} {'steps/s':>8s} {'x real':>7s} {'t/t_floor':>9s} {'marginal':>8s} "
              f"{'startup':>8s} {'build':>6s} {'compile':>7s} {'init':>6s} {'step1':>6s} {'stop':>6s}")
        for r in rows:
            ps = " ".join(f"{r.get(p + '_s', nan):{w}.3f}" for p, w in
                          (("build", 6), ("compile", 7), ("init", 6), ("step1", 6), ("stop", 6)))
            print(f"{r['variant']:24s} {r['t_s']:6.2f} {r['steps_per_s']:8.1f} {r['x_real_time']:7.1f} "
                  f"{r['t_over_t_floor']:9.2f} {r['marginal_steps_per_s']:8.1f} {r['startup_s']:8.3f} {ps}")
        print(f"[lava-floor] import of Lava + neuromap's Lava modules (fresh interpreter, once per command): "
              f"{float(np.median(imports)):.2f} s (median of {ROUNDS})")
        print("[lava-floor] json " + json.dumps({"rows": rows, "import_s": imports, "load": load}))
    assert all(r["steps_per_s"] > 0 for r in rows)


def test_training_20_loops(benchmark, capsys):
    benchmark.group = "lava-floor"
    benchmark.pedantic(training_20_loops, args=(capsys,), rounds=1, iterations=1)


def training_20_loops(capsys):
    """20 training passes in Lava over the 12 s recording, side by side: one network per pass
    (``train_pass``, as ``lava-fixed`` trains) and all passes in one network with the host checking
    after each pass (``train_passes``, what ``train --backend lava`` runs); same weights (checked)."""
    from neuromap.events.synth import synthesize
    from neuromap.preprocess import preprocess
    from neuromap.snn.lava_pipeline import LavaPipeline
    from neuromap.task.labels import get_labels

    rec, truth = synthesize("train", loops=1, seed=11, noise_hz=0.5)
    cfg = load_model()
    pre = preprocess(rec, cfg, "auto")
    cfg = cfg.replace(roi=pre.roi)
    labels = get_labels(pre, cfg).labels
    T_ = pre.n_frames
    load = [os.getloadavg()[0]]

    be = LavaPipeline("lava", rec, pre.roi, cfg, pre.flat, andpool="logic")
    w1 = np.zeros((cfg.n_neurons, cfg.n_inputs))
    state = None
    t0 = time.perf_counter()
    for loop in range(20):
        _, state = be.train_pass(pre.flat, labels, w1, cfg, state=state, step0=loop * T_)
    t_per_pass = time.perf_counter() - t0
    load.append(os.getloadavg()[0])

    be2 = LavaPipeline("lava", rec, pre.roi, cfg, pre.flat, andpool="logic")
    w2 = np.zeros((cfg.n_neurons, cfg.n_inputs))
    n = []
    t0 = time.perf_counter()
    be2.train_passes(pre.flat, labels, w2, cfg, max_loops=20, after_pass=lambda run: n.append(1) or True)
    t_one = time.perf_counter() - t0
    load.append(os.getloadavg()[0])
    with capsys.disabled():
        for what, t, runs in (("one network per pass", t_per_pass, be.info["runs"]),
                              ("one network, host checks between passes", t_one, be2.info["runs"])):
            print(f"\n[lava-train] 20 passes of {T_} frames ({T_ * cfg.dt:.0f} s recording) in Lava, {what} "
                  f"({runs} networks): {t:.1f} s ({t / 20:.2f} s per pass, {20 * T_ / t:.0f} steps/s)")
        print(f"[lava-train] load average (1 min) {' -> '.join(f'{x:.2f}' for x in load)}")
    assert be.info["runs"] == 20 and be2.info["runs"] == 1 and len(n) == 20
    assert w1.max() > 0 and np.array_equal(w1, w2)
