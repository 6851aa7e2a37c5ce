"""Recording I/O: read speed of every format against its library alone, side by side, cold and
warm; and bounded memory on a multi-GB file.

**Read speed.** One recording, ``NEUROMAP_BENCH_IO_EVENTS`` events (default 20 M) on the CeleX-5's
1280x800 (sorted uniform random timestamps at 1 M events/s, uniform coordinates), written once in
every format (npz both compressed, as neuromap writes it, and stored, as ``np.savez`` writes it;
EVT3 encoded as a sensor does). For each format, in one run and interleaved round by round:
``neuromap.events.io.iter_chunks`` (1 M-event chunks: decode, EVENT_DTYPE packing, validation;
HDF5/AEDAT4/DAT through the sandboxed decoder processes, DAT chunks the decoder's shared memory
itself, checked in place, no packing; EVT2 and EVT3 by neuromap's numba kernels in process, EVT2
on two threads) and the library alone in process
(``np.load`` of the four arrays, ``pyarrow.csv.read_csv``, ``h5py`` reading the four datasets,
``aedat.Decoder``, ``expelliarmus.Wizard.read_chunk`` with the read buffer neuromap gives it, its
fastest setting measured, ``evt3.decode_file_batches``), each
**cold** (the file's pages dropped from the page cache with ``posix_fadvise(DONTNEED)`` just
before, after one plain read of the file so that the virtual disk's host cache is the same for
both readers, :func:`_drop_cache`; only that file, so other users of the machine are not
disturbed) and **warm** (read again
at once), neuromap first in odd rounds and the library first in even ones. Medians of
``NEUROMAP_BENCH_IO_ROUNDS`` rounds (default 7: one round's ratio spans up to 2x within a run on
this shared virtual machine, e.g. AEDAT4 cold 0.39-0.98 around a median of 0.90, so the median of
5 moved by more than the margin), printed as ``[io] ...`` lines
in M events/s with the ratio library time / neuromap time (1.0: as fast as the library; the target
is >= 0.8, i.e. neuromap within 1.25x): the median over the rounds of each round's ratio (the two
reads of a round ran side by side, so a drift of the machine's speed between rounds cancels), with
the rounds' lowest and highest and the ratio of the two medians beside it; the same ratio of CPU time of the warm reads (this process
plus neuromap's decoder processes, from ``getrusage`` and ``/proc/PID/stat``: what it costs the
machine, whatever else runs on it) and the load average.

**Bounded memory.** A 4 GB HDF5 recording (``events/{t,x,y,p}``, 13 bytes per event: 320 M events,
320 s at 1 M events/s) is written chunk by chunk with ``neuromap.events.io.write_chunks``, then streamed in
a fresh process through ``iter_chunks`` and the streaming framer (``neuromap.frames.binning.
iter_frame_blocks``: 40 ms frames of the 600x600 region, Andpooled 10x10 to 60x60, as the SNN gets
them); that process reports its peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``)
plus the peaks (``VmHWM``) of its decoder processes (HDF5 is decoded in a sandboxed child), and
the sum must stay under 1 GiB. The file was just written, so it is read from the page cache. A 0.4 GB file is streamed the same way for comparison: the peak does
not grow with the file. The 4 GB file lives in a temporary folder removed afterwards.

Run: ``.venv/bin/python -m pytest benchmarks/test_bench_io.py --benchmark-only -s``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from neuromap.events import io
from neuromap.events import EVENT_DTYPE, Recording

N_EVENTS = int(os.environ.get("NEUROMAP_BENCH_IO_EVENTS", 20_000_000))
ROUNDS = int(os.environ.get("NEUROMAP_BENCH_IO_ROUNDS", 7))
#: expelliarmus' read buffer (its ``buff_size``) for the library alone: its fastest setting.
#: Measured, expelliarmus alone on 20 M-event files: 2.53-2.63 ms per million events with 1 << 16
#: against 2.64-2.81 with 1 << 20 (DAT), 2.76-2.78 against 2.98-3.01 (EVT2); 4096, its default,
#: 2.82-3.31 (2026-12-24, when neuromap's decoder process ran expelliarmus with it).
EXPELLIARMUS_BUFFER = 1 << 16
SENSOR = (1280, 800)
DURATION_US = N_EVENTS          # 1 M events/s
FORMATS = (".npz", ".npz(stored)", ".csv", ".h5", ".aedat4", ".dat", ".raw", ".raw(evt3)")
RESULTS: dict[str, dict] = {}


def _report(capsys, text: str) -> None:
    with capsys.disabled():
        print(f"\n[io] {text}")


@pytest.fixture(scope="module")
def files():
    rng = np.random.default_rng(7)
    ev = np.empty(N_EVENTS, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, DURATION_US, N_EVENTS))
    ev["x"] = rng.integers(0, SENSOR[0], N_EVENTS)
    ev["y"] = rng.integers(0, SENSOR[1], N_EVENTS)
    ev["p"] = rng.integers(0, 2, N_EVENTS)
    rec = Recording(ev, SENSOR, DURATION_US)
    d = Path(tempfile.mkdtemp(prefix="neuromap-bench-io-"))
    paths = {}
    for ext in (".npz", ".csv", ".h5", ".aedat4", ".dat", ".raw"):
        paths[ext] = d / f"rec{ext}"
        io.write_recording(rec, paths[ext])
    paths[".npz(stored)"] = d / "rec_stored.npz"
    np.savez(paths[".npz(stored)"], t=ev["t"], x=ev["x"], y=ev["y"], p=ev["p"], sensor_size=np.array(SENSOR))
    # EVT 3.0 is read-only in neuromap: encode the same events as a sensor does (a time-high word
    # for every 4096-us step), vectorised numpy, for the reader benchmark only
    paths[".raw(evt3)"] = d / "rec_evt3.raw"
    _write_evt3(paths[".raw(evt3)"], ev)
    yield rec, paths
    shutil.rmtree(d, ignore_errors=True)


def _write_evt3(path: Path, ev: np.ndarray) -> None:
    t = ev["t"]
    high = t >> 12
    steps = np.diff(np.concatenate([[0], high]))
    n_high = steps.sum()
    # per event: [time highs for each new step] TIME_LOW, ADDR_Y, ADDR_X
    words = np.empty(1 + int(n_high) + 3 * ev.size, dtype="<u2")
    words[0] = 0x8000
    sizes = steps + 3
    ends = 1 + np.cumsum(sizes)
    starts = ends - sizes
    # time-high words: step values 1..max, placed just before their first event
    hv = np.arange(1, int(high[-1]) + 1)
    owner = np.searchsorted(high, hv)                       # first event with high >= value
    pos_in = hv - (high[owner] - steps[owner]) - 1          # index within that event's run of highs
    words[starts[owner] + pos_in] = 0x8000 | (hv & 0xFFF)
    words[ends - 3] = 0x6000 | (t & 0xFFF)
    words[ends - 2] = ev["y"]
    words[ends - 1] = 0x2000 | (ev["p"].astype(np.uint16) << 11) | ev["x"]
    path.write_bytes(b"% evt 3.0\n% format EVT3;height=800;width=1280\n% end\n" + words.tobytes())


def _neuromap(path) -> int:
    n = 0
    for c in io.iter_chunks(path, chunk_events=1_000_000):
        n += c.size
    return n


def _library(ext: str, p: Path) -> int:
    """The same file decoded by the underlying library alone, in this process."""
    if ext.startswith(".npz"):
        with np.load(p) as z:
            return [z[k] for k in "txyp"][0].size
    if ext == ".csv":
        from pyarrow import csv as pacsv

        return pacsv.read_csv(p, read_options=pacsv.ReadOptions(skip_rows=1)).num_rows
    if ext == ".h5":
        import h5py

        with h5py.File(p) as f:
            return [f[f"events/{k}"][:] for k in "txyp"][0].size
    if ext == ".aedat4":
        import aedat

        return sum(len(pk["events"]) for pk in aedat.Decoder(str(p)) if "events" in pk)
    if ext in (".dat", ".raw"):
        from expelliarmus import Wizard

        w = Wizard(encoding="dat" if ext == ".dat" else "evt2", fpath=p, chunk_size=1_000_000,
                   buff_size=EXPELLIARMUS_BUFFER)
        return sum(len(a) for a in w.read_chunk())
    import evt3

    return sum(len(b) for b in evt3.decode_file_batches(str(p)))


LIBRARY = {".npz": "np.load", ".npz(stored)": "np.load", ".csv": "pyarrow.csv", ".h5": "h5py",
           ".aedat4": "aedat", ".dat": "expelliarmus", ".raw": "expelliarmus", ".raw(evt3)": "evt3"}


def _drop_cache(p: Path) -> None:
    """Drop ``p``'s pages from this machine's page cache, after one plain read of the whole file.

    Why the read: this machine's disk is virtual, and the host keeps a cache of its own. Measured
    on the 182 MB AEDAT4 file: the first read from disk after a while took 361 ms, the next ones
    (pages dropped here each time) 78-103 ms. Without it the reader that went first in a round
    paid the host's disk and the other its cache, so a cold ratio told which went first. With it
    both cold reads come out of the virtual disk with the host's cache in the same state."""
    _read_file(p)
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)      # (dirty pages are not dropped)
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)


def _read_file(p: Path) -> float:
    """Seconds to read ``p`` start to end in 8 MB reads and do nothing with it: the floor of a cold
    read from this machine's disk, measured in the same round as the readers."""
    buf = bytearray(8 << 20)
    t0 = time.perf_counter()
    with open(p, "rb", buffering=0) as f:
        while f.readinto(buf):
            pass
    return time.perf_counter() - t0


def _cpu_s() -> float:
    """CPU seconds used so far by this process and by its (idle, reusable) decoder processes."""
    import resource

    from neuromap.events.io import _sandbox

    r = resource.getrusage(resource.RUSAGE_SELF)
    total = r.ru_utime + r.ru_stime
    tick = os.sysconf("SC_CLK_TCK")
    for w in list(_sandbox._idle):
        try:
            with open(f"/proc/{w.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except OSError:
            pass
    return total


def _timed(fn, *args, cpu: list | None = None) -> float:
    c0 = _cpu_s()
    t0 = time.perf_counter()
    n = fn(*args)
    dt = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(_cpu_s() - c0)
    assert n == N_EVENTS
    return dt


@pytest.mark.benchmark(group="io: read, neuromap vs the library alone (cold and warm)")
@pytest.mark.parametrize("ext", FORMATS)
def test_read_speed_against_library(benchmark, files, ext, capsys):
    rec, paths = files
    p = paths[ext]
    first = next(io.iter_chunks(p, chunk_events=1000))
    np.testing.assert_array_equal(first, rec.events[:1000])
    _neuromap(p)                     # numba kernels compiled/loaded, decoder process started
    times = {k: [] for k in ("nm_cold", "lib_cold", "nm_warm", "lib_warm", "disk_cold")}
    cpu = {"nm": [], "lib": []}      # warm reads: CPU seconds, this process + its decoder processes

    order = [("nm", _neuromap, (p,)), ("lib", _library, (ext, p))]

    def one_round():
        # who goes first alternates from round to round (a round's second reader finds the machine
        # as the first left it: its caches, the decoder processes it left idle)
        for who, fn, args in order:
            _drop_cache(p)
            times[f"{who}_cold"].append(_timed(fn, *args))
            times[f"{who}_warm"].append(_timed(fn, *args, cpu=cpu[who]))
        _drop_cache(p)
        times["disk_cold"].append(_read_file(p))
        order.reverse()

    benchmark.pedantic(one_round, rounds=ROUNDS, iterations=1)
    med = {k: float(np.median(v)) for k, v in times.items()}
    speed = {k: N_EVENTS / v / 1e6 for k, v in med.items()}
    # paired: each round's library time over neuromap's read beside it, then the median, so that
    # the machine's own speed drifting between rounds cancels (the medians' ratio is kept beside it)
    pairs = {c: [lb / nm for lb, nm in zip(times[f"lib_{c}"], times[f"nm_{c}"])] for c in ("cold", "warm")}
    ratio = {c: float(np.median(v)) for c, v in pairs.items()}
    unpaired = {c: med[f"lib_{c}"] / med[f"nm_{c}"] for c in ("cold", "warm")}
    cpu_ratio = float(np.median(cpu["lib"]) / max(np.median(cpu["nm"]), 1e-9))
    RESULTS[ext] = {"speed": speed, "ratio": ratio, "ratio_of_medians": unpaired, "cpu_ratio": cpu_ratio}
    benchmark.extra_info.update({f"{k}_Mev_s": v for k, v in speed.items()})
    benchmark.extra_info.update({f"ratio_{k}": v for k, v in ratio.items()})
    benchmark.extra_info["cpu_ratio_warm"] = cpu_ratio
    _report(capsys, f"{ext:<12} {p.stat().st_size / 1e6:7.0f} MB  neuromap cold {speed['nm_cold']:6.1f} warm "
                    f"{speed['nm_warm']:6.1f} M ev/s | {LIBRARY[ext]:<12} cold {speed['lib_cold']:6.1f} warm "
                    f"{speed['lib_warm']:6.1f} | the file read alone cold {speed['disk_cold']:6.1f} "
                    f"| library/neuromap time: cold {ratio['cold']:.2f}, warm "
                    f"{ratio['warm']:.2f} (target >= 0.80; rounds cold {_span(pairs['cold'])}, warm "
                    f"{_span(pairs['warm'])}; medians' ratio {unpaired['cold']:.2f} / {unpaired['warm']:.2f}); "
                    f"CPU time (warm, decoder process included) "
                    f"{cpu_ratio:.2f} | load {os.getloadavg()[0]:.1f}")


def _span(v) -> str:
    return f"{min(v):.2f}-{max(v):.2f}"


# ------------------------------------------------------------------------- bounded memory
STREAM_SCRIPT = r"""
import json, resource, sys, time
from neuromap.events import io
from neuromap.frames.binning import iter_frame_blocks
path = sys.argv[1]
t0 = time.perf_counter()
s = io.open_stream(path, chunk_events=1_000_000)
counted = {"events": 0}
def chunks():
    for c in s:
        counted["events"] += c.size
        yield c
frames = lit = 0
for start, block in iter_frame_blocks(chunks(), s.sensor_size, 40_000, (340, 100, 600, 600), pool=10,
                                      num_frames=-(-s.duration_us // 40_000)):
    frames += block.shape[0]
    lit += int(block.sum())
seconds = time.perf_counter() - t0
from neuromap.events.io import _sandbox
def hwm(pid):   # peak resident set of a live process, MiB
    with open(f"/proc/{pid}/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmHWM")) / 1024
helpers = ([_sandbox._zygote.proc.pid] if _sandbox._zygote else []) + [w.pid for w in _sandbox._idle]
print(json.dumps({"events": counted["events"], "frames": frames, "lit": lit, "seconds": seconds,
                  "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "helpers_mib": sum(hwm(p) for p in helpers), "n_helpers": len(helpers)}))
"""


def _write_big(path: Path, n_events: int, rate_per_us: float = 1.0, chunk: int = 4_000_000) -> int:
    """Write ``n_events`` sorted events at ``rate_per_us`` chunk by chunk; return the duration."""
    rng = np.random.default_rng(11)
    span = int(chunk / rate_per_us)

    def gen():
        done, t0 = 0, 0
        while done < n_events:
            k = min(chunk, n_events - done)
            ev = np.empty(k, dtype=EVENT_DTYPE)
            ev["t"] = np.sort(rng.integers(t0, t0 + span, k))
            ev["x"] = rng.integers(0, SENSOR[0], k)
            ev["y"] = rng.integers(0, SENSOR[1], k)
            ev["p"] = rng.integers(0, 2, k)
            yield ev
            done += k
            t0 += span

    duration = int(np.ceil(n_events / chunk)) * span
    io.write_chunks(path, gen(), SENSOR, duration)
    return duration


def _stream_in_child(path: Path) -> dict:
    r = subprocess.run([sys.executable, "-c", STREAM_SCRIPT, str(path)], capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.benchmark(group="io: bounded memory, streaming a multi-GB HDF5 through the framer")
def test_peak_memory_streaming_4gb_hdf5(benchmark, capsys):
    d = Path(tempfile.mkdtemp(prefix="neuromap-bench-big-"))
    try:
        small, big = d / "small.h5", d / "big.h5"
        n_small, n_big = 32_000_000, 320_000_000
        t0 = time.perf_counter()
        dur_small = _write_big(small, n_small)
        dur_big = _write_big(big, n_big)
        t_write = time.perf_counter() - t0
        gb_small, gb_big = small.stat().st_size / 1e9, big.stat().st_size / 1e9
        assert gb_big > 4.0
        res = {}

        def run():
            res["small"] = _stream_in_child(small)
            res["big"] = _stream_in_child(big)

        benchmark.pedantic(run, rounds=1, iterations=1)
        for name, n, dur in (("small", n_small, dur_small), ("big", n_big, dur_big)):
            assert res[name]["events"] == n
            assert res[name]["frames"] == -(-dur // 40_000)
        for r in res.values():
            r["total_mib"] = r["maxrss_mib"] + r["helpers_mib"]
        assert res["big"]["n_helpers"] == 2          # the zygote and the (idle) HDF5 decoder process
        assert res["big"]["total_mib"] < 1024, res["big"]
        benchmark.extra_info.update({f"{k}_{m}": v for k in res for m, v in res[k].items()})
        _report(capsys, f"wrote {gb_small:.2f} GB + {gb_big:.2f} GB of HDF5 in {t_write:.0f} s (write_chunks)")
        for name, gb in (("small", gb_small), ("big", gb_big)):
            r = res[name]
            _report(capsys, f"stream {gb:.2f} GB HDF5 ({r['events'] / 1e6:.0f} M events -> {r['frames']} "
                            f"frames 60x60): peak RSS {r['maxrss_mib']:.0f} MiB + decoder processes "
                            f"{r['helpers_mib']:.0f} MiB = {r['total_mib']:.0f} MiB (sum of peaks), "
                            f"{r['seconds']:.1f} s ({r['events'] / r['seconds'] / 1e6:.1f} M events/s)")
    finally:
        shutil.rmtree(d, ignore_errors=True)
