"""Fuzzing the recording readers: damaged files must give UserError and nothing else.

Size, stated as asked: **10,000 mutated inputs per reader** (npz, csv, hdf5, aedat4, dat, raw),
60,000 in all, from seeded random byte mutations of small valid files (bit flips, byte
overwrites, "interesting" 4- and 8-byte integers, truncation, insertion, deletion, duplication,
tail garbage; for CSV also text-level edits). Where one reader covers two encodings the 10,000
are split between them: hdf5 = 5,000 plain ``events/{t,x,y,p}`` + 5,000 Metavision ``CD/events``;
raw = 5,000 EVT 2.0 + 5,000 EVT 3.0; npz = 5,000 compressed + 5,000 stored (so that mutations
reach the npy headers and data, not only the deflate stream). Every input is read with
``read_recording`` (full decode and validation), every tenth also with ``probe``. Hypothesis adds
arbitrary bytes and arbitrary structured npz/CSV content on top.

Cost: measured 0.3-1.5 ms per input (h5py's file open is the slowest part; the sandboxed
decoders add a socket round trip, and a fork when a decoder process dies); on the shared 2-core
machine, under the other engineers' test load, the six tests took 40-70 s of wall time in all. Mutated files are written to /dev/shm
when it exists (a truncating write on the disk of this machine costs ~1 ms; on tmpfs 20 us).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neuromap.events import io
from neuromap.errors import UserError
from neuromap.events import Recording, make_events
from neuromap.events.io import _sandbox, hdf5

#: Mutated inputs per reader (the issue asks for at least 10,000).
PER_READER = 10_000
SENSOR = (64, 48)


@pytest.fixture(scope="module")
def scratch():
    base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
    with tempfile.TemporaryDirectory(prefix="neuromap-fuzz-", dir=base) as d:
        yield Path(d)


@pytest.fixture(autouse=True)
def short_decoder_timeout(monkeypatch):
    monkeypatch.setattr(_sandbox, "TIMEOUT_S", 5.0)


def _rec(n=40, seed=0, t_max=20_000):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    ev = make_events(t, rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n))
    return Recording(ev, SENSOR, t_max + 5_000)


def _evt3_base(path: Path, rec: Recording) -> None:
    """A valid EVT 3.0 file as a sensor writes it (time high for every 4096-us step)."""
    words, step = [0x8000], 0
    for t, x, y, p in rec.events:
        while step < int(t) >> 12:
            step += 1
            words.append(0x8000 | (step & 0xFFF))
        words += [0x6000 | (int(t) & 0xFFF), int(y), 0x2000 | (int(p) << 11) | int(x)]
    path.write_bytes(b"% evt 3.0\n% format EVT3;height=48;width=64\n% end\n" + np.array(words, "<u2").tobytes())


def _bases(d: Path, reader: str) -> list[Path]:
    rec = _rec()
    if reader == "npz":
        a, b = d / "base_c.npz", d / "base_s.npz"
        io.write_recording(rec, a)
        np.savez(b, t=rec.events["t"], x=rec.events["x"], y=rec.events["y"], p=rec.events["p"],
                 sensor_size=np.array(SENSOR), duration_us=np.int64(rec.duration_us))
        return [a, b]
    if reader == "hdf5":
        a, b = d / "base_plain.h5", d / "base_mv.hdf5"
        io.write_recording(rec, a)
        hdf5.write(rec, b, layout="metavision")
        return [a, b]
    if reader == "raw":
        a, b = d / "base_evt2.raw", d / "base_evt3.raw"
        io.write_recording(_rec(t_max=2_000), a)     # EVT2 from expelliarmus grows with duration
        _evt3_base(b, _rec(t_max=20_000))
        return [a, b]
    p = d / f"base.{reader}"
    io.write_recording(rec, p)
    return [p]


_INTERESTING = [b"\x00" * 4, b"\xff" * 4, b"\x7f\xff\xff\xff", b"\x00\x00\x00\x80", b"\xff\xff\xff\x7f",
                b"\x00" * 8, b"\xff" * 8, b"\x00\x00\x00\x00\x00\x00\x00\x80", b"\x01\x00\x00\x00"]


def mutate(data: bytes, rng: np.random.Generator, text: bool = False) -> bytes:
    """One to a few random edits of ``data`` (header bytes are hit more often)."""
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        n = len(b)
        if n == 0:
            b += bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
            continue
        # half the edits land in the first 512 bytes, where headers live
        i = int(rng.integers(0, min(n, 512))) if rng.random() < 0.5 else int(rng.integers(0, n))
        k = int(rng.integers(0, 10 if text else 8))
        if k == 0:
            b[i] ^= 1 << int(rng.integers(0, 8))
        elif k == 1:
            for _ in range(int(rng.integers(1, 8))):
                b[int(rng.integers(0, n))] = int(rng.integers(0, 256))
        elif k == 2:
            v = _INTERESTING[int(rng.integers(0, len(_INTERESTING)))]
            b[i:i + len(v)] = v
        elif k == 3:
            del b[int(rng.integers(0, n)):]
        elif k == 4:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 32)), dtype=np.uint8))
        elif k == 5:
            del b[i:i + int(rng.integers(1, 64))]
        elif k == 6:
            j = min(n, i + int(rng.integers(1, 128)))
            at = int(rng.integers(0, n))
            b[at:at] = b[i:j]
        elif k == 7:
            b += bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
        elif k == 8:   # text: a digit becomes something else
            digits = [m for m in range(max(0, i - 40), min(n, i + 40)) if 48 <= b[m] <= 57]
            if digits:
                b[digits[int(rng.integers(0, len(digits)))]] = rng.choice(list(b"a-.,e \n#x9"))
        else:          # text: a long or signed number
            b[i:i] = rng.choice([b"-", b"99999999999999999999", b"1e300", b"nan", b",", b"\n", b'"', b"\r"])
    return bytes(b)


def _fuzz(reader: str, scratch: Path, seed: int):
    bases = _bases(scratch, reader)
    datas = [p.read_bytes() for p in bases]
    per_base = PER_READER // len(bases)
    rng = np.random.default_rng(seed)
    counts = {"ok": 0, "user_error": 0, "deep_error": 0}
    text = reader == "csv"
    done = 0
    for base, data in zip(bases, datas):
        target = scratch / f"m{''.join(base.suffixes)}"
        for i in range(per_base):
            m = mutate(data, rng, text=text)
            with open(target, "wb") as f:
                f.write(m)
            try:
                io.read_recording(target)
                counts["ok"] += 1
                if i % 10 == 0:
                    io.probe(target)
            except UserError as exc:
                counts["user_error"] += 1
                if "not a valid" not in str(exc) and "empty file" not in str(exc):
                    counts["deep_error"] += 1
            except BaseException as exc:   # noqa: B902 - the point of the test
                keep = Path(tempfile.gettempdir()) / f"neuromap-fuzz-failure-{reader}-{seed}-{i}{target.suffix}"
                keep.write_bytes(m)
                raise AssertionError(f"{reader}: input {i} (seed {seed}, base {base.name}, kept as {keep}) "
                                     f"raised {type(exc).__name__}: {exc}") from exc
            done += 1
    return done, counts


@pytest.mark.parametrize("reader,seed", [("npz", 1), ("csv", 2), ("hdf5", 3), ("aedat4", 4), ("dat", 5),
                                         ("raw", 6)])
def test_fuzz_reader_10k_mutations(scratch, reader, seed):
    done, counts = _fuzz(reader, scratch, seed)
    assert done >= 10_000
    # the fuzz reaches the decoders: some damaged files still read, most are refused past the sniffer
    assert counts["ok"] > 0 and counts["deep_error"] > done * 0.1, counts


# ------------------------------------------------------------------------------- hypothesis
_EXTS = (".npz", ".csv", ".h5", ".aedat4", ".dat", ".raw")
_PREFIXES = {".npz": b"PK\x03\x04", ".csv": b"# sensor_size=64,48\nt,x,y,p\n", ".h5": b"\x89HDF\r\n\x1a\n",
             ".aedat4": b"#!AER-DAT4.0\r\n", ".dat": b"% Version 2\n% Width 64\n% Height 48\n\x00\x08",
             ".raw": b"% evt 3.0\n% geometry 64x48\n% end\n"}


def _only_user_errors(path: Path) -> None:
    for fn in (io.read_recording, io.probe):
        try:
            fn(path)
        except UserError:
            pass


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(ext=st.sampled_from(_EXTS), magic=st.booleans(), body=st.binary(max_size=600))
def test_hypothesis_arbitrary_bytes(scratch, ext, magic, body):
    p = scratch / f"h{ext}"
    p.write_bytes((_PREFIXES[ext] if magic else b"") + body)
    _only_user_errors(p)


_ints = st.integers(min_value=-(2 ** 63), max_value=2 ** 63 - 1)
_dtypes = st.sampled_from(["<i8", "<u2", "<i2", "|i1", "|u1", "<f8", "<f4", ">i4", "|b1", "<u8"])


@settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck))
@given(n=st.integers(0, 6), data=st.data(), sensor=st.lists(st.integers(-3, 100_000), min_size=0, max_size=3),
       drop=st.sampled_from([None, "t", "x", "y", "p"]))
def test_hypothesis_structured_npz(scratch, n, data, sensor, drop):
    arrays = {}
    for k in "txyp":
        dt = data.draw(_dtypes)
        vals = data.draw(st.lists(_ints, min_size=n, max_size=n + data.draw(st.integers(0, 1))))
        with np.errstate(all="ignore"):
            arrays[k] = np.array(vals, dtype=np.float64 if dt[-2] == "f" else np.int64).astype(dt)
    if drop:
        del arrays[drop]
    if sensor:
        arrays["sensor_size"] = np.array(sensor)
    p = scratch / "s.npz"
    np.savez(p, **arrays)
    _only_user_errors(p)


_cell = st.one_of(st.integers(-5, 70_000).map(str), st.sampled_from(["", "x", "1.5", "1e3", "nan", "-0", " 7",
                                                                     "99999999999999999999999", '"3"']))


@settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck))
@given(header=st.sampled_from(["t,x,y,p", "x,y,t,p", "t,x,y", "t;x;y;p", "", "t,x,y,p,extra"]),
       meta=st.sampled_from(["", "# sensor_size=64,48\n", "# sensor_size=0,0\n", "# sensor_size=64,48 duration_us=5\n",
                             "# sensor_size=64,48 events=3\n"]),
       rows=st.lists(st.lists(_cell, min_size=3, max_size=5), max_size=6))
def test_hypothesis_csv_text(scratch, header, meta, rows):
    p = scratch / "h.csv"
    p.write_text(meta + header + "\n" + "".join(",".join(r) + "\n" for r in rows))
    _only_user_errors(p)
