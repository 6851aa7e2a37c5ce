"""Recording files: round trips for every format, chunked reading, probe, and one test per kind
of malformed input (library calls and the ``neuromap info`` command line)."""
from __future__ import annotations

import re
import struct
import subprocess
import sys

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from neuromap.events import io
from neuromap.cli import main
from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE, Recording, make_events
from neuromap.events.io import _sandbox, _threads, hdf5, npz, prophesee

WRITABLE = (".npz", ".csv", ".h5", ".hdf5", ".aedat4", ".dat", ".raw")
SENSOR = (64, 48)


def _events(n=500, seed=0, t_max=2_000_000, sensor=SENSOR):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    return make_events(t, rng.integers(0, sensor[0], n), rng.integers(0, sensor[1], n), rng.integers(0, 2, n))


@pytest.fixture(scope="module")
def rec():
    return Recording(_events(), SENSOR, 2_500_000)


def _write(tmp_path, rec, ext, name="rec"):
    p = tmp_path / f"{name}{ext}"
    io.write_recording(rec, p)
    return p


def _err(fn, *a, **kw) -> str:
    with pytest.raises(UserError) as ei:
        r = fn(*a, **kw)
        if hasattr(r, "__next__"):
            list(r)
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("ext", WRITABLE)
def test_round_trip_every_format(tmp_path, rec, ext):
    p = _write(tmp_path, rec, ext)
    back = io.read_recording(p)
    assert back.events.dtype == EVENT_DTYPE
    np.testing.assert_array_equal(back.events, rec.events)
    assert back.sensor_size == SENSOR and back.meta["sensor_from_file"]
    assert back.duration_us == rec.duration_us
    assert back.meta["format"] == io.format_for(p).name


def test_round_trip_hdf5_metavision_layout(tmp_path, rec):
    p = tmp_path / "mv.hdf5"
    hdf5.write(rec, p, layout="metavision")
    with h5py.File(p) as f:
        assert f["CD/events"].dtype == hdf5.METAVISION_DTYPE and f.attrs["geometry"] == "64x48"
    back = io.read_recording(p)
    np.testing.assert_array_equal(back.events, rec.events)
    assert back.sensor_size == SENSOR
    assert io.probe(p)["encoding"] == "metavision"


def _expelliarmus_evt3(tmp_path, t, name):
    from expelliarmus import Wizard

    n = len(t)
    rng = np.random.default_rng(3)
    src = np.zeros(n, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")])
    src["t"] = t
    src["x"], src["y"], src["p"] = rng.integers(0, 64, n), rng.integers(0, 48, n), rng.integers(0, 2, n)
    tmp = tmp_path / f"tmp_{name}"
    Wizard(encoding="evt3").save(tmp, src)
    data = tmp.read_bytes()
    _, body, _ = prophesee._header_lines(data, stop_at_end=False)
    p = tmp_path / name
    p.write_bytes(b"% evt 3.0\n% format EVT3;height=48;width=64\n% end\n" + data[body:])
    return src, p


def test_evt3_file_from_expelliarmus_writer(tmp_path):
    """EVT3 is read-only here. expelliarmus' writer emits no EVT_TIME_HIGH after the first event,
    so its files are right only while all events share one 4096-us time-high period: such a file
    reads back exactly; one that crosses a period boundary reads (correctly, per the format) as
    time going backwards, and is refused instead of being misread."""
    src, p = _expelliarmus_evt3(tmp_path, np.sort(np.random.default_rng(1).integers(0, 4096, 300)), "ok.raw")
    back = io.read_recording(p)
    for k in "txp":
        np.testing.assert_array_equal(back.events[k], src[k])
    # the writer puts the first EVT_ADDR_Y before any EVT_TIME_HIGH; decoders that follow
    # Prophesee's (evt3 does) ignore words before the first time base, so event 0 has y = 0
    np.testing.assert_array_equal(back.events["y"][1:], src["y"][1:])
    assert back.sensor_size == (64, 48) and back.meta["encoding"] == "evt3"
    _, p2 = _expelliarmus_evt3(tmp_path, np.cumsum(np.full(50, 1000)), "cross.raw")
    assert "timestamps decrease" in _err(io.read_recording, p2)


def _evt3_words(t, x, y, p):
    """A minimal EVT 3.0 encoder for the test, emitting what a Prophesee sensor emits: an
    EVT_TIME_HIGH word (0x8, time bits 23..12) for every 4096-us step, then per event
    EVT_TIME_LOW (0x6, bits 11..0), EVT_ADDR_Y (0x0) and EVT_ADDR_X (0x2, polarity in bit 11).
    The 24-bit time wraps every 2**24 us."""
    words, step = [0x8000], 0
    for ti, xi, yi, pi in zip(t, x, y, p):
        while step < int(ti) >> 12:
            step += 1
            words.append(0x8000 | (step & 0xFFF))
        words += [0x6000 | (int(ti) & 0xFFF), 0x0000 | int(yi), 0x2000 | (int(pi) << 11) | int(xi)]
    return np.array(words, dtype="<u2").tobytes()


def test_evt3_reader_handles_long_gaps_and_time_wrap(tmp_path):
    t = np.array([0, 5, 5000, 9_000, 300_000, 2 ** 24 - 10, 2 ** 24 + 100, 3 * 2 ** 24 + 7])
    x, y, p = np.arange(8) * 3, np.arange(8) * 2, np.arange(8) % 2
    f = tmp_path / "gaps.raw"
    f.write_bytes(b"% evt 3.0\n% geometry 64x48\n% end\n" + _evt3_words(t, x, y, p))
    back = io.read_recording(f)
    np.testing.assert_array_equal(back.events["t"], t)
    np.testing.assert_array_equal(back.events["x"], x)
    np.testing.assert_array_equal(back.events["p"], p)


def test_evt2_writer_keeps_first_data_byte_off_percent(tmp_path):
    # first EVT_TIME_HIGH word = t >> 6 = 0x25 would start the data with '%'
    ev = make_events([0x25 << 6, (0x25 << 6) + 10], [1, 2], [3, 4], [1, 0])
    p = _write(tmp_path, Recording(ev, SENSOR, None), ".raw")
    np.testing.assert_array_equal(io.read_recording(p).events, ev)


def test_dat_and_evt2_long_timestamps(tmp_path):
    t = np.array([0, 10, 2 ** 31 - 5, 2 ** 32 - 10])
    ev = make_events(t, [1, 2, 3, 4], [1, 2, 3, 4], [1, 0, 1, 0])
    for ext in (".dat", ".raw"):
        p = _write(tmp_path, Recording(ev, SENSOR, None), ext)
        np.testing.assert_array_equal(io.read_recording(p).events, ev)
    ev2 = make_events([0, 2 ** 31 - 1, 2 ** 32 - 2, 2 ** 32 + 2 ** 30], [1, 2, 3, 4], [1, 2, 3, 4], [1, 0, 1, 0])
    p = _write(tmp_path, Recording(ev2, SENSOR, None), ".dat", "wrap")
    np.testing.assert_array_equal(io.read_recording(p).events, ev2)


@pytest.mark.parametrize("ext", WRITABLE)
def test_empty_recording_round_trips_with_allow_empty(tmp_path, ext):
    p = _write(tmp_path, Recording(np.empty(0, EVENT_DTYPE), (32, 16), 80_000), ext)
    back = io.read_recording(p, allow_empty=True)
    assert len(back) == 0 and back.sensor_size == (32, 16)
    assert "no events" in _err(io.read_recording, p)
    assert "no events" in _err(io.probe, p)


# ------------------------------------------------------------------------- chunks and probe
@pytest.mark.parametrize("ext", WRITABLE)
def test_iter_chunks_exact_sizes_and_same_events(tmp_path, rec, ext):
    p = _write(tmp_path, rec, ext)
    chunks = list(io.iter_chunks(p, chunk_events=37))
    assert [c.size for c in chunks[:-1]] == [37] * (len(chunks) - 1) and 0 < chunks[-1].size <= 37
    np.testing.assert_array_equal(np.concatenate(chunks), rec.events)
    s = io.open_stream(p, chunk_events=100)
    assert s.sensor_size == SENSOR and s.format == io.format_for(p).name
    assert sum(c.size for c in s) == len(rec) and s.duration_us == rec.duration_us
    assert "only once" in _err(iter, s)


@pytest.mark.parametrize("ext", WRITABLE)
def test_probe(tmp_path, rec, ext):
    p = _write(tmp_path, rec, ext)
    info = io.probe(p)
    ev = rec.events
    assert info["n_events"] == len(rec) and info["sensor_size"] == SENSOR and info["sensor_from_file"]
    assert info["t_first"] == ev["t"][0] and info["t_last"] == ev["t"][-1]
    assert info["duration_us"] == rec.duration_us and info["duration_s"] == pytest.approx(2.5)
    assert info["rate_hz"] == pytest.approx(len(rec) / 2.5)
    assert info["streamed"] == (ext not in (".npz", ".h5", ".hdf5"))   # header/shape formats don't decode


def test_probe_of_stored_npz_uses_headers_only(tmp_path, rec):
    # an uncompressed npz (np.savez) probes without decoding all of t
    p = tmp_path / "u.npz"
    np.savez(p, t=rec.events["t"], x=rec.events["x"], y=rec.events["y"], p=rec.events["p"], sensor_size=[64, 48])
    info = io.probe(p)
    assert (info["n_events"], info["t_last"], info["streamed"]) == (len(rec), rec.events["t"][-1], False)


@pytest.mark.parametrize("ext", (".h5", ".csv", ".aedat4", ".npz"))
def test_write_chunks_streams(tmp_path, rec, ext):
    p = tmp_path / f"s{ext}"
    io.write_chunks(p, (rec.events[i:i + 64] for i in range(0, len(rec), 64)), SENSOR, rec.duration_us)
    back = io.read_recording(p)
    np.testing.assert_array_equal(back.events, rec.events)
    assert back.duration_us == rec.duration_us and back.sensor_size == SENSOR


def test_write_chunks_refuses_unsorted_and_leaves_nothing(tmp_path, rec):
    p = tmp_path / "s.h5"
    bad = [rec.events[100:200], rec.events[:100]]
    assert "decrease" in _err(io.write_chunks, p, iter(bad), SENSOR)
    assert list(tmp_path.iterdir()) == []


def test_wall_clock_timestamps_are_shifted_to_zero(tmp_path):
    t0 = 1_700_000_000_000_000   # microseconds since 1970, as DV stamps events
    p = tmp_path / "wall.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("events")
        g["t"], g["x"], g["y"], g["p"] = np.array([t0, t0 + 5, t0 + 40_000]), [1, 2, 3], [1, 2, 3], [0, 1, 1]
        g.attrs["sensor_size"] = [64, 48]
    rec = io.read_recording(p)
    assert rec.events["t"].tolist() == [0, 5, 40_000] and rec.meta["t_origin_us"] == t0
    info = io.probe(p)
    assert (info["t_first"], info["t_last"], info["t_origin_us"]) == (0, 40_000, t0)


def test_sensor_defaults_when_file_has_none(tmp_path):
    ev = _events(20)
    p = tmp_path / "nogeo.raw"
    io.write_recording(Recording(ev, SENSOR, None), p)
    data = p.read_bytes()
    lines, body, _ = prophesee._header_lines(data, stop_at_end=True)
    p.write_bytes(b"% evt 2.0\n% end\n" + data[body:])
    with pytest.warns(io.SensorWarning, match=r"taking 240x180 from the events \(largest x 55, y 47"):
        r = io.read_recording(p)
    # the smallest known sensor holding every event (DAVIS240 for x < 240, y < 180)
    assert r.sensor_size == (240, 180) and not r.meta["sensor_from_file"]
    np.testing.assert_array_equal(r.events, ev)
    h = tmp_path / "nogeo.h5"
    with h5py.File(h, "w") as f:
        for k in "txyp":
            f[f"events/{k}"] = ev[k]
    with pytest.warns(io.SensorWarning):
        info = io.probe(h)
    assert info["sensor_size"] == (240, 180) and info["sensor_source"] == "events"
    big = ev.copy()
    big["x"][3], big["y"][4] = 1000, 750
    io.write_recording(Recording(big, (1280, 800), None), p)
    p.write_bytes(b"% evt 2.0\n% end\n" + p.read_bytes()[prophesee._header_lines(p.read_bytes(), stop_at_end=True)[1]:])
    with pytest.warns(io.SensorWarning, match="CeleX-5"):
        assert io.probe(p)["sensor_size"] == (1280, 800)
    info = io.probe(p, sensor="2000x1000")   # --sensor overrides
    assert info["sensor_size"] == (2000, 1000) and info["sensor_source"] == "--sensor"


def test_sensor_from_metavision_width_height_attrs(tmp_path):
    p = tmp_path / "wh.hdf5"
    rows = np.zeros(3, hdf5.METAVISION_DTYPE)
    rows["t"], rows["x"], rows["y"] = [1, 2, 3], [10, 20, 30], [5, 6, 7]
    with h5py.File(p, "w") as f:
        f["CD/events"] = rows
        f.attrs["width"], f.attrs["height"] = 640, 480
    assert io.probe(p)["sensor_size"] == (640, 480)


# ---------------------------------------------------------------------------- writer limits
@pytest.mark.parametrize("ext,rec_kw,needle", [
    (".raw", dict(sensor=(4096, 100)), "2048"),
    (".dat", dict(sensor=(20000, 100)), "16384"),
    (".raw", dict(t=[0, 2 ** 32]), "2**32"),
    (".dat", dict(t=[2 ** 32, 2 ** 32 + 1]), "32-bit"),
    (".dat", dict(t=[0, 2 ** 31]), "2**31"),
])
def test_writer_limits_refused_nothing_written(tmp_path, ext, rec_kw, needle):
    sensor = rec_kw.get("sensor", SENSOR)
    t = rec_kw.get("t", [0, 1])
    r = Recording(make_events(t, [0] * len(t), [0] * len(t), [1] * len(t)), sensor, None)
    assert needle in _err(io.write_recording, r, tmp_path / f"x{ext}")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- malformed input
READABLE = (".npz", ".csv", ".h5", ".aedat4", ".dat", ".raw")


@pytest.mark.parametrize("ext", READABLE)
def test_empty_file(tmp_path, ext, capsys):
    p = tmp_path / f"e{ext}"
    p.write_bytes(b"")
    assert "empty file" in _err(io.read_recording, p)
    rc, out, err = _cli(capsys, "info", str(p))
    assert rc == 2 and out == "" and err.count("\n") == 1 and err.startswith("error: ") and str(p) in err


@pytest.mark.parametrize("ext", READABLE)
def test_truncated(tmp_path, rec, ext, capsys):
    p = _write(tmp_path, rec, ext)
    data = p.read_bytes()
    for cut in (len(data) // 2, len(data) - 3, 20):
        p.write_bytes(data[:cut])
        msg = _err(io.read_recording, p)
        assert str(p) in msg
        rc, out, err = _cli(capsys, "info", str(p))
        assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ")


@pytest.mark.parametrize("ext", READABLE)
def test_random_bytes_with_known_extension(tmp_path, ext, capsys):
    rng = np.random.default_rng(7)
    for i in range(5):
        p = tmp_path / f"r{i}{ext}"
        p.write_bytes(rng.integers(0, 256, 2000, dtype=np.uint8).tobytes())
        assert str(p) in _err(io.read_recording, p)
        rc, _, err = _cli(capsys, "info", str(p))
        assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1


@pytest.mark.parametrize("ext,other,looks", [
    (".aedat4", ".h5", "hdf5"), (".h5", ".npz", "npz"), (".npz", ".aedat4", "aedat4"),
    (".dat", ".raw", "raw"), (".raw", ".dat", "dat"), (".csv", ".npz", "npz"),
])
def test_wrong_magic_names_what_it_looks_like(tmp_path, rec, ext, other, looks):
    src = _write(tmp_path, rec, other)
    p = tmp_path / f"wrong{ext}"
    p.write_bytes(src.read_bytes())
    msg = _err(io.read_recording, p)
    assert f"not a valid {io.format_for(p).name} file" in msg and f"looks like {looks}" in msg


def test_unknown_extension_and_missing_file(tmp_path):
    assert "unknown recording format" in _err(io.read_recording, tmp_path / "a.mp4")
    assert "no such file" in _err(io.read_recording, tmp_path / "none.npz")
    d = tmp_path / "d.npz"
    d.mkdir()
    assert "not a file" in _err(io.probe, d)


def test_missing_fields(tmp_path):
    p = tmp_path / "m.npz"
    np.savez(p, t=[1, 2], x=[1, 2], y=[1, 2])
    assert "lacks array(s) p" in _err(io.read_recording, p)
    h = tmp_path / "m.h5"
    with h5py.File(h, "w") as f:
        f["events/t"], f["events/x"], f["events/y"] = [1], [1], [1]
    assert "lacks dataset(s) p" in _err(io.read_recording, h)
    h2 = tmp_path / "m2.hdf5"
    with h5py.File(h2, "w") as f:
        f["CD/events"] = np.zeros(2, dtype=[("x", "<u2"), ("y", "<u2"), ("p", "<i2")])
    assert "lacks field(s) t" in _err(io.read_recording, h2)
    h3 = tmp_path / "m3.h5"
    with h5py.File(h3, "w") as f:
        f["frames"] = np.zeros((2, 3))
    assert "no events in this HDF5 file" in _err(io.read_recording, h3)
    c = tmp_path / "m.csv"
    c.write_text("t,x,y\n1,2,3\n")
    assert "missing p" in _err(io.read_recording, c)
    c.write_text("# sensor_size=64,48\nt,x,y,q\n1,2,3,1\n")
    assert "must name columns t,x,y,p" in _err(io.read_recording, c)


def test_field_lengths_and_shapes(tmp_path):
    p = tmp_path / "l.npz"
    np.savez(p, t=[1, 2, 3], x=[1, 2], y=[1, 2], p=[0, 1])
    assert "different lengths" in _err(io.read_recording, p)
    np.savez(p, t=[[1, 2]], x=[[1, 2]], y=[[1, 2]], p=[[0, 1]])
    assert "must be 1-D" in _err(io.read_recording, p)
    np.savez(p, t=np.array(["a", "b"]), x=[1, 2], y=[1, 2], p=[0, 1])
    assert "must hold numbers" in _err(io.read_recording, p)


def test_non_numeric_and_missing_csv_values(tmp_path, capsys):
    c = tmp_path / "n.csv"
    c.write_text("# sensor_size=64,48\nt,x,y,p\n1,2,3,1\n5,abc,3,0\n")
    msg = _err(io.read_recording, c)
    assert "non-numeric value 'abc' in column x at data row 2" in msg
    rc, _, err = _cli(capsys, "info", str(c))
    assert rc == 2 and "non-numeric" in err and err.count("\n") == 1
    c.write_text("t,x,y,p\n1,2,,1\n")
    assert "missing value in column y at data row 1" in _err(io.read_recording, c)
    c.write_text("t,x,y,p\n1.5,2,3,1\n")
    assert "must hold integers" in _err(io.read_recording, c)
    c.write_text("t,x,y,p\n1,2,3,1,9,9\n")
    assert str(c) in _err(io.read_recording, c)


@pytest.mark.parametrize("chunk", (1, 2, 1000))
@pytest.mark.parametrize("rows, line", [
    ("5,6,7,1,0\n10,11,12,0,1\n", 3),           # every row one field too many: pandas shifted them
    ("5,6,7,1,0\n10,11,12,0\n", 3),             # only the first
    ("5,6,7,1\n# note\n10,11,12,0,1\n", 5),     # a later one, after a comment line
])
def test_csv_rows_longer_than_the_header_are_refused_naming_the_line(tmp_path, chunk, rows, line):
    """pandas takes the first column of a file whose first rows are longer than its header as the
    index, and every value then lands one column to the left (t = x, ...): such a file must be
    refused, naming the line, whichever reader meets the row and whatever the chunk."""
    c = tmp_path / "long.csv"
    c.write_text("# sensor_size=64,48\nt,x,y,p\n" + rows)
    with pytest.raises(UserError, match=rf"Expected 4 fields in line {line}, saw 5"):
        list(io.iter_chunks(c, chunk_events=chunk))


_CSV_ROW = st.sampled_from(("plain", "plain", "plain", "trail", "spaced", "quoted", "comment", "blank", "long"))


@settings(max_examples=150, deadline=None)
@given(kinds=st.lists(_CSV_ROW, min_size=1, max_size=12), chunk=st.sampled_from((1, 2, 3, 1000)),
       block=st.integers(1, 64), extra=st.sampled_from(("0", "1", "9", '"a,b"')))
def test_csv_long_rows_are_refused_wherever_they_are(tmp_path_factory, kinds, chunk, block, extra):
    """Any mix of rows pandas reads (spaces, quotes, trailing commas, comment and blank lines)
    with or without rows one field longer than the header: the events of the rows, or the error
    naming the first long row's line, for any chunk and scan block."""
    from neuromap.events.io import _csv_pandas

    lines, want, first_long = ["# sensor_size=64,48", "t,x,y,p"], [], None
    for i, kind in enumerate(kinds):
        t, x, y, p = 10 * i, i % 64, (3 * i) % 48, i % 2
        row = {"plain": f"{t},{x},{y},{p}", "trail": f"{t},{x},{y},{p},", "spaced": f"{t}, {x}, {y}, {p}",
               "quoted": f'"{t}",{x},"{y}",{p}', "comment": "# a note, with, commas", "blank": "",
               "long": f"{t},{x},{y},{p},{extra}"}[kind]
        lines.append(row)
        if kind == "long" and first_long is None:
            first_long = len(lines)
        if kind not in ("comment", "blank", "long"):
            want.append((t, x, y, p))
    c = tmp_path_factory.mktemp("csvlong") / "r.csv"
    c.write_text("\n".join(lines) + "\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_csv_pandas, "SCAN_BLOCK", block)
        if first_long is not None:
            with pytest.raises(UserError, match=rf"Expected 4 fields in line {first_long}, saw 5"):
                list(io.iter_chunks(c, chunk_events=chunk, allow_empty=True))
            return
        got = [tuple(int(v) for v in e) for ch in io.iter_chunks(c, chunk_events=chunk, allow_empty=True) for e in ch]
    assert got == want


@pytest.mark.parametrize("chunk", (1, 1000))
def test_csv_trailing_comma_is_no_field(tmp_path, chunk):
    plain, comma = tmp_path / "plain.csv", tmp_path / "comma.csv"
    plain.write_text("# sensor_size=64,48\nt,x,y,p\n5,6,7,1\n10,11,12,0\n")
    comma.write_text("# sensor_size=64,48\nt,x,y,p\n5,6,7,1,\n10,11,12,0,\n")
    np.testing.assert_array_equal(np.concatenate(list(io.iter_chunks(comma, chunk_events=chunk))),
                                  np.concatenate(list(io.iter_chunks(plain, chunk_events=chunk))))


def _npz(tmp_path, name, t, x, y, p, sensor=SENSOR, **extra):
    f = tmp_path / name
    np.savez(f, t=np.asarray(t), x=np.asarray(x), y=np.asarray(y), p=np.asarray(p), sensor_size=sensor, **extra)
    return f


def test_compressed_npz_inflated_in_threads_reads_the_same_and_fails_the_same(tmp_path, monkeypatch):
    """Compressed members inflated side by side in threads, one chunk ahead: same events, and a
    damaged member still ends in one UserError (also when the stream is abandoned half-way)."""
    monkeypatch.setattr(npz, "PARALLEL_BYTES", 0)
    ev = _events(5000, t_max=10_000_000)
    p = _write(tmp_path, Recording(ev, SENSOR, None), ".npz")
    np.testing.assert_array_equal(np.concatenate(list(io.iter_chunks(p, 700))), ev)
    it = io.iter_chunks(p, 700)
    next(it)
    it.close()                                           # the thread still reading ahead is waited for
    data = bytearray(p.read_bytes())
    i = data.index(b"t.npy") + 400                       # inside t's deflate stream
    data[i] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    msg = _err(io.read_recording, bad)
    assert msg.startswith(str(bad)) and msg.count("\n") == 0


def test_stored_npz_pages_faulted_in_ahead_cover_each_column_once(tmp_path, monkeypatch):
    """Stored npz: a thread faults in the next chunk's pages of every column; the ranges it asks
    for cover each member's data exactly, the events are the same, a kernel that refuses
    MADV_POPULATE_READ gets MADV_WILLNEED instead, and an abandoned read leaves no thread."""
    import threading

    from neuromap import machine

    ev = _events(5000, t_max=10_000_000)
    p = _npz(tmp_path, "s.npz", ev["t"], ev["x"], ev["y"], ev["p"])
    asked = []
    real = machine.advise

    def spy(addr, nbytes, advice):
        asked.append((addr, nbytes, advice))
        return advice != machine.MADV_POPULATE_READ and real(addr, nbytes, advice)

    monkeypatch.setattr(machine, "advise", spy)
    np.testing.assert_array_equal(np.concatenate(list(io.iter_chunks(p, 700))), ev)
    willneed = sorted((a, n) for a, n, adv in asked if adv == machine.MADV_WILLNEED)
    assert len(willneed) == 4 * 8 and len(asked) == 2 * len(willneed)     # 8 chunks of 4 columns
    base = min(a for a, _ in willneed)
    spans = {}
    for a, n in willneed:                                   # contiguous runs: one per column
        for start, end in list(spans.items()):
            if end == a:
                spans[start] = a + n
                break
        else:
            spans[a] = a + n
    sizes = sorted(e - s for s, e in spans.items())
    assert sizes == sorted(ev.size * ev.dtype[f].itemsize for f in "txyp")
    assert all(0 < s - base < p.stat().st_size for s in spans if s != base)
    it = io.iter_chunks(p, 700)
    next(it)
    it.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("neuromap-npz")]


def _csv(tmp_path, name, t, x, y, p, sensor=SENSOR):
    f = tmp_path / name
    rows = "".join(f"{a},{b},{c},{d}\n" for a, b, c, d in zip(t, x, y, p))
    f.write_text(f"# sensor_size={sensor[0]},{sensor[1]}\nt,x,y,p\n{rows}")
    return f


def _h5(tmp_path, name, t, x, y, p, sensor=SENSOR):
    f = tmp_path / name
    with h5py.File(f, "w") as h:
        for k, v in zip("txyp", (t, x, y, p)):
            h[f"events/{k}"] = np.asarray(v, dtype=np.int64)
        h["events"].attrs["sensor_size"] = list(sensor)
    return f


MAKERS = {"npz": _npz, "csv": _csv, "h5": _h5}


@pytest.mark.parametrize("kind", MAKERS)
def test_coordinates_outside_sensor(tmp_path, kind, capsys):
    f = MAKERS[kind](tmp_path, f"o.{kind}", [1, 2, 3], [1, 64, 2], [1, 1, 1], [0, 1, 0])
    assert "event 1 at (x=64, y=1) is outside the 64x48 sensor" in _err(io.read_recording, f)
    # info on npz/HDF5 reads headers and the first/last events only; --check reads them all
    rc, _, err = _cli(capsys, "info", str(f), "--check")
    assert rc == 2 and "outside" in err and err.count("\n") == 1


def test_coordinates_outside_sensor_in_native_formats(tmp_path):
    big = Recording(make_events([1, 2, 3], [1, 60, 2], [1, 40, 1], [0, 1, 0]), (64, 48), None)
    for ext in (".dat", ".raw"):
        p = _write(tmp_path, big, ext)
        data = p.read_bytes().replace(b"64x48", b"32x48").replace(b"width=64", b"width=32") \
            .replace(b"% Width 64", b"% Width 32")
        p.write_bytes(data)
        assert "outside the 32x48 sensor" in _err(io.read_recording, p)
    import dv_processing as dv

    a = tmp_path / "o.aedat4"
    w = dv.io.MonoCameraWriter(str(a), dv.io.MonoCameraWriter.EventOnlyConfig("x", (32, 48)))
    s = dv.EventStore()
    s.push_back(1, 1, 1, True)
    s.push_back(2, 60, 40, False)
    w.writeEvents(s)
    del w
    assert "event 1 at (x=60, y=40) is outside the 32x48 sensor" in _err(io.read_recording, a)


@pytest.mark.parametrize("kind", MAKERS)
def test_negative_timestamps(tmp_path, kind, capsys):
    f = MAKERS[kind](tmp_path, f"neg.{kind}", [-5, 2, 3], [1, 2, 2], [1, 1, 1], [0, 1, 0])
    assert "negative timestamp -5 us" in _err(io.read_recording, f)
    rc, _, err = _cli(capsys, "info", str(f))
    assert rc == 2 and "negative" in err


@pytest.mark.parametrize("kind", MAKERS)
def test_unsorted_timestamps_refused(tmp_path, kind, capsys):
    f = MAKERS[kind](tmp_path, f"u.{kind}", [1, 9, 4, 12], [1, 2, 2, 3], [1, 1, 1, 1], [0, 1, 0, 1])
    assert "timestamps decrease at event 2 (9 -> 4 us)" in _err(io.read_recording, f)
    assert "decrease" in _err(io.iter_chunks, f, 2)   # across a chunk boundary too
    assert "decrease" in _err(io.iter_chunks, f, 3)


def test_unsorted_native_files_refused(tmp_path):
    from expelliarmus import Wizard

    ev = np.zeros(4, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")])
    ev["t"] = [100, 5000, 300, 6000]
    for enc, name, hdr, needle in (("dat", "u.dat", b"% Version 2\n% Width 64\n% Height 48\n", "not time-sorted"),
                                   ("evt2", "u.raw", b"% evt 2.0\n% geometry 64x48\n% end\n", "decrease")):
        tmp = tmp_path / ("tmp_" + name)
        Wizard(encoding=enc).save(tmp, ev)
        data = tmp.read_bytes()
        _, body, _ = prophesee._header_lines(data, stop_at_end=False)
        (tmp_path / name).write_bytes(hdr + data[body:])
        assert needle in _err(io.read_recording, tmp_path / name)


def test_bad_polarity_sensor_and_duration(tmp_path):
    assert "polarity" in _err(io.read_recording, _npz(tmp_path, "p.npz", [1, 2], [1, 2], [1, 2], [0, 2]))
    assert "not a valid sensor" in _err(io.read_recording, _npz(tmp_path, "s.npz", [1], [1], [1], [0], sensor=[0, 5]))
    f = _npz(tmp_path, "d.npz", [1, 50], [1, 2], [1, 2], [0, 1], duration_us=10)
    assert "ends before the last event" in _err(io.read_recording, f)
    assert "ends before the last event" in _err(io.probe, f)
    h = tmp_path / "g.hdf5"
    with h5py.File(h, "w") as hf:
        hf["CD/events"] = np.zeros(1, hdf5.METAVISION_DTYPE)
        hf.attrs["geometry"] = "wide"
    assert "geometry must be" in _err(io.read_recording, h)


def test_prophesee_header_problems(tmp_path, rec):
    r = tmp_path / "h.raw"
    r.write_bytes(b"% evt 2.0\n% geometry 64x48")           # header line without newline: the hang case
    assert "truncated header" in _err(io.read_recording, r)
    r.write_bytes(b"% evt 2.1\n% end\n" + b"\x00" * 8)
    assert "EVT 2.0 and EVT 3.0" in _err(io.read_recording, r)
    r.write_bytes(b"% evt 2.0\n% end\n" + b"\x00" * 7)
    assert "whole number of 4-byte words" in _err(io.read_recording, r)
    r.write_bytes(b"% date today\n% end\n" + b"\x00" * 8)   # no encoding line: looks like DAT
    assert "looks like dat" in _err(io.read_recording, r)
    d = tmp_path / "h.dat"
    d.write_bytes(b"% Version 2\n% Width 64\n% Height 48\n\x00\x10" + b"\x00" * 16)
    assert "size 16 is not supported" in _err(io.read_recording, d)
    d.write_bytes(b"% Version 2\n% Width 64\n% Height 48\n\x00\x08" + b"\x00" * 12)
    assert "whole number of 8-byte events" in _err(io.read_recording, d)


def test_evt2_unknown_event_type_is_not_silently_truncated(tmp_path, rec):
    p = _write(tmp_path, rec, ".raw")
    data = bytearray(p.read_bytes())
    _, body, _ = prophesee._header_lines(bytes(data), stop_at_end=True)
    data[body + 403] = 0x70     # top nibble 0x7: no such EVT2 event type
    p.write_bytes(bytes(data))
    assert "stopped before the end of the file" in _err(io.read_recording, p)


def test_hdf5_with_unavailable_filter_says_which(tmp_path):
    """Metavision's own HDF5 files compress CD/events with their ECF filter (0x8ECF). Make one by
    writing an LZF-compressed table and renaming the filter in the pipeline message to ECF (and
    mandatory), which this HDF5 build cannot decode."""
    p = tmp_path / "ecf.hdf5"
    with h5py.File(p, "w") as f:
        f.attrs["geometry"] = "64x48"
        f.create_dataset("CD/events", data=np.zeros(4, hdf5.METAVISION_DTYPE), chunks=(4,), compression="lzf")
    data = p.read_bytes()
    lzf = b"\x00\x7d\x08\x00\x01\x00\x03\x00lzf"          # id 32000, name length 8, optional, 3 values
    assert data.count(lzf) == 1
    p.write_bytes(data.replace(lzf, struct.pack("<HHHH", hdf5.ECF_FILTER, 8, 0, 3) + b"lzf"))
    assert "ECF codec" in _err(io.read_recording, p)
    assert "ECF codec" in _err(io.probe, p)


def test_aedat4_without_event_stream(tmp_path):
    import dv_processing as dv

    p = tmp_path / "frames.aedat4"
    w = dv.io.MonoCameraWriter(str(p), dv.io.MonoCameraWriter.FrameOnlyConfig("cam", (32, 24)))
    del w
    assert "no event stream" in _err(io.read_recording, p)


# ------------------------------------------------------------------------------ the sandbox
@pytest.fixture
def short_timeout(monkeypatch):
    monkeypatch.setattr(_sandbox, "TIMEOUT_S", 2.0)


@pytest.mark.parametrize("kind,needle", [("selftest-abort", "crashed"), ("selftest-hang", "no progress for 2 s"),
                                         ("selftest-panic", "PanicException")])
def test_sandbox_survives_abort_hang_and_panic(tmp_path, short_timeout, kind, needle):
    msg = _err(lambda: list(_sandbox.stream(kind, tmp_path / "x", 100, source="SRC", label="TEST")))
    assert msg.startswith("SRC: ") and needle in msg
    items = list(_sandbox.stream("selftest-ok", tmp_path / "x", 100, source="SRC", label="TEST"))
    assert items[0] == {"hello": True} and items[1]["t"].tolist() == [0, 1, 2, 3, 4]


def test_sandbox_reuses_workers_and_replaces_abandoned_ones(tmp_path, rec):
    ev = _events(3000)
    p = _write(tmp_path, Recording(ev, SENSOR, None), ".dat")
    io.read_recording(p)
    n0 = _sandbox.started
    for _ in range(5):
        io.read_recording(p)
    assert _sandbox.started == n0                  # same worker, five files
    it = io.iter_chunks(p, chunk_events=100)
    next(it)
    it.close()                                      # abandoned before the decoder finished...
    np.testing.assert_array_equal(io.read_recording(p).events, ev)


def test_reader_code_changed_under_a_running_process_is_refused(tmp_path, monkeypatch):
    """Readers imported after their sources changed on disk would mix old and new code (the cause
    of an intermittent "'tuple' object has no attribute 'dtype'" while code was updated under a
    running sweep): the registry and the decoder zygote refuse with one clear message instead."""
    monkeypatch.setattr(io, "_loaded", False)
    monkeypatch.setattr(io, "CODE_FINGERPRINT", "0" * 16)
    with pytest.raises(io.CodeChangedError, match="changed on disk while this process was running"):
        io.format_for("x.h5")
    monkeypatch.undo()
    z = _sandbox._Zygote(expected="0" * 16)
    try:
        with pytest.raises(io.CodeChangedError, match="changed on disk"):
            z.fork_worker()
    finally:
        z.close()
    assert io.code_fingerprint() == io.CODE_FINGERPRINT     # unchanged here: no false alarm
    assert len(io.read_recording(_write(tmp_path, Recording(_events(50), SENSOR, None), ".h5"))) == 50


def _aborting_aedat4(path):
    """An AEDAT4 file written by dv-processing, with one header byte changed so that aedat 2.3.0
    aborts the interpreter on it (SIGABRT; found by fuzzing: byte 229 -> 249)."""
    import dv_processing as dv

    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 100_000, 300))
    x, y, p = rng.integers(0, 64, 300), rng.integers(0, 48, 300), rng.integers(0, 2, 300)
    w = dv.io.MonoCameraWriter(str(path), dv.io.MonoCameraWriter.EventOnlyConfig("dvs", (64, 48)))
    s = dv.EventStore()
    for a, b, c, d in zip(t.tolist(), x.tolist(), y.tolist(), p.tolist()):
        s.push_back(a, b, c, d == 1)
    w.writeEvents(s)
    del w
    good = path.read_bytes()
    data = bytearray(good)
    data[229] = 249
    path.write_bytes(bytes(data))
    return good


def test_aedat_abort_on_damaged_header_is_a_user_error(tmp_path, capsys):
    bad = tmp_path / "bad.aedat4"
    good = _aborting_aedat4(bad)
    msg = _err(io.read_recording, bad)
    assert str(bad) in msg and "crashed" in msg        # the decoder process died, neuromap did not
    rc, out, err = _cli(capsys, "info", str(bad))
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    ok = tmp_path / "good.aedat4"
    ok.write_bytes(good)
    assert len(io.read_recording(ok)) == 300           # a fresh worker took over


def test_cli_info_in_a_real_process_on_a_crashing_file(tmp_path):
    p = tmp_path / "crash.aedat4"
    _aborting_aedat4(p)
    r = subprocess.run([sys.executable, "-m", "neuromap.cli", "info", str(p)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1 and "crashed" in r.stderr, r.stderr


# ----------------------------------------------------------------------------- neuromap info
@pytest.mark.parametrize("ext", (".npz", ".aedat4", ".raw"))
def test_cli_info_prints_format_sensor_duration_count_rate(tmp_path, rec, ext, capsys):
    p = _write(tmp_path, rec, ext)
    rc, out, err = _cli(capsys, "info", str(p))
    assert rc == 0 and err == ""
    assert "sensor      64x48" in out and "duration    2.5 s" in out and "events      500" in out
    assert "rate        200 events/s" in out and f"format      {io.format_for(p).name}" in out
    rc, out, _ = _cli(capsys, "info", str(p), "--json")
    import json

    assert json.loads(out)["n_events"] == 500


def test_cli_info_zero_events(tmp_path, capsys):
    p = _write(tmp_path, Recording(np.empty(0, EVENT_DTYPE), SENSOR, 1000), ".h5")
    rc, out, err = _cli(capsys, "info", str(p))
    assert rc == 2 and "no events" in err and out == ""


@pytest.mark.parametrize("ext,old,new", [
    (".aedat4", b'"neuromapEvents" type="string">500<', b'"neuromapEvents" type="string">501<'),
    (".dat", b"% neuromap_events 500\n", b"% neuromap_events 501\n"),
    (".raw", b"% neuromap_events 500\n", b"% neuromap_events 501\n"),
    (".csv", b" events=500\n", b" events=501\n"),
])
def test_stored_event_count_catches_a_cut_at_a_record_boundary(tmp_path, rec, ext, old, new):
    p = _write(tmp_path, rec, ext)
    data = p.read_bytes()
    assert data.count(old) == 1
    p.write_bytes(data.replace(old, new))
    assert "holds 500 events but its header says 501: the file is truncated" in _err(io.read_recording, p)


def test_two_sandboxed_streams_at_once(tmp_path):
    a = Recording(_events(3000, seed=1), SENSOR, None)
    b = Recording(_events(2000, seed=2), SENSOR, None)
    pa, pb = _write(tmp_path, a, ".dat"), _write(tmp_path, b, ".aedat4")
    got_a, got_b = [], []
    for ca, cb in zip(io.iter_chunks(pa, 500), io.iter_chunks(pb, 500)):
        got_a.append(ca)
        got_b.append(cb)
    np.testing.assert_array_equal(np.concatenate(got_b), b.events)
    np.testing.assert_array_equal(np.concatenate(got_a), a.events[:2000])   # zip stopped at b's end


def test_pack_kernel_takes_bool_polarity(monkeypatch):
    """aedat's records carry polarity as a bool: they are packed by the one-pass kernel (the numpy
    fallback cost AEDAT4 reading 3x the kernel's time)."""
    from neuromap.events.io import _pack_checked

    n = 1000
    cols = (np.arange(n, dtype=np.uint64), (np.arange(n) % 64).astype(np.uint16),
            (np.arange(n) % 48).astype(np.uint16), (np.arange(n) % 3 == 0))

    def no_fallback(*a, **k):
        raise AssertionError("the numpy fallback was used")

    monkeypatch.setattr(io, "to_events", no_fallback)
    out = _pack_checked(cols, 0, None, 64, 48, "f", None, 0)
    assert out.dtype == EVENT_DTYPE and out["t"].tolist() == list(range(n))
    assert out["p"].tolist() == cols[3].astype(int).tolist() and out["y"].tolist() == cols[2].tolist()


def test_large_chunk_validation_same_as_small(tmp_path):
    """Chunks of 65,536 events or more are checked by a one-pass kernel: same refusals."""
    n = 70_000
    ev = _events(n, t_max=10_000_000)
    for field, i, value, needle in (("t", 50_000, 0, "decrease at event 50000"), ("x", 60_001, 64, "event 60001"),
                                    ("p", 12, 3, "polarity"), ("t", 0, -1, "negative")):
        bad = ev.copy()
        bad[field][i] = value
        f = _npz(tmp_path, "big.npz", bad["t"], bad["x"], bad["y"], bad["p"])
        assert needle in _err(io.read_recording, f)
        assert needle in _err(io.iter_chunks, f, 65_536)
    assert len(io.read_recording(_npz(tmp_path, "ok.npz", ev["t"], ev["x"], ev["y"], ev["p"]))) == n


def test_chunk_kernel_agrees_with_numpy_checks(monkeypatch):
    from neuromap.events.io import _check_chunk

    rng = np.random.default_rng(5)
    base = _events(70_000, t_max=10_000_000)
    cases = [("ok", None), ("t", -5), ("t", "down"), ("x", 64), ("y", 48), ("p", 2), ("gap", None)]

    def outcome(ev, last_t, gap):
        try:
            _check_chunk(ev, 0, last_t, 64, 48, "f", gap)
            return "ok"
        except UserError as exc:
            return str(exc)

    for field, value in cases:
        for last_t in (None, 0, int(base["t"][0]) + 1):
            ev = base.copy()
            i = int(rng.integers(1, ev.size))
            if field == "t" and value == "down":
                ev["t"][i] = ev["t"][i - 1] - 1 if ev["t"][i - 1] > 0 else 0
            elif field == "gap":
                ev["t"][i:] += 2 ** 31
            elif field != "ok":
                ev[field][i] = value
            for gap in (None, 2 ** 31):
                fast = outcome(ev, last_t, gap)
                monkeypatch.setattr(io, "_CHUNK_OK", [None])
                slow = outcome(ev, last_t, gap)
                monkeypatch.undo()
                assert fast == slow, (field, last_t, gap)
    assert io._chunk_kernel() is not None   # numba is a dependency: the kernel was really used


def test_hdf5_damage_that_hangs_libhdf5_is_a_user_error(tmp_path, short_timeout):
    """Found by fuzzing: shifting three bytes of this small Metavision-layout file makes HDF5
    2.0.0 (bundled with h5py 3.16) loop forever in its attribute code, holding the GIL. HDF5 is
    therefore read in the sandboxed decoder process, whose stall timeout makes it a UserError."""
    import h5py

    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 20_000, 40))
    ev = make_events(t, rng.integers(0, 64, 40), rng.integers(0, 48, 40), rng.integers(0, 2, 40))
    good = tmp_path / "good.hdf5"
    hdf5.write(Recording(ev, SENSOR, 25_000), good, layout="metavision")
    a = good.read_bytes()
    bad = tmp_path / "bad.hdf5"
    bad.write_bytes(a[:2117] + b"\x01" + a[2117:2120] + a[2121:])
    msg = _err(io.read_recording, bad)
    if h5py.version.hdf5_version == "2.0.0" and len(a) == 9688:
        assert "no progress for 2 s" in msg
    np.testing.assert_array_equal(io.read_recording(good).events, ev)


# ------------------------------------------------------------------ camera geometry, time origin
#: Header lines as the cameras write them (the two public Prophesee samples of issue 13: an EVT2
#: file from a Gen3 VGA camera on its FX3 board, an EVT3 file from a Gen4.1 EVK3), without any
#: geometry line: only the plugin name says which sensor it is.
GEN3_EVT2_HEADER = (b"% date 2020-09-04 12:37:48\n% evt 2.0\n% firmware_version 3.3.0\n% integrator_name Prophesee\n"
                    b"% plugin_name hal_plugin_gen3_fx3\n% serial_number 00001066\n% system_ID 28\n% end\n")
GEN41_EVT3_HEADER = (b"% camera_integrator_name Prophesee\n% date 2021-03-24 15:04:31\n% evt 3.0\n"
                     b"% generation 4.1\n% integrator_name Prophesee\n% plugin_integrator_name Prophesee\n"
                     b"% plugin_name hal_plugin_gen41_evk3\n% serial_number 00ca0009\n% system_ID 48\n% end\n")
#: newer Metavision files state it outright
EVT3_FORMAT_HEADER = b"% camera_integrator_name Prophesee\n% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n"


def _camera_events(n, W, H, t0, span, seed=3):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(t0, t0 + span, n))
    # keep the events away from the sensor's edges, so the data alone could not tell its size
    return make_events(t, rng.integers(0, W // 2, n), rng.integers(0, H // 2, n), rng.integers(0, 2, n))


def test_gen3_evt2_file_reports_the_cameras_sensor(tmp_path):
    ev = _camera_events(3000, 640, 480, 0, 2_000_000)
    tmp = _write(tmp_path, Recording(ev, (640, 480), None), ".raw")
    data = tmp.read_bytes()
    body = prophesee._header_lines(data, stop_at_end=True)[1]
    p = tmp_path / "gen3.raw"
    p.write_bytes(GEN3_EVT2_HEADER + data[body:])
    info = io.probe(p)
    assert info["sensor_size"] == (640, 480) and info["sensor_source"] == "file"
    assert "Gen3 VGA" in info["sensor_note"] and info["n_events"] == 3000
    np.testing.assert_array_equal(io.read_recording(p).events, ev)


def test_gen41_evt3_file_reports_the_cameras_sensor_and_its_span(tmp_path, capsys):
    # like the public sample: events over 8.8 ms starting 11.7 s after the camera's t = 0
    ev = _camera_events(5000, 1280, 720, 11_700_000, 8_800)
    p = tmp_path / "gen41.raw"
    p.write_bytes(GEN41_EVT3_HEADER + _evt3_words(ev["t"], ev["x"], ev["y"], ev["p"]))
    info = io.probe(p)
    assert info["sensor_size"] == (1280, 720) and "Gen4.1 HD" in info["sensor_note"]
    assert info["duration_s"] > 11.7 and info["span_s"] < 0.0089
    assert info["span_rate_hz"] == pytest.approx(5000 / (info["span_s"]), rel=1e-9) and info["span_rate_hz"] > 5e5
    from neuromap.cli import main

    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "1280x720 (Gen4.1 HD, named by the header)" in out and "events span 0.00" in out
    # --t0 first: frames from the first event
    first = io.probe(p, t0="first")
    assert first["t_first"] == 0 and first["t_origin_us"] == int(ev["t"][0]) and first["duration_s"] < 0.0089
    q = tmp_path / "fmt.raw"
    q.write_bytes(EVT3_FORMAT_HEADER + _evt3_words(ev["t"], ev["x"], ev["y"], ev["p"]))
    assert io.probe(q)["sensor_size"] == (1280, 720)


def test_t0_first_frames_from_the_first_event(tmp_path):
    from neuromap.frames.binning import iter_frames

    ev = make_events([5_000_000, 5_000_010, 5_050_000], [1, 2, 3], [1, 2, 3], [1, 0, 1])
    p = _write(tmp_path, Recording(ev, SENSOR, None), ".npz")
    zero = list(iter_frames(io.iter_chunks(p), SENSOR))
    first = list(iter_frames(io.iter_chunks(p, t0="first"), SENSOR))
    assert len(zero) == 127 and len(first) == 2 and first[0][1, 1] and first[1][3, 3]
    with io.read_options(t0="first"):
        assert io.read_recording(p).events["t"][0] == 0
    with pytest.raises(UserError, match="--t0"):
        io.probe(p, t0="last")


def test_sensor_override_and_camera_tables():
    from neuromap.events.io import cameras

    assert io.parse_sensor("346x260") == (346, 260)
    with pytest.raises(UserError, match="WIDTHxHEIGHT"):
        io.parse_sensor("big")
    assert cameras.from_prophesee_header(["plugin_name hal_plugin_imx636_evk4"])[1] == (1280, 720)
    assert cameras.from_inivation_name("DVXplorer_DXA00093")[1] == (640, 480)
    assert cameras.from_inivation_name("DAVIS346_00000499")[1] == (346, 260)
    assert cameras.smallest_holding(300, 250) == ("DAVIS346", (346, 260))
    assert cameras.smallest_holding(5000, 10) == (None, (5000, 10))
    for name, (w, h, source) in cameras.SENSORS.items():
        assert w > 0 and h > 0 and len(source) > 10, name
    assert set(cameras.PLUGINS.values()) <= set(cameras.SENSORS)


CSV_VARIANTS = {
    "plain": "t,x,y,p\n1,2,3,1\n5,6,7,0\n9,10,11,1\n",
    "crlf": "t,x,y,p\r\n1,2,3,1\r\n5,6,7,0\r\n",
    "no final newline": "t,x,y,p\n1,2,3,1\n5,6,7,0",
    "polarity -1": "t,x,y,p\n1,2,3,-1\n5,6,7,1\n",
    "leading zeros": "t,x,y,p\n0001,002,03,1\n",
    "bad row mid-file": "t,x,y,p\n1,2,3,1\n5,abc,7,0\n9,10,11,1\n",
    "space after comma": "t,x,y,p\n1,2,3,1\n5, 6,7,0\n9,10,11,1\n",
    "blank line": "t,x,y,p\n1,2,3,1\n\n5,6,7,0\n",
    "float": "t,x,y,p\n1,2,3,1\n5.5,6,7,0\n",
    "empty value": "t,x,y,p\n1,2,3,1\n5,,7,0\n",
    "x too large for uint16": "t,x,y,p\n1,2,3,1\n5,70000,7,0\n",
    "x outside the sensor": "t,x,y,p\n1,2,3,1\n5,64,7,0\n",
    "polarity 2": "t,x,y,p\n1,2,3,1\n5,6,7,2\n",
    "polarity -0": "t,x,y,p\n1,2,3,1\n5,6,7,-0\n",
    "timestamp of 19 digits": "t,x,y,p\n1,2,3,1\n1234567890123456789,6,7,0\n",
    "timestamp past int64": "t,x,y,p\n1,2,3,1\n99999999999999999999,6,7,0\n",
    "negative timestamp": "t,x,y,p\n1,2,3,1\n-5,6,7,0\n",
    "decreasing": "t,x,y,p\n5,2,3,1\n1,6,7,0\n",
    "plus sign": "t,x,y,p\n1,2,3,+1\n",
    "other column order": "x,t,p,y\n2,1,1,3\n6,5,0,7\n",
    "extra column": "t,x,y,p,q\n1,2,3,1,8\n5,6,7,0,9\n",
    "comment later": "t,x,y,p\n1,2,3,1\n# a note\n5,6,7,0\n",
    "lone carriage return at the end": "t,x,y,p\n1,2,3,1\n5,6,7,0\r",
    "too many fields": "t,x,y,p\n1,2,3,1\n5,6,7,0,4\n",
    "header only": "t,x,y,p\n",
    "tab": "t,x,y,p\n1,2,3,1\t\n",
}


@pytest.mark.parametrize("case", CSV_VARIANTS)
@pytest.mark.parametrize("meta", ("", "# sensor_size=64,48\n"))
def test_csv_numba_parser_reads_what_the_other_readers_read(tmp_path, monkeypatch, case, meta):
    """The numba parser of neuromap's own CSV rows hands over to pyarrow (then pandas) at the
    first row it does not read: the same events, or the same error, as without it; chunks of
    every size, block ends anywhere (a 7-byte block cuts rows everywhere)."""
    from neuromap.events.io import csv as nm_csv

    p = tmp_path / "v.csv"
    p.write_text(meta + CSV_VARIANTS[case], newline="")

    def read(chunk):
        try:
            return np.concatenate(list(io.iter_chunks(p, chunk, sensor=SENSOR, allow_empty=True)) or
                                  [np.empty(0, EVENT_DTYPE)])
        except UserError as exc:
            return str(exc)

    fast = {c: read(c) for c in (1, 2, 1000)}
    monkeypatch.setattr(nm_csv, "FAST_BLOCK", 7)
    fast[-1000] = read(1000)
    calls = []

    def bypassed(*args):      # the numba parser reading nothing: pyarrow and pandas read it all
        calls.append(args)
        return False
        yield

    monkeypatch.setattr(nm_csv, "_fast_chunks", bypassed)
    slow = {c: read(abs(c)) for c in fast}
    assert calls, "the numba parser was not bypassed"

    def same(msg):   # pandas names the rows it was given, make_events the values it was given
        return re.sub(r"found \[.*\]", "found", re.sub(r"rows \d+\.\.", "rows ", msg))

    for c, got in fast.items():
        if isinstance(slow[c], str):
            assert isinstance(got, str) and same(got) == same(slow[c]), c
        else:
            np.testing.assert_array_equal(got, slow[c])


def test_csv_numba_parser_is_used_for_neuromaps_own_files(tmp_path, monkeypatch):
    """neuromap's CSV files are read by the numba parser alone (pyarrow and pandas untouched)."""
    from neuromap.events.io import csv as nm_csv

    ev = _events(30_000, t_max=10_000_000)
    p = _write(tmp_path, Recording(ev, SENSOR, None), ".csv")

    def boom(*a, **kw):
        raise AssertionError("fell back")
        yield

    monkeypatch.setattr(nm_csv, "_arrow_chunks", boom)
    monkeypatch.setattr(nm_csv, "_pandas_chunks", boom)
    monkeypatch.setattr(nm_csv, "FAST_BLOCK", 4099)
    chunks = list(io.iter_chunks(p, 7000))
    assert [c.size for c in chunks] == [7000] * 4 + [2000]
    np.testing.assert_array_equal(np.concatenate(chunks), ev)


@pytest.mark.parametrize("ext", (".dat", ".csv", ".h5"))
def test_output_chunks_are_reused_only_when_nobody_holds_them(tmp_path, ext):
    """ChunkPool: a consumer that drops each chunk gets the same few buffers back (no fresh
    pages per chunk); one that keeps chunks, or only views of a field, keeps what it was given."""
    ev = _events(20_000, t_max=10_000_000)
    p = _write(tmp_path, Recording(ev, SENSOR, None), ext)
    seen = set()
    for c in io.iter_chunks(p, 1000):
        seen.add(c.__array_interface__["data"][0])
    assert len(seen) <= io.ChunkPool.KEEP
    kept = list(io.iter_chunks(p, 1000))
    np.testing.assert_array_equal(np.concatenate(kept), ev)
    assert len({c.__array_interface__["data"][0] for c in kept}) == len(kept)
    views = [c["t"] for c in io.iter_chunks(p, 1000)]       # views hold their chunk
    np.testing.assert_array_equal(np.concatenate(views), ev["t"])


# ------------------------------------------------------------------ DAT / EVT2 files as expelliarmus writes them
def _native(tmp_path, enc: str, ev: np.ndarray, name: str, sensor=SENSOR) -> "Path":
    """``ev`` (any t, x, y, p values, expelliarmus' record) saved by expelliarmus as DAT or EVT2
    with a header that gives ``sensor``."""
    from expelliarmus import Wizard

    tmp = tmp_path / f"tmp_{name}"
    Wizard(encoding=enc).save(tmp, ev)
    data = tmp.read_bytes()
    _, body, _ = prophesee._header_lines(data, stop_at_end=False)
    W, H = sensor
    hdr = (f"% Version 2\n% Width {W}\n% Height {H}\n" if enc == "dat"
           else f"% evt 2.0\n% geometry {W}x{H}\n% end\n").encode()
    out = tmp_path / name
    out.write_bytes(hdr + data[body:])
    return out


def _expelliarmus(p, enc: str) -> np.ndarray:
    """expelliarmus' events of the Prophesee file ``p`` (``enc`` "dat" or "evt2") as EVENT_DTYPE."""
    from expelliarmus import Wizard

    parts = list(Wizard(encoding=enc, fpath=p, chunk_size=1 << 16).read_chunk())
    out = np.zeros(sum(len(a) for a in parts), EVENT_DTYPE)
    k = 0
    for a in parts:
        for f in "txyp":
            out[f][k:k + len(a)] = a[f]
        k += len(a)
    return out


def _records(ev: np.ndarray) -> np.ndarray:
    out = np.zeros(ev.size, np.dtype([("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")], align=True))
    for f in "txyp":
        out[f] = ev[f]
    return out


@pytest.mark.parametrize("enc,ext", (("dat", ".dat"), ("evt2", ".raw")))
def test_kernel_checked_chunks_are_refused_as_the_packed_ones_are(tmp_path, monkeypatch, enc, ext):
    """A full batch that fails the kernel's check (DAT, EVT2: neuromap's own decoders) goes down
    the packing path, which names the event: the same messages with and without the check."""
    ev = _records(_events(4000, t_max=1_000_000))
    cases = [("x", 2500, 64, "event 2500 at (x=64"), ("y", 3999, 48, "outside the 64x48 sensor"),
             ("t", 1200, 5, "not time-sorted" if enc == "dat" else "decrease at event 1200"),
             ("x", 1999, -3, "event 1999 at")]       # (14 or 11 bits in the file: 16381 or 2045)
    if enc == "dat":                                   # (EVT2 has no encoding for p = 2)
        cases.append(("p", 3001, 2, "event 3001 has polarity 2 (expected 0 or 1)"))
    for field, i, value, needle in cases:
        bad = ev.copy()
        bad[field][i] = value
        f = _native(tmp_path, enc, bad, f"bad_{field}_{i}{ext}")
        got = _err(io.iter_chunks, f, 1000)
        with monkeypatch.context() as m:
            m.setattr(io, "check_in_place", lambda *a, **k: False)
            assert _err(io.iter_chunks, f, 1000) == got
        assert needle in got, (field, got)
    good = _native(tmp_path, enc, ev, f"good{ext}")
    chunks = list(io.iter_chunks(good, 1000, t0="first"))       # the shift is taken off in place
    np.testing.assert_array_equal(np.concatenate(chunks)["t"], ev["t"] - ev["t"][0])


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_in_place_check_agrees_with_the_packing_kernel(data):
    """The in-place check (`check_in_place`, max-reductions over two uint64 words an event) accepts a
    batch exactly when the packing path would accept it unchanged: every p 0 or 1, every
    timestamp within 2**40 us of the origin, the rest as `_pack_checked` checks it."""
    from neuromap.events.io import MAX_SPAN_US, _pack_checked
    from neuromap.events.io._lend import check_in_place

    n = data.draw(st.integers(1, 40))
    W = data.draw(st.integers(1, 70))
    H = data.draw(st.integers(1, 70))
    rows = np.zeros(n, np.dtype([("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")], align=True))
    big = st.sampled_from([0, 1, 5, 2 ** 40 - 1, 2 ** 40, 2 ** 62, 2 ** 63 - 1, -1, -(2 ** 63)])
    steps = data.draw(st.lists(st.one_of(st.integers(-3, 50), big), min_size=n, max_size=n))
    t = []
    acc = data.draw(st.one_of(st.integers(0, 100), big))
    for s_ in steps:
        acc = (acc + s_ + 2 ** 63) % 2 ** 64 - 2 ** 63     # int64 wrap-around, as a decoder may produce
        t.append(acc)
    rows["t"] = t
    rows["x"] = data.draw(st.lists(st.integers(-40, 80), min_size=n, max_size=n))
    rows["y"] = data.draw(st.lists(st.integers(-40, 80), min_size=n, max_size=n))
    rows["p"] = data.draw(st.lists(st.sampled_from([0, 1, 1, 0, 2, 255]), min_size=n, max_size=n))
    shift = data.draw(st.sampled_from([0, 0, 3, 2 ** 40]))
    last_t = data.draw(st.sampled_from([None, None, 0, 7, 2 ** 39]))
    max_gap = data.draw(st.sampled_from([None, 10, 2 ** 31]))
    lent = check_in_place(rows, shift, last_t, W, H, max_gap, MAX_SPAN_US)
    cols = tuple(rows[f] for f in "txyp")
    try:
        ev = _pack_checked(cols, 0, last_t, W, H, "f", max_gap, shift)
        packed = (bool(np.isin(rows["p"], (0, 1)).all()) and int(ev["t"].max()) < MAX_SPAN_US
                  and int(ev["t"].min()) >= 0)
    except UserError:
        packed = False
    assert lent == packed, (lent, packed, rows, shift, last_t, max_gap, W, H)


def _mutants(tmp_path, good: bytes, body: int, ext: str, rng, k: int = 30):
    """``k`` copies of file ``good`` with 1-3 random bytes after its header (at ``body``) changed."""
    for j in range(k):
        data = bytearray(good)
        for i in rng.integers(body, len(data), int(rng.integers(1, 4))):
            data[int(i)] = int(rng.integers(0, 256))
        f = tmp_path / f"m{j}{ext}"
        f.write_bytes(bytes(data))
        yield f


def test_damaged_dat_files_read_the_same_with_and_without_the_kernels_check(tmp_path, monkeypatch):
    """Random byte mutations of a DAT file (EVT2's: tests/test_io_evt2_kernel.py) read at
    500-event chunks (every full chunk checked by the kernel, the registry then looks only at its
    ends): the same events, or the same error, as with every chunk packed and checked by the
    registry."""
    ev = _events(5000, t_max=1_000_000)
    good = _write(tmp_path, Recording(ev, SENSOR, None), ".dat").read_bytes()
    _, body, _ = prophesee._header_lines(good, stop_at_end=False)
    rng = np.random.default_rng(11)
    real = io.check_in_place
    trusted = []

    def spy(*a, checked=None, **kw):
        trusted.append(checked is not None)
        return real(*a, checked=checked, **kw)

    for f in _mutants(tmp_path, good, body, ".dat", rng):
        with monkeypatch.context() as m:
            m.setattr(io, "check_in_place", spy)
            got = _outcome(f)
        with monkeypatch.context() as m:
            m.setattr(io, "check_in_place", lambda *a, **kw: False)
            want = _outcome(f)
        _same(got, want)
    assert sum(trusted) > 0     # the mutated files that read went through the kernel's check too


def _outcome(f, n=500):
    """The events of ``f`` read in ``n``-event chunks (copied out), or the error it gives."""
    try:
        return np.concatenate([c.copy() for c in io.iter_chunks(f, n)])
    except UserError as exc:
        return str(exc)


def _same(got, want) -> None:
    if isinstance(want, str) or isinstance(got, str):
        assert got == want
    else:
        np.testing.assert_array_equal(got, want)


def test_page_cache_probe(tmp_path):
    """Whether a file is in the page cache (the AEDAT4 and DAT kernels then read its memory map)."""
    f = tmp_path / "f.bin"
    f.write_bytes(b"\0" * 100_000)
    assert _threads.in_page_cache(f)                                  # just written
    assert not _threads.in_page_cache(tmp_path / "missing")


# ------------------------------------------------------------- CSV: a block parsed in two halves
@settings(max_examples=60, deadline=None)
@given(st.data())
def test_csv_halves_read_what_one_pass_reads(tmp_path_factory, data):
    """neuromap's CSV parser takes a block in two halves at once (split after the first line end
    past the middle, the second half in a thread); with blocks of 64-4096 bytes: the same events,
    chunk sizes and errors (or the same fallback to pyarrow or pandas) as one pass, whatever rows
    the parser does not read and wherever they fall."""
    from neuromap.events.io import csv as nmcsv

    n = data.draw(st.integers(0, 400))
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 32 - 1)))
    t = np.sort(rng.integers(0, 10 ** data.draw(st.integers(1, 12)), n))
    rows = [f"{a},{b},{c},{d}" for a, b, c, d in zip(t, rng.integers(0, SENSOR[0], n),
                                                      rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n))]
    odd = ["1.5,2,3,1", " 7,1,1,0", "5,,1,1", "# a comment", "9,1,1,-1", "12345678901234567890,1,1,1",
           "3,2,1,2", "4,1,1"]
    for _ in range(data.draw(st.integers(0, 3))):
        rows.insert(int(rng.integers(0, len(rows) + 1)), str(rng.choice(odd)))
    eol = data.draw(st.sampled_from(["\n", "\r\n"]))
    text = f"# sensor_size={SENSOR[0]},{SENSOR[1]}\nt,x,y,p\n" + eol.join(rows) + (eol if data.draw(st.booleans()) else "")
    f = tmp_path_factory.mktemp("csvhalves") / "r.csv"
    f.write_text(text)
    chunk = data.draw(st.sampled_from([1, 7, 50, 1000]))
    block = data.draw(st.sampled_from([64, 200, 1024, 4096]))

    def read(split_min):
        with pytest.MonkeyPatch.context() as m:
            m.setattr(nmcsv, "FAST_BLOCK", block)
            m.setattr(nmcsv, "SPLIT_MIN_BYTES", split_min)
            try:
                chunks = [c.copy() for c in io.iter_chunks(f, chunk, allow_empty=True)]
                return [len(c) for c in chunks], (np.concatenate(chunks) if chunks else None)
            except UserError as exc:
                return str(exc), None

    (sizes, ev), (want_sizes, want_ev) = read(32), read(1 << 40)
    assert sizes == want_sizes
    if want_ev is not None:
        np.testing.assert_array_equal(ev, want_ev)


def test_csv_halves_are_taken(tmp_path, monkeypatch):
    """A neuromap CSV of 5000 rows in 4 kB blocks: every block parsed in two halves, the events and
    chunk sizes those of one pass."""
    from neuromap.events.io import csv as nmcsv

    ev = _events(5000)
    f = _write(tmp_path, Recording(ev, SENSOR, None), ".csv")
    monkeypatch.setattr(nmcsv, "FAST_BLOCK", 4096)
    one = [c.copy() for c in io.iter_chunks(f, 333)]
    splits = []
    real = nmcsv._line_after
    monkeypatch.setattr(nmcsv, "_line_after", lambda *a: splits.append(real(*a)) or splits[-1])
    monkeypatch.setattr(nmcsv, "SPLIT_MIN_BYTES", 1024)
    two = [c.copy() for c in io.iter_chunks(f, 333)]
    assert len(splits) > 10 and min(splits) > 0
    assert [len(c) for c in two] == [len(c) for c in one]
    np.testing.assert_array_equal(np.concatenate(two), ev)
