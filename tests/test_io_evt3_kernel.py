"""neuromap's EVT 3.0 kernel (neuromap.events.io._evt3_kernel) against the ``evt3`` package
(Prophesee's decoder restated): the same events for random word streams, whatever the words, and
the same events whichever block and chunk sizes the reader uses."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import evt3

from neuromap.events import EVENT_DTYPE
from neuromap.events import io
from neuromap.events.io import _evt3_kernel
from neuromap.events.io._lend import Batch

HEADER = b"% evt 3.0\n% format EVT3;height=2048;width=2048\n% end\n"


def _library(tmp_path, words: np.ndarray, name="w.raw") -> np.ndarray:
    """evt3's events of ``words``, led by an ADDR_Y word (skipped by both decoders: it comes before
    any TIME_HIGH): data whose first byte is '%' would be a header line to evt3."""
    p = tmp_path / name
    p.write_bytes(HEADER + np.asarray([0, *np.asarray(words).tolist()], "<u2").tobytes())
    parts = []
    for b in evt3.decode_file_batches(str(p), batch_bytes=1 << 16):
        a = np.empty(len(b), EVENT_DTYPE)
        a["t"], a["x"], a["y"], a["p"] = np.asarray(b.t), np.asarray(b.x), np.asarray(b.y), np.asarray(b.p)
        parts.append(a)
    return np.concatenate(parts) if parts else np.empty(0, EVENT_DTYPE)


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert len(a) == len(b)
    for f in "txyp":
        np.testing.assert_array_equal(a[f], b[f], err_msg=f)


def _words(rng, n: int, *, loops: bool) -> np.ndarray:
    """A word stream a sensor could write, and some it could not: every type (reserved ones too),
    vector words, base x near the 16-bit wrap, time highs that go back (24-bit loops)."""
    kinds = rng.choice([0, 2, 3, 4, 5, 6, 7, 8, 10, 14, 15, 1, 9, 11, 12, 13], size=n,
                       p=[.12, .2, .1, .1, .08, .12, .02, .1, .02, .02, .02, .02, .02, .02, .02, .02])
    payload = rng.integers(0, 1 << 12, n)
    w = (kinds << 12) | payload
    if loops:   # time highs counting up to the wrap and past it, as a long recording's do
        th = np.flatnonzero(kinds == 8)
        w[th] = (8 << 12) | (np.cumsum(rng.integers(0, 5, th.size)) % 4096)   # ~2 loops
    return w.astype("<u2")


@pytest.mark.parametrize("seed", range(12))
def test_random_word_streams_decode_as_evt3_does(tmp_path, seed):
    rng = np.random.default_rng(seed)
    words = _words(rng, 40_000, loops=seed % 2 == 0)
    _same(_evt3_kernel.decode_words(words), _library(tmp_path, words))


def test_vector_base_past_the_16_bit_wrap(tmp_path):
    """x_b + k past 65535 wraps to 0 (evt3 0.4's 16-bit arithmetic), and so does the base."""
    words = [0x8000, 0x6005, 0x0010, 0x37FF] + [0x4FFF] * 5470 + [0x5FFF] * 3 + [0x2801]
    _same(_evt3_kernel.decode_words(np.array(words)), _library(tmp_path, np.array(words)))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.integers(0, 0xFFFF), max_size=300))
def test_any_words(tmp_path_factory, words):
    d = tmp_path_factory.mktemp("w")
    arr = np.array(words, dtype=np.int64).astype("<u2")
    _same(_evt3_kernel.decode_words(arr), _library(d, arr))


@pytest.mark.parametrize("block_bytes,chunk", [(64, 7), (4096, 1000), (1 << 20, 12), (2, 1)])
def test_chunks_across_blocks_and_vector_spills(tmp_path, monkeypatch, block_bytes, chunk):
    """The reader's chunks are exactly ``chunk`` events (the last shorter) and hold the events of
    one pass, whether a block ends inside the state or a vector word spills past a chunk."""
    rng = np.random.default_rng(5)
    words = _words(rng, 20_000, loops=True)
    p = tmp_path / "b.raw"
    p.write_bytes(HEADER + words.tobytes())
    monkeypatch.setattr(_evt3_kernel, "BLOCK_BYTES", block_bytes)
    got = [(c.rows if isinstance(c, Batch) else c).copy()
           for c in _evt3_kernel.chunks(p, len(HEADER), chunk, lambda: (2048, 2048))]
    assert all(len(c) == chunk for c in got[:-1]) and 0 < len(got[-1]) <= chunk
    _same(np.concatenate(got), _evt3_kernel.decode_words(words))


def test_sorted_sensor_stream_reads_through_the_registry(tmp_path):
    """A sensor-like file through iter_chunks: the events written, in chunks of the size asked."""
    rng = np.random.default_rng(3)
    n = 30_000
    t = np.sort(rng.integers(0, 40_000_000, n))           # past the 24-bit loop (16.8 s) twice
    x, y, pp = rng.integers(0, 640, n), rng.integers(0, 480, n), rng.integers(0, 2, n)
    words = []
    th = -1
    for i in range(n):
        while th < (t[i] >> 12):
            th += 1
            words.append(0x8000 | (th & 0xFFF))
        words += [0x6000 | (t[i] & 0xFFF), int(y[i]), 0x2000 | (int(pp[i]) << 11) | int(x[i])]
    p = tmp_path / "s.raw"
    p.write_bytes(b"% evt 3.0\n% format EVT3;height=480;width=640\n% end\n" + np.array(words, "<u2").tobytes())
    got = list(io.iter_chunks(p, chunk_events=4096))
    assert [len(c) for c in got[:-1]] == [4096] * (len(got) - 1)
    ev = np.concatenate(got)
    np.testing.assert_array_equal(ev["t"], t)
    np.testing.assert_array_equal(ev["x"], x)
    np.testing.assert_array_equal(ev["y"], y)
    np.testing.assert_array_equal(ev["p"], pp)
