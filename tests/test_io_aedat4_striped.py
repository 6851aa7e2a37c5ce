"""AEDAT4 decoded by two decoder processes, each fed every other group of packets through a pipe
(:func:`neuromap.events.io.aedat4.stripes`, :class:`~neuromap.events.io.aedat4.StripeFeed`): the
same events, chunks and errors as one decoder reading the file."""
from __future__ import annotations

import numpy as np
import pytest
from test_io import count_striped

from neuromap.errors import UserError
from neuromap.events import Recording
from neuromap.events import io
from neuromap.events.io import _sandbox, aedat4

SENSOR = (64, 48)


def _events(n: int, seed: int = 0, t_max: int = 5_000_000) -> np.ndarray:
    from neuromap.events import EVENT_DTYPE

    rng = np.random.default_rng(seed)
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["x"], ev["y"] = rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


def _with_frames(path, ev, every: int = 3000):
    """An AEDAT4 file of events and grey frames interleaved (a DAVIS camera's two streams), written by
    dv-processing in packets of ``every`` events with a frame between them."""
    import dv_processing as dv

    w = dv.io.MonoCameraWriter(str(path), dv.io.MonoCameraWriter.DAVISConfig("davis", SENSOR))
    img = np.zeros((SENSOR[1], SENSOR[0]), dtype=np.uint8)
    for i in range(0, ev.size, every):
        part = ev[i:i + every]
        s = dv.EventStore()
        for t, x, y, p in zip(part["t"].tolist(), part["x"].tolist(), part["y"].tolist(), part["p"].tolist()):
            s.push_back(t, x, y, p == 1)
        w.writeEvents(s)
        w.writeFrame(dv.Frame(int(part["t"][-1]), img))
    del w
    return path


@pytest.fixture
def striped_calls(monkeypatch):
    """Stripes of one packet or more (every packet its own stripe), and the plans of the reads that were striped."""
    monkeypatch.setattr(aedat4, "STRIPE_BYTES", 1)
    return count_striped(monkeypatch)


def _outcome(f, n):
    try:
        return np.concatenate([c.copy() for c in io.iter_chunks(f, n)])
    except UserError as exc:
        return str(exc)


def _one_decoder(f, n):
    with pytest.MonkeyPatch.context() as m:
        m.setattr(aedat4, "stripes", lambda *a, **kw: None)
        return _outcome(f, n)


def _same(got, want):
    if isinstance(got, str) or isinstance(want, str):
        assert got == want
    else:
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("stripe_bytes", [1, 40_000])
def test_striped_aedat4_reads_what_one_decoder_reads(tmp_path, striped_calls, monkeypatch, stripe_bytes):
    """Events and frames interleaved (the frame packets counted in each stripe but not read), stripes
    of one packet and of several, chunks of 500 and 7777 events: the events as written, in the
    chunks one decoder gives; and both decoder processes are reused afterwards."""
    monkeypatch.setattr(aedat4, "STRIPE_BYTES", stripe_bytes)
    ev = _events(20_000)
    f = _with_frames(tmp_path / "davis.aedat4", ev)
    plan = aedat4.stripes(f, f.stat().st_size)
    assert plan is not None and len(plan["stripes"]) >= (14 if stripe_bytes == 1 else 3)
    assert sum(k for _, _, k in plan["stripes"]) >= 14     # 7 event packets and 7 frames at least
    for n in (500, 7777):
        chunks = [c.copy() for c in io.iter_chunks(f, n)]
        assert [c.size for c in chunks] == [n] * (ev.size // n) + ([ev.size % n] if ev.size % n else [])
        np.testing.assert_array_equal(np.concatenate(chunks), ev)
        _same(np.concatenate(chunks), _one_decoder(f, n))
    assert len(striped_calls) == 2
    started = _sandbox.started
    _same(_outcome(f, 500), ev)
    assert _sandbox.started == started          # the two decoder processes (and no feeder) left alive


def test_damaged_aedat4_reads_the_same_striped(tmp_path, striped_calls):
    """Bytes changed inside packets of a later stripe (their LZ4 data): the same events and the
    same error as one decoder, or the same events when aedat does not notice."""
    ev = _events(12_000, seed=3)
    good = io.write_recording(Recording(ev, SENSOR, None), tmp_path / "good.aedat4") or tmp_path / "good.aedat4"
    data = good.read_bytes()
    plan = aedat4.stripes(good, len(data))
    assert plan is not None
    rng = np.random.default_rng(1)
    errors = 0
    for k in range(8):
        a, b, _ = plan["stripes"][1 + k % (len(plan["stripes"]) - 1)]
        bad = bytearray(data)
        for pos in rng.integers(a + 8, b, 3):          # past the packet header, which the plan reads
            bad[int(pos)] ^= 0xFF
        f = tmp_path / f"bad{k}.aedat4"
        f.write_bytes(bytes(bad))
        want = _one_decoder(f, 1000)
        _same(_outcome(f, 1000), want)
        errors += isinstance(want, str)
    assert errors > 0
    assert all(w.alive() for w in _sandbox._idle)


def test_stripe_plan_policy(tmp_path, monkeypatch):
    """A plan only for a file of two stripes or more whose packet headers lead exactly to its
    packet table; a packet size changed, a cut file or a small file are read by one decoder."""
    ev = _events(12_000, seed=4)
    f = tmp_path / "f.aedat4"
    io.write_recording(Recording(ev, SENSOR, None), f)
    size = f.stat().st_size
    assert aedat4.stripes(f, size) is None                       # 16 MB stripes: one decoder
    monkeypatch.setattr(aedat4, "STRIPE_BYTES", 1)
    plan = aedat4.stripes(f, size)
    ranges = plan["stripes"]
    assert ranges[0][0] == plan["header"][0] and all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
    assert ranges[-1][1] == aedat4._header(f)[1]                # up to the packet table
    data = bytearray(f.read_bytes())
    second = ranges[1][0]
    data[second + 4] ^= 0x01                                     # the second packet's size
    g = tmp_path / "g.aedat4"
    g.write_bytes(bytes(data))
    assert aedat4.stripes(g, size) is None
    monkeypatch.setattr(aedat4, "STRIPE_MAX_PACKETS", 1)
    assert aedat4.stripes(f, size) is None


def test_striped_aedat4_abandoned_half_way(tmp_path, striped_calls):
    """A striped read stopped after two chunks (the decoders and their feeders blocked on full
    pipes and slots) leaves nothing stuck: the next read gives every event."""
    ev = _events(30_000, seed=5)
    f = tmp_path / "f.aedat4"
    io.write_recording(Recording(ev, SENSOR, None), f)
    it = io.iter_chunks(f, 1000)
    head = [next(it).copy() for _ in range(2)]
    it.close()
    np.testing.assert_array_equal(np.concatenate(head), ev[:2000])
    _same(_outcome(f, 1000), ev)
    assert len(striped_calls) == 2
