"""Generation speed of the synthetic recordings, in robot-seconds per second.

* ``test_synth_train_one_loop``: the default training recording (``train``, 1 loop = 12 s of
  robot time, 0.1 Hz/px noise): every movement is rendered (nothing to reuse).
* ``test_synth_train_twelve_loops``: the 12-loop training recording of the issue (144 s of robot
  time). A looped gait repeats its stretches, so from the second loop on the renderer replays the
  recorded intensity changes into the pixel model instead of rendering them again.
* ``test_synth_recut``: re-cutting the one-loop recording into 2 loops of tripod (no rendering).

Each test records ``robot_s``, ``events`` and (in the printed table, ``-s``) robot-seconds per
wall-second and per CPU-second (CPU time is the fairer number on a loaded machine; the process is
single-threaded). Run: ``pytest benchmarks/test_bench_synth.py --benchmark-only -s``.
"""
from __future__ import annotations

import os
import time

import pytest

from neuromap.events.synth import recut, synthesize

ROUNDS = int(os.environ.get("NEUROMAP_BENCH_ROUNDS", "3"))


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _report(benchmark, name, rec, wall, cpu):
    robot = rec.duration_us / 1e6
    benchmark.extra_info.update(robot_s=robot, events=len(rec), wall_s=wall, cpu_s=cpu,
                                robot_s_per_wall_s=robot / wall, robot_s_per_cpu_s=robot / cpu)
    print(f"\n{name}: {robot:.0f} robot-s, {len(rec):,} events ({len(rec) / robot:,.0f}/s) in {wall:.1f} s wall "
          f"/ {cpu:.1f} s CPU -> {robot / wall:.2f} robot-s per wall-s, {robot / cpu:.2f} per CPU-s")


def test_synth_train_one_loop(benchmark):
    def run():
        return _timed(lambda: synthesize("train", loops=1, seed=0, noise_hz=0.1))

    (res, wall, cpu) = benchmark.pedantic(run, rounds=ROUNDS, iterations=1)
    _report(benchmark, "train x1", res[0], wall, cpu)


def test_synth_train_twelve_loops(benchmark):
    def run():
        return _timed(lambda: synthesize("train", loops=12, seed=0, noise_hz=0.1))

    (res, wall, cpu) = benchmark.pedantic(run, rounds=1, iterations=1)
    _report(benchmark, "train x12", res[0], wall, cpu)


@pytest.fixture(scope="module")
def one_loop():
    return synthesize("train", loops=1, seed=0, noise_hz=0.1)


def test_synth_recut(benchmark, one_loop):
    rec, truth = one_loop

    def run():
        return _timed(lambda: recut(rec, truth, "tripod", loops=2))

    (res, wall, cpu) = benchmark.pedantic(run, rounds=ROUNDS, iterations=1)
    _report(benchmark, "recut tripod x2", res[0], wall, cpu)
