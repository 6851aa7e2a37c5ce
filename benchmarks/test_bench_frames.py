"""Framing and pooling throughput, side by side with the naive numpy versions and tonic's ToFrame.

The stream: 20 M events on a 1280x800 sensor (the CeleX-5 of the paper) over 20 s, uniform
random coordinates and sorted uniform random timestamps (1 M events/s), framed into 40 ms frames
of the 600x600 region (340, 100, 600, 600): 500 frames, ~35 % of the events inside the region.

Each group is measured in one run; the ratios (medians) are printed as ``[frames] ...`` lines
and stored in the benchmark JSON's ``extra_info``. Run with ``make bench`` or
``.venv/bin/python -m pytest benchmarks/test_bench_frames.py --benchmark-only``.
The output of every timed method is checked equal to neuromap's (and to the numpy definition).
"""
from __future__ import annotations

import numpy as np
import pytest

from neuromap.events import EVENT_DTYPE
from neuromap.frames.binning import bin_events, bin_events_numpy, iter_frame_blocks
from neuromap.pooling import andpool, andpool_numpy

N_EVENTS = 20_000_000
SENSOR = (1280, 800)
DURATION_US = 20_000_000
WINDOW_US = 40_000
ROI = (340, 100, 600, 600)
N_FRAMES = DURATION_US // WINDOW_US
MEDIANS: dict[str, float] = {}


@pytest.fixture(scope="module")
def stream() -> np.ndarray:
    rng = np.random.default_rng(2024)
    ev = np.empty(N_EVENTS, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, DURATION_US, N_EVENTS))
    ev["x"] = rng.integers(0, SENSOR[0], N_EVENTS)
    ev["y"] = rng.integers(0, SENSOR[1], N_EVENTS)
    ev["p"] = rng.integers(0, 2, N_EVENTS)
    return ev


@pytest.fixture(scope="module")
def reference(stream) -> np.ndarray:
    return bin_events(stream, SENSOR, WINDOW_US, roi=ROI, num_frames=N_FRAMES)


def _record(benchmark, name: str, work: float, unit: str) -> float:
    med = benchmark.stats.stats.median
    MEDIANS[name] = med
    benchmark.extra_info[unit] = work / med
    return med


def _report(capsys, text: str) -> None:
    with capsys.disabled():
        print(f"\n[frames] {text}")


# ----------------------------------------------------------------------------------- framing
@pytest.mark.benchmark(group="framing: 20M events 1280x800 -> 600x600 40 ms frames")
def test_framing_naive_numpy(benchmark, stream, reference):
    """The naive method: one numpy scatter over all events (what neuromap had before)."""
    out = benchmark.pedantic(bin_events_numpy, args=(stream, SENSOR, WINDOW_US),
                             kwargs=dict(roi=ROI, num_frames=N_FRAMES), rounds=3, iterations=1)
    np.testing.assert_array_equal(out, reference)
    _record(benchmark, "naive", N_EVENTS / 1e6, "Mevents_per_s")


@pytest.mark.benchmark(group="framing: 20M events 1280x800 -> 600x600 40 ms frames")
def test_framing_neuromap(benchmark, stream, reference, capsys):
    benchmark.pedantic(bin_events, args=(stream, SENSOR, WINDOW_US), kwargs=dict(roi=ROI, num_frames=N_FRAMES),
                       rounds=15, iterations=1, warmup_rounds=1)
    med = _record(benchmark, "neuromap", N_EVENTS / 1e6, "Mevents_per_s")
    line = f"bin_events: {N_EVENTS / med / 1e6:.0f} M events/s (median {med * 1e3:.1f} ms)"
    if "naive" in MEDIANS:
        benchmark.extra_info["speedup_vs_naive"] = MEDIANS["naive"] / med
        line += (f"; naive numpy scatter {N_EVENTS / MEDIANS['naive'] / 1e6:.1f} M events/s; "
                 f"ratio {MEDIANS['naive'] / med:.1f}x")
    _report(capsys, line)


@pytest.mark.benchmark(group="framing: 20M events 1280x800 -> 600x600 40 ms frames")
def test_framing_neuromap_all_cores(benchmark, stream, reference, capsys):
    out = benchmark.pedantic(bin_events, args=(stream, SENSOR, WINDOW_US),
                             kwargs=dict(roi=ROI, num_frames=N_FRAMES, threads=0), rounds=15, iterations=1,
                             warmup_rounds=1)
    np.testing.assert_array_equal(out, reference)
    med = _record(benchmark, "neuromap_threads", N_EVENTS / 1e6, "Mevents_per_s")
    _report(capsys, f"bin_events(threads=0, all cores): {N_EVENTS / med / 1e6:.0f} M events/s "
                    f"(median {med * 1e3:.1f} ms)")


@pytest.mark.benchmark(group="framing: 20M events 1280x800 -> 600x600 40 ms frames")
def test_streaming_neuromap_pooled(benchmark, stream, reference, capsys):
    """FrameStream over 1 M-event chunks, yielding 60x60 Andpooled frames (I10) directly."""
    chunks = [stream[i:i + 1_000_000] for i in range(0, N_EVENTS, 1_000_000)]

    def run():
        return np.concatenate([b for _, b in iter_frame_blocks(chunks, SENSOR, WINDOW_US, ROI,
                                                               num_frames=N_FRAMES, pool=10)])

    out = benchmark.pedantic(run, rounds=7, iterations=1, warmup_rounds=1)
    np.testing.assert_array_equal(out, andpool_numpy(reference, 10))
    med = _record(benchmark, "stream", N_EVENTS / 1e6, "Mevents_per_s")
    _report(capsys, f"FrameStream 1M-event chunks -> Andpool 10: {N_EVENTS / med / 1e6:.0f} M events/s "
                    f"(median {med * 1e3:.1f} ms)")


# ------------------------------------------------------------------------------------- tonic
def _tonic_full(stream):
    """tonic as a user would call it: ToFrame on the whole sensor, then crop + merge polarity."""
    from tonic.transforms import ToFrame

    tf = ToFrame(sensor_size=(SENSOR[0], SENSOR[1], 2), time_window=WINDOW_US, start_time=0,
                 end_time=N_FRAMES * WINDOW_US)
    x0, y0, w, h = ROI
    f = tf(stream)                                       # (T, 2, 800, 1280) int16 counts
    return f[:, :, y0:y0 + h, x0:x0 + w].any(axis=1)


def _tonic_cropped(stream):
    """tonic at its most favourable: events cropped to the ROI first (numpy mask), then ToFrame."""
    from tonic.transforms import ToFrame

    x0, y0, w, h = ROI
    x, y = stream["x"], stream["y"]
    ev = stream[(x >= x0) & (x < x0 + w) & (y >= y0) & (y < y0 + h)].copy()
    ev["x"] -= x0
    ev["y"] -= y0
    tf = ToFrame(sensor_size=(w, h, 2), time_window=WINDOW_US, start_time=0, end_time=N_FRAMES * WINDOW_US)
    return tf(ev).any(axis=1)


@pytest.mark.benchmark(group="tonic ToFrame vs neuromap, same 20M-event stream")
def test_tonic_toframe_full_sensor(benchmark, stream, reference):
    pytest.importorskip("tonic")
    out = benchmark.pedantic(_tonic_full, args=(stream,), rounds=2, iterations=1)
    np.testing.assert_array_equal(out, reference)
    _record(benchmark, "tonic_full", N_EVENTS / 1e6, "Mevents_per_s")


@pytest.mark.benchmark(group="tonic ToFrame vs neuromap, same 20M-event stream")
def test_tonic_toframe_cropped_first(benchmark, stream, reference):
    pytest.importorskip("tonic")
    out = benchmark.pedantic(_tonic_cropped, args=(stream,), rounds=3, iterations=1)
    np.testing.assert_array_equal(out, reference)
    _record(benchmark, "tonic_cropped", N_EVENTS / 1e6, "Mevents_per_s")


@pytest.mark.benchmark(group="tonic ToFrame vs neuromap, same 20M-event stream")
def test_neuromap_vs_tonic(benchmark, stream, reference, capsys):
    """neuromap measured again in this group, right after tonic; must be >= 5x the faster tonic."""
    benchmark.pedantic(bin_events, args=(stream, SENSOR, WINDOW_US), kwargs=dict(roi=ROI, num_frames=N_FRAMES),
                       rounds=15, iterations=1, warmup_rounds=1)
    med = _record(benchmark, "neuromap_vs_tonic", N_EVENTS / 1e6, "Mevents_per_s")
    parts = []
    for key, label in (("tonic_full", "tonic ToFrame (full sensor, then crop)"),
                       ("tonic_cropped", "tonic ToFrame (events cropped first)")):
        if key in MEDIANS:
            r = MEDIANS[key] / med
            benchmark.extra_info[f"speedup_vs_{key}"] = r
            parts.append(f"{label} {N_EVENTS / MEDIANS[key] / 1e6:.1f} M events/s, ratio {r:.1f}x")
    _report(capsys, f"neuromap {N_EVENTS / med / 1e6:.0f} M events/s; " + "; ".join(parts))
    fastest_tonic = min((MEDIANS[k] for k in ("tonic_full", "tonic_cropped") if k in MEDIANS), default=None)
    if fastest_tonic is not None:
        assert fastest_tonic / med >= 5.0, "neuromap framing must be at least 5x faster than tonic's ToFrame"


# ------------------------------------------------------------------------------------ pooling
@pytest.mark.benchmark(group="Andpool 10x10: 500 frames 600x600 -> 60x60")
def test_andpool_naive_numpy(benchmark, reference):
    out = benchmark.pedantic(andpool_numpy, args=(reference, 10), rounds=5, iterations=1)
    np.testing.assert_array_equal(out, andpool(reference, 10))
    _record(benchmark, "andpool_naive", len(reference), "frames_per_s")


@pytest.mark.benchmark(group="Andpool 10x10: 500 frames 600x600 -> 60x60")
def test_andpool_neuromap(benchmark, reference, capsys):
    out = benchmark.pedantic(andpool, args=(reference, 10), rounds=20, iterations=1, warmup_rounds=1)
    np.testing.assert_array_equal(out, andpool_numpy(reference, 10))
    med = _record(benchmark, "andpool", len(reference), "frames_per_s")
    line = f"andpool (4% lit, uniform): {len(reference) / med:,.0f} frames/s"
    if "andpool_naive" in MEDIANS:
        r = MEDIANS["andpool_naive"] / med
        benchmark.extra_info["speedup_vs_naive"] = r
        line += f"; naive numpy reshape+all {len(reference) / MEDIANS['andpool_naive']:,.0f} frames/s; ratio {r:.1f}x"
    _report(capsys, line)


@pytest.mark.benchmark(group="Andpool 10x10: 500 frames 600x600 -> 60x60")
def test_andpool_neuromap_dense(benchmark, capsys):
    """Worst case for the early exit: every pixel lit, every block-row read in full."""
    dense = np.ones((N_FRAMES, 600, 600), dtype=bool)
    out = benchmark.pedantic(andpool, args=(dense, 10), rounds=20, iterations=1, warmup_rounds=1)
    assert out.shape == (N_FRAMES, 60, 60) and out.all()
    med = _record(benchmark, "andpool_dense", len(dense), "frames_per_s")
    _report(capsys, f"andpool (all lit): {len(dense) / med:,.0f} frames/s")
