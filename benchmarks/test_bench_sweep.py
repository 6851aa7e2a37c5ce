"""The demo's wall time on 1 and 2 Dask workers (``neuromap demo --quick --workers N``).

Each round runs the whole quick demo (render the default condition's recordings, train, imitate
tripod/wave/ripple on numpy, Brian2, Lava float and Lava fixed, validate the three gaits, the
energy accounts, the animation, the report) in a fresh work folder, as a subprocess, so both
worker counts pay the same start-up. The two are measured side by side in one session; the ratio
of the medians is printed and stored in ``extra_info`` (``NEUROMAP_BENCH_ROUNDS``, default 1: a
round takes minutes). Run: ``pytest benchmarks/test_bench_sweep.py --benchmark-only -s``.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import pytest

ROUNDS = int(os.environ.get("NEUROMAP_BENCH_ROUNDS", "1"))
_medians: dict = {}


def _demo(workers: int) -> float:
    with tempfile.TemporaryDirectory(prefix="neuromap-bench-demo-") as tmp:
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "neuromap", "demo", "--quick", "--workers", str(workers),
                              "--out", f"{tmp}/rep", "--work", f"{tmp}/work"], capture_output=True, text=True)
        wall = time.perf_counter() - t0
    assert res.returncode == 0, res.stderr[-3000:]
    return wall


@pytest.mark.parametrize("workers", [1, 2])
def test_demo_quick_wall_time(benchmark, workers):
    walls = []
    benchmark.pedantic(lambda: walls.append(_demo(workers)), rounds=ROUNDS, iterations=1)
    walls.sort()
    _medians[workers] = walls[len(walls) // 2]
    benchmark.extra_info.update(workers=workers, wall_s=_medians[workers], cores=len(os.sched_getaffinity(0)))
    print(f"\n[demo] --quick on {workers} worker(s): {_medians[workers]:.1f} s wall (median of {len(walls)})")
    if 1 in _medians and 2 in _medians:
        ratio = _medians[1] / _medians[2]
        benchmark.extra_info["speedup_2_vs_1"] = ratio
        print(f"[demo] 2 workers vs 1: {ratio:.2f}x faster")
