"""neuromap's DAT kernel (neuromap.events.io._dat_kernel) against expelliarmus, whose C decoder it
restates: the same events for random words, 32-bit overflows included; and the reader's halves,
blocks and memory map give what one pass gives, its check what the registry's packing path says."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events import io
from neuromap.events.io import _dat_kernel as K
from test_io import _expelliarmus, _mutants, _outcome, _same

SENSOR = (64, 48)
HEADER = b"% Version 2\n% Width 64\n% Height 48\n"


def _file(tmp_path, words: np.ndarray, name="w.dat"):
    p = tmp_path / name
    p.write_bytes(HEADER + bytes([0x0C, 8]) + np.asarray(words, "<u8").tobytes())
    return p


def _library(p) -> np.ndarray:
    return _expelliarmus(p, "dat")


def _words(t, x, y, p) -> np.ndarray:
    t, x, y, p = (np.asarray(v, np.uint64) for v in (t, x, y, p))
    return (t & np.uint64(0xFFFFFFFF)) | (x << np.uint64(32)) | (y << np.uint64(46)) | (p << np.uint64(60))


@pytest.mark.parametrize("seed", range(6))
def test_random_words_decode_as_expelliarmus_decodes_them(tmp_path, seed):
    """Any 64-bit words (timestamps falling back, so overflows; 14-bit x, y; 4-bit p)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5000))
    words = rng.integers(0, 2 ** 63, n, dtype=np.int64).astype(np.uint64) * np.uint64(2)
    words += rng.integers(0, 2, n).astype(np.uint64)
    if seed % 2:       # mostly rising timestamps, with a few steps back
        low = np.cumsum(rng.integers(0, 1 << 28, n)).astype(np.uint64) & np.uint64(0xFFFFFFFF)
        words = (words & ~np.uint64(0xFFFFFFFF)) | low
    lib = _library(_file(tmp_path, words))
    _same(K.decode_words(words), lib)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 2 ** 64 - 1), min_size=1, max_size=300))
def test_hypothesis_words_decode_as_expelliarmus(tmp_path_factory, words):
    words = np.asarray(words, np.uint64)
    _same(K.decode_words(words), _library(_file(tmp_path_factory.mktemp("w"), words)))


def _wrapping(n: int, step: int = 10 ** 8) -> np.ndarray:
    """Events 0.1 s apart from just before 50 * 2**32 us on: an overflow every 43 events."""
    rng = np.random.default_rng(3)
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = (50 * 2 ** 32 - 1999 * step - 5 * 10 ** 7) + np.arange(n, dtype=np.int64) * step
    ev["x"] = rng.integers(0, SENSOR[0], n)
    ev["y"] = rng.integers(0, SENSOR[1], n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


@pytest.fixture(params=["one pass", "halves", "blocks", "mapped", "one core"])
def reading(request, monkeypatch):
    """The reader's ways to read a file: halves on two threads (of runs of 8 words), blocks of 1 kB,
    the memory map, one core (no halves)."""
    if request.param == "halves":
        monkeypatch.setattr(K, "SPLIT_WORDS", 8)
    if request.param == "blocks":
        monkeypatch.setattr(K, "BLOCK_BYTES", 1024)
        monkeypatch.setattr(K, "SPLIT_WORDS", 8)
    if request.param == "mapped":
        monkeypatch.setattr(K, "MAP_BYTES", 0)
        monkeypatch.setattr(K, "SPLIT_WORDS", 8)
    if request.param == "one core":
        monkeypatch.setattr(K, "usable_cores", lambda: 1)
        monkeypatch.setattr(K, "SPLIT_WORDS", 8)
    if request.param != "mapped":
        monkeypatch.setattr(K, "MAP_BYTES", 1 << 62)
    return request.param


@pytest.mark.parametrize("chunk", [500, 999, 4096])
def test_reader_carries_the_32_bit_overflows_whatever_the_way(tmp_path, reading, chunk):
    """Timestamps across 2**32 k at every place (chunk ends, half ends, block ends), 186 overflows
    in all: what expelliarmus reads, the overflows before the first event lost (t from the file's
    32 bits), in chunks of the size asked for."""
    ev = _wrapping(8000)
    p = _file(tmp_path, _words(ev["t"], ev["x"], ev["y"], ev["p"]))
    chunks = list(io.iter_chunks(p, chunk))
    assert [c.size for c in chunks[:-1]] == [chunk] * (len(chunks) - 1)
    got = np.concatenate(chunks)
    lib = _library(p)
    _same(got, lib)
    np.testing.assert_array_equal(got["t"], ev["t"] - (int(ev["t"][0]) >> 32 << 32))


@pytest.mark.parametrize("field,i,value,needle", [
    ("x", 1500, 64, "event 1500 at (x=64"),            # where the halves of the second chunk meet
    ("p", 1499, 2, "event 1499 has polarity 2"),
    ("t", 1500, None, "jump by 2147483648 us at event 1500"),   # a step of 2**31 us at the halves' join
    ("y", 2999, 48, "outside the 64x48 sensor"),
])
def test_kernel_check_refuses_what_the_registry_refuses(tmp_path, monkeypatch, reading, field, i, value, needle):
    """A record outside the sensor, of polarity 2, or 2**31 us after the one before it, at the
    join of a chunk's halves too: the same one-line error as with every chunk packed and checked
    by the registry."""
    ev = _wrapping(4000, step=1000)
    if field == "t":
        ev["t"][i:] += 2 ** 31 - 1000
    else:
        ev[field][i] = value
    p = _file(tmp_path, _words(ev["t"], ev["x"], ev["y"], ev["p"]))
    got = _outcome(p, 1000)
    with monkeypatch.context() as m:
        m.setattr(io, "check_in_place", lambda *a, **kw: False)
        assert _outcome(p, 1000) == got
    assert isinstance(got, str) and needle in got and got.count("\n") == 0, got


def test_a_step_just_under_2_31_is_read(tmp_path, monkeypatch, reading):
    ev = _wrapping(4000, step=1000)
    ev["t"][1500:] += 2 ** 31 - 1001
    p = _file(tmp_path, _words(ev["t"], ev["x"], ev["y"], ev["p"]))
    _same(_outcome(p, 1000), _library(p))


def test_damaged_files_read_the_same_each_way(tmp_path, monkeypatch):
    """Random byte mutations of a DAT file: halves, blocks and the map give what one pass gives
    (events or one error), and any file that reads has expelliarmus' events."""
    ev = _wrapping(3000, step=997)
    words = _words(ev["t"], ev["x"], ev["y"], ev["p"])
    good = _file(tmp_path, words).read_bytes()
    rng = np.random.default_rng(8)
    read = 0
    for f in _mutants(tmp_path, good, len(HEADER) + 2, ".dat", rng, k=25):
        with monkeypatch.context() as m:
            m.setattr(K, "MAP_BYTES", 1 << 62)
            want = _outcome(f)
        for way in ({"SPLIT_WORDS": 8}, {"SPLIT_WORDS": 8, "BLOCK_BYTES": 1024}, {"SPLIT_WORDS": 8, "MAP_BYTES": 0}):
            with monkeypatch.context() as m:
                for k, v in way.items():
                    m.setattr(K, k, v)
                _same(_outcome(f), want)
        if not isinstance(want, str):
            read += 1
            _same(want, _library(f))
    assert 0 < read < 25


def test_a_file_cut_while_it_is_read_is_an_error(tmp_path, monkeypatch):
    ev = _wrapping(3000, step=997)
    p = _file(tmp_path, _words(ev["t"], ev["x"], ev["y"], ev["p"]))
    monkeypatch.setattr(K, "MAP_BYTES", 1 << 62)
    real = K.read_block
    monkeypatch.setattr(K, "read_block", lambda f, buf: max(0, real(f, buf) - 3))
    with pytest.raises(UserError, match="ends inside an 8-byte event"):
        list(io.iter_chunks(p, 500))
