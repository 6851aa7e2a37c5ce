"""AEDAT4 decoded by neuromap's own kernels (:mod:`neuromap.events.io._aedat4_kernel`): the same
events as ``aedat`` on files dv-processing writes (every compression it has, events and frames
interleaved, windows, scans and chunks of every size), LZ4 frames against a restatement of the
format, and damaged files ending in one clear error."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE, Recording
from neuromap.events import io
from neuromap.events.io import _aedat4_kernel as K
from neuromap.events.io import _lend, aedat4

SENSOR = (64, 48)


def _events(n: int, seed: int = 0, t_max: int = 5_000_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["x"], ev["y"] = rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


def _store(dv, part):
    s = dv.EventStore()
    for t, x, y, p in zip(part["t"].tolist(), part["x"].tolist(), part["y"].tolist(), part["p"].tolist()):
        s.push_back(t, x, y, p == 1)
    return s


def _write(path, ev, compression="LZ4", every=7000, frames=False):
    """An AEDAT4 file as dv-processing writes it: ``compression`` (a ``dv.CompressionType`` name),
    ``writeEvents`` every ``every`` events (dv cuts packets of at most 10,000), with a grey frame
    after each where ``frames`` (a DAVIS camera's two streams)."""
    import dv_processing as dv

    make = dv.io.MonoCameraWriter.DAVISConfig if frames else dv.io.MonoCameraWriter.EventOnlyConfig
    cfg = make("cam", SENSOR)
    cfg.compression = getattr(dv.CompressionType, compression)
    w = dv.io.MonoCameraWriter(str(path), cfg)
    img = np.zeros((SENSOR[1], SENSOR[0]), dtype=np.uint8)
    for i in range(0, ev.size, every):
        part = ev[i:i + every]
        w.writeEvents(_store(dv, part))
        if frames:
            w.writeFrame(dv.Frame(int(part["t"][-1]), img))
    del w
    return path


def _aedat(path) -> np.ndarray:
    """The library's events (in this process: the files here are valid or damaged only in their
    LZ4 data, which liblz4 reports)."""
    import aedat

    dec = aedat.Decoder(str(path))
    sid = min(k for k, v in dec.id_to_stream().items() if v["type"] == "events")
    parts = [p["events"] for p in dec if p["stream_id"] == sid and "events" in p]
    out = np.zeros(sum(len(p) for p in parts), EVENT_DTYPE)
    at = 0
    for p in parts:
        for a, b in (("t", "t"), ("x", "x"), ("y", "y"), ("p", "on")):
            out[a][at:at + len(p)] = p[b]
        at += len(p)
    return out


def _chunks(path, n):
    return [c.copy() for c in io.iter_chunks(path, n)]


@pytest.fixture
def small_windows(monkeypatch):
    """Windows of 5000 bytes with 600 bytes of room for a cut packet (packets are 20-120 kB here:
    every one is carried, most by a copy), scans of two packets."""
    monkeypatch.setattr(K, "BLOCK_BYTES", 5000)
    monkeypatch.setattr(K, "CARRY_BYTES", 600)
    monkeypatch.setattr(K, "META_ROWS", 2)


@pytest.fixture
def split(monkeypatch):
    """Two halves from 100 events on (windows of two or three packets, so that a chunk's share of
    a window has packets for both), with two cores."""
    monkeypatch.setattr(K, "BLOCK_BYTES", 200_000)
    monkeypatch.setattr(K, "SPLIT_EVENTS", 100)
    monkeypatch.setattr(K, "usable_cores", lambda: 2)


@pytest.fixture
def mapped(monkeypatch):
    """Every file in the page cache decoded from its memory map (not only those of 16 MB or more)."""
    monkeypatch.setattr(K, "MAP_BYTES", 0)


@pytest.mark.parametrize("compression", ["LZ4", "LZ4_HIGH", "NONE"])
@pytest.mark.parametrize("windows", ["default", "small", "mapped", "split"])
def test_same_events_as_aedat(tmp_path, request, compression, windows):
    if windows != "default":
        request.getfixturevalue(f"{windows}_windows" if windows == "small" else windows)
    ev = _events(23_456, seed=1)
    f = _write(tmp_path / "e.aedat4", ev, compression)
    src = io.format_for(f).open(f)
    assert src.meta["decoder"] == "neuromap" and src.sensor_size == SENSOR
    np.testing.assert_array_equal(_aedat(f), ev)
    for n in (1, 7, 1000, 10_000, 1 << 20):
        got = _chunks(f, n)
        assert [len(c) for c in got[:-1]] == [n] * (len(got) - 1) and 0 < len(got[-1]) <= n
        np.testing.assert_array_equal(np.concatenate(got), ev)


def test_frames_between_the_events_are_stepped_over(tmp_path, small_windows):
    ev = _events(20_000, seed=2)
    f = _write(tmp_path / "davis.aedat4", ev, every=3000, frames=True)
    np.testing.assert_array_equal(io.read_recording(f).events, ev)
    np.testing.assert_array_equal(np.concatenate(_chunks(f, 999)), _aedat(f))


def test_full_chunks_come_checked_and_a_bad_one_is_left_to_the_registry(tmp_path, monkeypatch):
    ev = _events(30_000, seed=3)
    f = _write(tmp_path / "c.aedat4", ev)
    src = io.format_for(f).open(f)
    items = list(src.chunks(10_000))
    assert [type(i) for i in items] == [_lend.Batch] * 3 and all(i.checked == (64, 48, 0) for i in items)
    bad = ev.copy()
    bad["x"][15_000] = 64                   # outside the sensor the header gives
    g = _write(tmp_path / "bad.aedat4", bad)
    kinds = [isinstance(i, np.ndarray) for i in io.format_for(g).open(g).chunks(10_000)]
    assert kinds == [False, True, False]        # the middle one is not marked checked
    with pytest.raises(UserError, match="event 15000"):
        io.read_recording(g)
    back = ev.copy()
    back["t"][20_000] = back["t"][19_999] - 1  # time going back, at the junction of two packets
    h = _write(tmp_path / "back.aedat4", back, every=10_000)
    with pytest.raises(UserError, match="event 20000"):
        io.read_recording(h)


def test_zstd_and_unread_descriptions_go_to_aedat(tmp_path):
    ev = _events(12_000, seed=4)
    f = _write(tmp_path / "z.aedat4", ev, "ZSTD")
    src = io.format_for(f).open(f)
    assert src.meta["decoder"] == "aedat (sandboxed)"
    src.close()
    np.testing.assert_array_equal(io.read_recording(f).events, ev)
    g = _write(tmp_path / "l.aedat4", ev)
    data = g.read_bytes()
    assert data.count(b'key="sizeX" type="int">64<') == 1
    g.write_bytes(data.replace(b'key="sizeX" type="int">64<', b'key="sizeX" type="int">6 <'))
    assert aedat4._streams(aedat4._header(g)[3]) is None        # aedat refuses " " in a u16 too
    with pytest.raises(UserError, match="invalid digit found in string"):     # aedat's own message
        io.format_for(g).open(g)


def test_streams_read_as_aedat_reads_them(tmp_path):
    f = _write(tmp_path / "d.aedat4", _events(100), frames=True)
    import aedat

    mine = aedat4._streams(aedat4._header(f)[3])
    lib = aedat.Decoder(str(f)).id_to_stream()
    assert {k: {a: b for a, b in v.items() if a != "source"} for k, v in mine.items()} == lib
    for broken in ("", "<dv/>", '<dv><node name="outInfo"/></dv>', "<x><node name='outInfo'><node name='0'>"
                   "<attr key='typeIdentifier'>EVTS</attr></node></node></x>", "<!DOCTYPE dv><dv/>",
                   '<dv><node name="outInfo"><node name="a"><attr key="typeIdentifier">IMUS</attr></node></node></dv>',
                   '<dv><node name="outInfo"><node name="0"><attr key="typeIdentifier">EVTS</attr></node></node></dv>',
                   '<dv><node name="outInfo"><node name="0"><attr key="typeIdentifier">ABCD</attr></node></node></dv>'):
        assert aedat4._streams(broken) is None, broken
    ok = '<dv><node name="outInfo"><node name="3"><attr key="typeIdentifier">IMUS</attr></node></node></dv>'
    assert aedat4._streams(ok) == {3: {"type": "imus"}}


def _packets(path):
    """(offset of each packet's header, its stream id, its byte count) up to the packet table."""
    comp, table, hlen, _ = aedat4._header(path)
    data, pos, out = path.read_bytes(), hlen, []
    while pos < table:
        sid, size = struct.unpack_from("<iI", data, pos)
        out.append((pos, sid, size))
        pos += 8 + size
    return out


def _outcome(f):
    try:
        return io.read_recording(f).events
    except UserError as exc:
        return str(exc)


@pytest.mark.parametrize("windows", ["small", "mapped", "split"])
def test_damaged_packets_end_in_one_clear_error(tmp_path, request, monkeypatch, windows):
    """Bits flipped in the packets' LZ4 data and in their headers: one UserError or events; where
    aedat (in its sandbox, through the same registry) reads events, neuromap reads the same."""
    request.getfixturevalue(f"{windows}_windows" if windows == "small" else windows)
    ev = _events(30_000, seed=5)
    f = _write(tmp_path / "g.aedat4", ev)
    good = f.read_bytes()
    packets = _packets(f)
    rng = np.random.default_rng(0)
    outcomes = []
    for trial in range(40):
        data = bytearray(good)
        pos, sid, size = packets[rng.integers(len(packets))]
        at = pos + 8 + int(rng.integers(0, size)) if trial % 4 else pos + int(rng.integers(0, 8))
        data[at] ^= 1 << int(rng.integers(8))
        bad = tmp_path / f"bad{trial}.aedat4"
        bad.write_bytes(bytes(data))
        mine = _outcome(bad)
        with monkeypatch.context() as m:
            m.setattr(aedat4, "_streams", lambda description: None)
            lib = _outcome(bad)
        if isinstance(mine, str):
            assert mine.startswith(str(bad)) and "\n" not in mine
        if not isinstance(mine, str) and not isinstance(lib, str):
            np.testing.assert_array_equal(mine, lib)
        outcomes.append((isinstance(mine, str), isinstance(lib, str)))
    assert (True, True) in outcomes and (False, False) in outcomes
    assert (True, False) not in outcomes, outcomes      # nothing aedat reads is refused here


@pytest.mark.parametrize("windows", ["default", "mapped"])
def test_cut_files_and_unknown_streams(tmp_path, request, windows):
    if windows == "mapped":
        request.getfixturevalue("mapped")
    ev = _events(25_000, seed=6)
    f = _write(tmp_path / "t.aedat4", ev)
    data = f.read_bytes()
    packets = _packets(f)
    pos, sid, size = packets[1]
    bad = tmp_path / "sid.aedat4"
    bad.write_bytes(data[:pos] + struct.pack("<i", 7) + data[pos + 4:])
    with pytest.raises(UserError, match=f"packet at byte {pos} .*stream id is not one of the header's"):
        io.read_recording(bad)
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data[:pos + 100])
    with pytest.raises(UserError, match="truncated"):
        io.read_recording(cut)
    long = tmp_path / "long.aedat4"         # a packet claiming more bytes than lie before the table
    long.write_bytes(data[:pos + 4] + struct.pack("<I", size + 10) + data[pos + 8:])
    with pytest.raises(UserError, match="truncated or damaged AEDAT4 file: the packet at byte [0-9]+ runs past the end"):
        io.read_recording(long)


def _fb(events: np.ndarray, pad: int = 0) -> bytes:
    """A size-prefixed EVTS flatbuffer of ``events``, its table ``pad`` bytes further on (written
    by hand: the layout flatc gives, with padding before the table)."""
    body = bytearray(b"\0" * 4 + b"EVTS")                 # root offset (set below), identifier
    body += b"\0" * pad
    vt = len(body)
    body += struct.pack("<HHH", 6, 8, 4) + b"\0\0"       # vtable: 6 bytes, table of 8, field 0 at 4
    root = len(body)
    body += struct.pack("<i", root - vt)
    body += struct.pack("<I", 4)                         # -> the vector right after
    body += struct.pack("<I", len(events))
    rec = np.zeros(len(events), [("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "u1"), ("_", "V3")])
    rec["t"], rec["x"], rec["y"], rec["on"] = events["t"], events["x"], events["y"], events["p"]
    body += rec.tobytes()
    struct.pack_into("<I", body, 0, root)
    return struct.pack("<I", len(body)) + bytes(body)


def _xxh32(data: bytes, seed: int = 0) -> int:
    """xxHash32 (its specification, ``xxhash_spec.md``), for LZ4 frame header checksums."""
    p1, p2, p3, p4, p5, m = 2654435761, 2246822519, 3266489917, 668265263, 374761393, 0xFFFFFFFF

    def rotl(x, r):
        return ((x << r) | (x >> (32 - r))) & m

    n, i = len(data), 0
    if n >= 16:
        v = [(seed + p1 + p2) & m, (seed + p2) & m, seed, (seed - p1) & m]
        while i <= n - 16:
            for j in range(4):
                v[j] = rotl((v[j] + int.from_bytes(data[i:i + 4], "little") * p2) & m, 13) * p1 & m
                i += 4
        h = (rotl(v[0], 1) + rotl(v[1], 7) + rotl(v[2], 12) + rotl(v[3], 18)) & m
    else:
        h = (seed + p5) & m
    h = (h + n) & m
    while i + 4 <= n:
        h = rotl((h + int.from_bytes(data[i:i + 4], "little") * p3) & m, 17) * p4 & m
        i += 4
    while i < n:
        h = rotl((h + data[i] * p5) & m, 11) * p1 & m
        i += 1
    h = ((h ^ (h >> 15)) * p2) & m
    h = ((h ^ (h >> 13)) * p3) & m
    return h ^ (h >> 16)


def test_header_checksum_as_dv_writes_it(tmp_path):
    f = _write(tmp_path / "h.aedat4", _events(100))
    pos = _packets(f)[0][0]
    head = f.read_bytes()[pos + 8:pos + 15]
    assert head[:4] == b"\x04\x22\x4d\x18" and (_xxh32(head[4:6]) >> 8) & 0xFF == head[6]


def _frame(data: bytes, stored=True, bd=0x70, content=False) -> bytes:
    """An LZ4 frame of ``data`` in one stored block (or ``data`` as the compressed block)."""
    flg = 0x60 | (0x08 if content else 0)
    desc = bytes([flg, bd]) + (struct.pack("<Q", len(data)) if content else b"")
    head = b"\x04\x22\x4d\x18" + desc + bytes([(_xxh32(desc) >> 8) & 0xFF])
    return head + struct.pack("<I", len(data) | (0x80000000 if stored else 0)) + data + b"\0\0\0\0"


def _crafted(tmp_path, frames) -> "Path":
    """A file dv-processing wrote, its one packet replaced by ``frames`` (event packets of stream 0)
    and its packet table's position moved to match."""
    f = _write(tmp_path / "base.aedat4", _events(10), every=10)
    data = f.read_bytes()
    (pos, sid, size), = _packets(f)
    blob = b"".join(struct.pack("<iI", sid, len(fr)) + fr for fr in frames)
    out = bytearray(data[:pos] + blob + data[pos + 8 + size:])
    comp, table, hlen, _ = aedat4._header(f)
    field = out.index(struct.pack("<q", table), 14)      # the IOHeader's dataTablePosition
    struct.pack_into("<q", out, field, table - (8 + size) + len(blob))
    g = tmp_path / "crafted.aedat4"
    g.write_bytes(bytes(out))
    return g


def test_a_flatbuffer_whose_table_lies_past_the_peek(tmp_path):
    """A packet whose event count lies past the first PEEK bytes of its flatbuffer is counted
    from the whole of it; stored LZ4 blocks and a content size are read."""
    ev = _events(3000, seed=7)
    parts = [ev[:1000], ev[1000:2500], ev[2500:]]
    g = _crafted(tmp_path, [_frame(_fb(parts[0], pad=200)), _frame(_fb(parts[1]), content=True),
                            _frame(_fb(parts[2], pad=8))])
    np.testing.assert_array_equal(np.concatenate(_chunks(g, 700)), ev)
    np.testing.assert_array_equal(_aedat(g), ev)        # aedat reads the crafted file the same


def test_packet_scratch_is_asked_of_the_memory_budget(tmp_path):
    """A packet larger than the scratch kept (1 MB) gets a larger one only within --max-memory."""
    from neuromap import memory

    ev = _events(100_000, seed=10)
    g = _crafted(tmp_path, [_frame(_fb(ev[:90_000])), _frame(_fb(ev[90_000:]))])
    with memory.limited(2 << 20), pytest.raises(UserError, match="decompressing the AEDAT4 packet of 1,440,032 bytes"):
        for _ in io.iter_chunks(g):
            pass
    with memory.limited(8 << 20):
        np.testing.assert_array_equal(np.concatenate(_chunks(g, 1 << 20)), ev)


# ------------------------------------------------------------------- LZ4 against its format
def _lz4_block(draw) -> tuple[bytes, bytes, int]:
    """(compressed block, its output, the sequence count) drawn by hypothesis: literals of any
    length (extension bytes from 15 on), matches of 4 bytes or more at offsets 1..65535 into the
    output so far (overlapping ones included), a last sequence of literals only."""
    out, block = bytearray(), bytearray()
    n = draw(st.integers(0, 12))
    for i in range(n + 1):
        lit = draw(st.binary(min_size=0 if out or i else 1, max_size=300 if i % 5 == 4 else 20))
        last = i == n
        mlen = 0 if last else draw(st.sampled_from([4, 5, 7, 8, 12, 18, 19, 20, 24, 25, 40, 300]))
        if not last and not (out or lit):
            lit = b"x"
        token = (min(len(lit), 15) << 4) | (0 if last else min(mlen - 4, 15))
        block.append(token)
        if len(lit) >= 15:
            rest = len(lit) - 15
            block += b"\xff" * (rest // 255) + bytes([rest % 255])
        block += lit
        out += lit
        if last:
            break
        off = draw(st.integers(1, min(len(out), 65535)))
        block += struct.pack("<H", off)
        if mlen - 4 >= 15:
            rest = mlen - 19
            block += b"\xff" * (rest // 255) + bytes([rest % 255])
        for _ in range(mlen):
            out.append(out[-off])
    return bytes(block), bytes(out), n


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_lz4_frames_decode_as_the_format_says(data):
    k = K.kernels()
    blocks = [_lz4_block(data.draw) for _ in range(data.draw(st.integers(1, 3)))]
    want = b"".join(o for _, o, _ in blocks)
    # linked blocks: each block's matches may reach into the previous blocks' output
    frame = b"\x04\x22\x4d\x18\x40\x70\x00" + b"".join(struct.pack("<I", len(b)) + b for b, _, _ in blocks) + b"\0" * 4
    src = np.frombuffer(frame + b"\0" * data.draw(st.sampled_from([0, 3, 40])), np.uint8)
    for room in (len(want) + 16, len(want) + 64, 1 << 16):
        dst = np.zeros(max(room, 16), np.uint8)
        got = k["lz4_frame"](src, 0, len(frame), dst, len(dst))
        assert got == len(want) and dst[:got].tobytes() == want
    if len(want) > 1:       # one byte too little room: refused, not written past
        dst = np.zeros(len(want) - 1 + 16, np.uint8)
        assert k["lz4_frame"](src, 0, len(frame), dst, len(dst)) < 0


_TMP = np.zeros(K.kernels()["tmp_bytes"], np.uint8)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=400), st.integers(0, 64))
def test_kernels_on_arbitrary_bytes_stay_in_their_arrays(blob, room):
    """Any bytes as an LZ4 frame, a flatbuffer or a window of packets: a result or an error code,
    never a write past an array (the canary bytes after it stay)."""
    k = K.kernels()
    src = np.frombuffer(b"\x04\x22\x4d\x18" + blob, np.uint8)
    dst = np.zeros(room + 16 + 8, np.uint8)
    view = dst[:room + 16]
    dst[room + 16:] = 0xA5
    got = k["lz4_frame"](src, 0, len(src), view, len(view))
    assert got < 0 or got <= room
    assert (dst[room + 16:] == 0xA5).all()
    buf = np.frombuffer(blob + b"\0" * 8, np.uint8)
    off, n = k["events_at"](buf, len(blob), True)
    assert n < 0 or (0 <= off and off + 16 * n <= len(blob))
    meta = np.zeros((4, 4), np.int64)
    tmp = _TMP
    for comp in (0, 1):
        pos, rows, status = k["scan"](buf, 0, len(blob), 0, np.array([0, 1], np.int64), comp, meta, tmp)
        assert 0 <= pos <= len(blob) and 0 <= rows <= 4


def test_abandoned_read_and_the_next_one(tmp_path, small_windows):
    ev = _events(20_000, seed=8)
    f = _write(tmp_path / "a.aedat4", ev)
    it = io.iter_chunks(f, 1000)
    next(it)
    next(it)
    it.close()
    np.testing.assert_array_equal(io.read_recording(f).events, ev)


def test_recordings_written_by_neuromap_read_back(tmp_path):
    ev = _events(5000, seed=9)
    f = tmp_path / "w.aedat4"
    io.write_recording(Recording(ev, SENSOR, 6_000_000), f)
    r = io.read_recording(f)
    np.testing.assert_array_equal(r.events, ev)
    assert r.sensor_size == SENSOR and r.duration_us == 6_000_000



def test_two_halves_on_two_threads_read_what_one_thread_reads(tmp_path, split, monkeypatch):
    """With two cores the chunks' packets are decoded in two halves at once (both threads seen
    decoding here); on one core, in one; the same events either way."""
    import threading

    ev = _events(40_000, seed=11)
    f = _write(tmp_path / "h.aedat4", ev)
    real = K.kernels
    threads = set()

    def counting():
        k = dict(real())
        inner = k["decode"]

        def decode(*a):
            threads.add(threading.current_thread().name)
            return inner(*a)
        k["decode"] = decode
        return k

    monkeypatch.setattr(K, "kernels", counting)
    np.testing.assert_array_equal(np.concatenate(_chunks(f, 25_000)), ev)
    assert "MainThread" in threads and any(t.startswith("neuromap-aedat4") for t in threads)
    threads.clear()
    monkeypatch.setattr(K, "usable_cores", lambda: 1)
    np.testing.assert_array_equal(np.concatenate(_chunks(f, 25_000)), ev)
    assert threads == {"MainThread"}
