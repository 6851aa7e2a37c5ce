"""Lava at its own speed limit: neuromap's Lava pipeline side by side with the bare Lava floor.

Timed in one run, interleaved round-robin, medians of ``NEUROMAP_BENCH_ROUNDS`` (default 3):

- **floor**: the bare Lava network of the SNN's shape, ``RingBuffer(3600) -> Dense(6x3600) ->
  LIF(6)``, 1000 steps, run in this process exactly as a Lava user writes it; fed the I10 frames
  of the same workload;
- **pipeline**: :func:`neuromap.snn.lava_float.run_pipeline` (logic Andpool, float): the same
  1000 600x600 frames streamed packed into one Lava network (source, AndPool, Dense, CondLIF,
  4 recording sinks), supervised in a child process group (:mod:`neuromap.lava_net.runner`);
- **ablations** (bare, in this process) that add one part of the pipeline at a time to the floor:
  ``+CondLIF`` (the paper's neuron instead of Lava's LIF), ``+packed source+AndPool`` (600x600
  frames from a generator, packed, pooled in Lava), then recording i10, spikes, v and g with
  ``+4 SpikeSinks`` (one process per port, what the pipeline did first) or ``+1 TraceSink``
  (one process for all four, what the pipeline does now);
- **start-up**: each network's build + compile + start + 1 step.

``test_training_20_loops`` times 20 passes of training in Lava (Algorithm 1, Andpool in Lava,
one network per pass) over a 12 s synthetic recording (300 frames), the way ``neuromap train
--backend lava`` runs them. Run::

    .venv/bin/python -m pytest benchmarks/test_bench_lava_floor.py -s --benchmark-disable

The measured numbers and where the time goes are in benchmarks/README.md.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from neuromap.config import load_model
from neuromap.pooling import andpool

ROUNDS = int(os.environ.get("NEUROMAP_BENCH_ROUNDS", "3"))
T = 1000
REAL_TIME = 25.0  # steps/s: one 40 ms frame per step


def workload():
    cfg = load_model().replace(roi=(0, 0, 600, 600))
    rng = np.random.default_rng(2024)
    base = rng.random((50, 600, 600)) < 0.002
    for k in range(50):
        for _ in range(int(rng.integers(0, 3))):
            i, j = rng.integers(0, 60, 2)
            base[k, i * 10:(i + 1) * 10, j * 10:(j + 1) * 10] = True
    w = np.zeros((6, 3600))
    for n in range(6):
        w[n, rng.choice(3600, 10, replace=False)] = 8.0
    return cfg, base, w, andpool(base, 10).reshape(50, -1)


CFG, BASE, W, I10 = workload()


def _frames(n):
    return (BASE[k % len(BASE)] for k in range(n))


def bare(variant: str, steps: int) -> tuple[float, float]:
    """Build and run a bare Lava network in this process; returns (start-up s, total s).
    start-up = build + compile + start + the first step."""
    from neuromap.lava_net.runner import import_lava

    import_lava()
    from lava.magma.core.run_conditions import RunSteps
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.dense.process import Dense
    from lava.proc.io.source import RingBuffer
    from lava.proc.lif.process import LIF

    from neuromap.lava_net.procs.procs import AndPool, CondLIF, PackedFrameSource, SpikeSink, TraceSink
    from neuromap.snn.lava_float import neuron_kwargs

    import tempfile

    t0 = time.perf_counter()
    tmp = tempfile.mkdtemp(prefix="nm-bench-")
    if variant in ("floor", "+CondLIF"):
        data = I10[np.arange(T) % len(I10)].T.astype(float)  # (3600, T)
        src = RingBuffer(data=data)
        port = src.s_out
    else:
        src = PackedFrameSource(shape=(600, 600), frames=_frames(T), num_frames=T)
        pool = AndPool(in_shape=(600, 600), block=10, packed=True, flat=True)
        src.s_out.connect(pool.s_in)
        port = pool.s_out
    conn = Dense(weights=W)
    port.connect(conn.s_in)
    if variant == "floor":
        neu = LIF(shape=(6,), du=0.1, dv=0.01, vth=10.0)
    else:
        neu = CondLIF(shape=(6,), **neuron_kwargs(CFG))
    conn.a_out.connect(neu.a_in)
    items = () if variant in ("floor", "+CondLIF", "+packed source+AndPool") else (
        ("i10", port, (3600,), "int8"), ("s", neu.s_out, (6,), "int8"),
        ("v", neu.v_out, (6,), "float64"), ("g", neu.g_out, (6,), "float64"))
    if variant == "+4 SpikeSinks":
        for key, p, shape, dt in items:
            sink = SpikeSink(shape=shape, buffer=T, path=f"{tmp}/{key}.npy", dtype=dt)
            p.connect(sink.a_in)
    elif variant == "+1 TraceSink":
        sink = TraceSink(shapes=[s for _, _, s, _ in items], buffer=T, paths=[f"{tmp}/{k}.npy" for k, *_ in items],
                         dtypes=[d for *_, d in items])
        for (_, p, _, _), inp in zip(items, (sink.a0, sink.a1, sink.a2, sink.a3)):
            p.connect(inp)
    cfg = Loihi2SimCfg(select_tag="floating_pt")
    neu.run(condition=RunSteps(num_steps=1), run_cfg=cfg)
    t1 = time.perf_counter()
    neu.run(condition=RunSteps(num_steps=steps - 1), run_cfg=cfg)
    t2 = time.perf_counter()
    neu.stop()
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    return t1 - t0, t2 - t0


def pipeline(steps: int) -> float:
    from neuromap.snn.lava_float import run_pipeline

    t0 = time.perf_counter()
    run_pipeline(_frames(steps), W, CFG, andpool="logic", num_frames=steps, shape=(600, 600))
    return time.perf_counter() - t0


VARIANTS = ("floor", "+CondLIF", "+packed source+AndPool", "+4 SpikeSinks", "+1 TraceSink")


def test_floor_and_pipeline_side_by_side(capsys):
    tot = {k: [] for k in VARIANTS + ("pipeline",)}
    start = {k: [] for k in VARIANTS + ("pipeline",)}
    for _ in range(ROUNDS):  # interleaved: load drift hits every variant alike
        for k in VARIANTS:
            s, t = bare(k, T)
            start[k].append(s)
            tot[k].append(t)
        start["pipeline"].append(pipeline(1))
        tot["pipeline"].append(pipeline(T))
    med = {k: float(np.median(v)) for k, v in tot.items()}
    st = {k: float(np.median(v)) for k, v in start.items()}
    floor = T / med["floor"]
    rows = [{"variant": k, "t_s": med[k], "startup_s": st[k], "steps_per_s": T / med[k],
             "x_real_time": T / med[k] / REAL_TIME, "floor_over_this": med[k] / med["floor"]} for k in med]
    with capsys.disabled():
        print(f"\n[lava-floor] {T} steps, medians of {ROUNDS} rounds, start-up included in t (and alone in startup_s)")
        print(f"{'variant':26s} {'t(s)':>7s} {'startup':>8s} {'steps/s':>9s} {'x real':>7s} {'t / t_floor':>11s}")
        for r in rows:
            print(f"{r['variant']:26s} {r['t_s']:7.2f} {r['startup_s']:8.2f} {r['steps_per_s']:9.1f} "
                  f"{r['x_real_time']:7.1f} {r['floor_over_this']:11.2f}")
        print("[lava-floor] json " + json.dumps(rows))
    assert floor > 0 and all(r["steps_per_s"] > 0 for r in rows)


def test_training_20_loops(capsys, tmp_path):
    from neuromap.events.synth import synthesize
    from neuromap.preprocess import preprocess
    from neuromap.snn.lava_pipeline import LavaPipeline
    from neuromap.task.labels import get_labels

    rec, truth = synthesize("train", loops=1, seed=11, noise_hz=0.5)
    cfg = load_model()
    pre = preprocess(rec, cfg, "auto")
    cfg = cfg.replace(roi=pre.roi)
    labels = get_labels(pre, cfg).labels
    be = LavaPipeline("lava", rec, pre.roi, cfg, pre.flat, andpool="logic")
    w = np.zeros((cfg.n_neurons, cfg.n_inputs))
    state = None
    T_ = pre.n_frames
    t0 = time.perf_counter()
    for loop in range(20):
        _, state = be.train_pass(pre.flat, labels, w, cfg, state=state, step0=loop * T_)
    t = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\n[lava-train] 20 passes of {T_} frames ({T_ * cfg.dt:.0f} s recording) in Lava: {t:.1f} s "
              f"({t / 20:.2f} s per pass, {20 * T_ / t:.0f} steps/s)")
    assert be.info["runs"] == 20 and w.max() > 0
