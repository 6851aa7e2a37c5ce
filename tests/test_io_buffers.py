"""The readers' reused buffers (neuromap.events.io._buffers): a read's buffers serve the next
read, and nothing a consumer still holds, whole or through a view, is ever handed out again."""
from __future__ import annotations

import numpy as np
import pytest

from neuromap import memory
from neuromap.events import EVENT_DTYPE, Recording, make_events
from neuromap.events import io
from neuromap.events.io import _buffers

N = 1 << 16                  # events a chunk: 1 MiB, the smallest chunk kept as a spare
SENSOR = (640, 480)


@pytest.fixture(autouse=True)
def no_spares():
    _buffers._spares.clear()
    yield
    _buffers._spares.clear()


def _rec(n, seed=0):
    rng = np.random.default_rng(seed)
    ev = make_events(np.sort(rng.integers(0, 10 * n, n)), rng.integers(0, SENSOR[0], n),
                     rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n))
    return Recording(ev, SENSOR, 10 * n)


@pytest.mark.parametrize("ext", [".dat", ".raw", ".csv", ".aedat4", ".npz", ".h5"])
def test_chunks_a_consumer_holds_are_never_reused(tmp_path, ext):
    """Chunks kept whole, and chunks of which only a view is kept, keep their events while the
    same file and another one are read again and again (each read recycles what it may)."""
    a, b = _rec(5 * N + 123, seed=1), _rec(5 * N + 7, seed=2)
    pa, pb = tmp_path / f"a{ext}", tmp_path / f"b{ext}"
    io.write_recording(a, pa)
    io.write_recording(b, pb)
    whole = list(io.iter_chunks(pa, chunk_events=N))
    views = [c[5:N // 2] for c in io.iter_chunks(pa, chunk_events=N)]
    expect_whole = [c.copy() for c in whole]
    expect_views = [v.copy() for v in views]
    for _ in range(3):
        for p in (pb, pa, pb):
            assert sum(c.size for c in io.iter_chunks(p, chunk_events=N)) > 0
    for got, want in zip(whole + views, expect_whole + expect_views):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.concatenate(whole), a.events)


def test_a_read_leaves_its_buffers_to_the_next_one(tmp_path):
    """EVT 2.0: a second read of the file takes the first one's chunks from the spares (the
    same arrays) instead of fresh memory. (Its blocks here are under the 1 MiB kept.)"""
    p = tmp_path / "a.raw"
    io.write_recording(_rec(6 * N), p)
    assert sum(c.size for c in io.iter_chunks(p, chunk_events=N)) == 6 * N
    spares = {id(a) for a in _buffers._spares}
    assert len(spares) >= 3            # the chunks it filled
    taken = []
    real = _buffers.empty

    def spy(shape, dtype):
        a = real(shape, dtype)
        taken.append(id(a) in spares)
        return a

    _buffers.empty = spy
    try:
        assert sum(c.size for c in io.iter_chunks(p, chunk_events=N)) == 6 * N
    finally:
        _buffers.empty = real
    assert sum(taken) >= 3


def test_recycle_keeps_only_what_nothing_else_holds_and_at_most_spare_bytes(monkeypatch):
    monkeypatch.setattr(_buffers, "SPARE_BYTES", 3 << 20)
    held = np.empty(1 << 20, np.uint8)
    viewed = np.empty(1 << 20, np.uint8)
    view = viewed[10:]
    small = np.empty(1000, np.uint8)
    part = np.empty(2 << 20, np.uint8)[:1 << 20]      # a view: its owner is not the caller's to give
    free = [np.empty(1 << 20, np.uint8) for _ in range(4)]
    ids = [id(a) for a in free]
    bufs = [held, viewed, small] + free + [part]
    del free, part
    _buffers.recycle(bufs)
    assert bufs == [] and view.base is viewed
    kept = [id(a) for a in _buffers._spares]
    assert kept == ids[1:]             # the oldest given up for the 3 MiB bound
    a = _buffers.empty(1 << 20, np.uint8)
    assert id(a) == ids[-1] and _buffers.empty((1 << 20,), np.int8) is not a
    assert _buffers.empty(N, EVENT_DTYPE).shape == (N,)
    with memory.limited(32 << 20):        # a sixteenth of the budget: 2 MiB
        _buffers.recycle([np.empty(1 << 20, np.uint8) for _ in range(3)])
    assert sum(a.nbytes for a in _buffers._spares) == 2 << 20
