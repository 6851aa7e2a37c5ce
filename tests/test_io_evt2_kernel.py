"""neuromap's EVT 2.0 kernel (neuromap.events.io._evt2_kernel) against expelliarmus, whose C
decoder it restates: the same events for random word streams, refusal at the first word of no
EVT 2.0 type; and the reader's two halves per block give what one pass gives, whatever the
block, chunk and burst sizes, on damaged files too."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from neuromap.errors import UserError
from neuromap.events import io
from neuromap.events.io import _evt2_kernel, _lend, prophesee
from test_io import _events, _expelliarmus, _mutants, _outcome, _write

SENSOR = (64, 48)
HEADER = b"% evt 2.0\n% geometry 2048x2048\n% end\n"


def _library(tmp_path, words: np.ndarray) -> np.ndarray:
    """expelliarmus' events of ``words``, led by an EXT_TRIGGER word (skipped by both decoders): data
    whose first byte is '%' would be a header line to expelliarmus, which loops forever on a header
    line without newline (neuromap refuses such files before decoding them)."""
    p = tmp_path / "lib.raw"
    p.write_bytes(HEADER + np.asarray([0xA0000000, *np.asarray(words).tolist()], "<u4").tobytes())
    return _expelliarmus(p, "evt2")


def _same(a, b) -> None:
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert len(a) == len(b)
    for f in "txyp":
        np.testing.assert_array_equal(a[f], b[f], err_msg=f)


def _words(rng, n: int, bad: bool) -> np.ndarray:
    kinds = [0, 1, 8, 10, 14, 15] + ([2, 3, 4, 5, 6, 7, 9, 11, 12, 13] if bad else [])
    p = np.array([.35, .35, .15, .05, .05, .05] + [.0] * (len(kinds) - 6))
    if bad:
        p[6:] = 0.002
    w = (rng.choice(kinds, size=n, p=p / p.sum()).astype(np.uint32) << np.uint32(28)) | \
        rng.integers(0, 1 << 28, n).astype(np.uint32)
    return w.astype("<u4")


@pytest.mark.parametrize("seed", range(8))
def test_random_word_streams_decode_as_expelliarmus_does(tmp_path, seed):
    rng = np.random.default_rng(seed)
    words = _words(rng, 30_000, bad=seed % 2 == 1)
    got, stop = _evt2_kernel.decode_words(words)
    bad = np.flatnonzero(~np.isin(words >> np.uint32(28), [0, 1, 8, 10, 14, 15]))
    assert stop == (int(bad[0]) if bad.size else len(words))
    _same(got, _library(tmp_path, words[:stop]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.integers(0, 2 ** 32 - 1), max_size=200))
def test_any_words(tmp_path_factory, words):
    arr = np.array(words, dtype=np.uint64).astype("<u4")
    got, stop = _evt2_kernel.decode_words(arr)
    _same(got, _library(tmp_path_factory.mktemp("w"), arr[:stop]))


def _evt2_file(path, t, x, y, p, extra=(), sensor=SENSOR):
    """An EVT 2.0 file written word by word: a TIME_HIGH word whenever t >> 6 changes, then the CD
    word; ``extra`` (index, word) pairs are put in before the index-th word."""
    words, th = [], None
    for ti, xi, yi, pi in zip(t.tolist(), x.tolist(), y.tolist(), p.tolist()):
        if ti >> 6 != th:
            th = ti >> 6
            words.append(0x80000000 | (th & 0xFFFFFFF))
        words.append((pi << 28) | ((ti & 63) << 22) | (xi << 11) | yi)
    for i, w in sorted(extra, reverse=True):
        words.insert(min(i, len(words)), w)
    W, H = sensor
    path.write_bytes(f"% evt 2.0\n% geometry {W}x{H}\n% end\n".encode() + np.asarray(words, "<u4").tobytes())
    return path


def _one_pass(f, n=500):
    with pytest.MonkeyPatch.context() as m:
        m.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", 1 << 62)
        return _outcome(f, n)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_two_halves_read_what_one_pass_reads(tmp_path_factory, data):
    """Blocks decoded in two halves at once (the second starting with the last TIME_HIGH before
    it, found by scanning back) read the same events, or fail with the same error, as one pass:
    dense bursts that leave halves without a TIME_HIGH word, trigger/other/continued words
    anywhere (at half and block ends too), files that end at a block's end, damaged words."""
    tmp = tmp_path_factory.mktemp("halves")
    n = data.draw(st.sampled_from([2000, 3000, 4000, 2001, 3999, 6000]) | st.integers(2000, 6000))
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 32 - 1)))
    steps = rng.choice(np.array([0, 1, 7, 64, 300, 5000]), n, p=data.draw(st.sampled_from([
        [0.9, 0.1, 0, 0, 0, 0], [0.3, 0.3, 0.2, 0.1, 0.05, 0.05], [0, 0, 0, 0.5, 0.5, 0]])))
    t = np.cumsum(steps) + int(data.draw(st.integers(0, 1000)))
    x, y, p = rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n)
    k = data.draw(st.integers(0, 20))
    kinds = [0xA, 0xE, 0xF] + ([0x2, 0x5, 0x9, 0xC] if data.draw(st.booleans()) else [])
    extra = [(int(i), (int(rng.choice(kinds)) << 28) | int(rng.integers(0, 1 << 28)))
             for i in rng.integers(1, n + n // 60 + 2, k)]
    f = _evt2_file(tmp / "f.raw", t, x, y, p, extra)
    chunk = data.draw(st.sampled_from([1, 7, 500, 1000]))
    block = data.draw(st.sampled_from([64, 4096, 8000, 1 << 20]))
    with pytest.MonkeyPatch.context() as m:
        m.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", 8)
        m.setattr(_evt2_kernel, "BLOCK_BYTES", block)
        got = _outcome(f, chunk)
        want = _one_pass(f, chunk)
    _same(got, want)
    if not any(w >> 28 in (0x2, 0x5, 0x9, 0xC) for _, w in extra):
        assert not isinstance(want, str), want
        np.testing.assert_array_equal(want["t"], t)
    else:
        assert isinstance(want, str) and "EVT 2.0 does not define" in want


def test_chunks_are_the_size_asked_and_checked_while_decoded(tmp_path, monkeypatch):
    """Full chunks, of exactly the size asked, come as batches the kernel checked (the registry
    then looks only at their ends); a chunk with an event outside the sensor does not, and the
    registry names that event, as it does when no chunk is checked by the kernel."""
    rng = np.random.default_rng(1)
    n = 20_000
    t = np.sort(rng.integers(0, 2_000_000, n))
    x, y, p = rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n)
    f = _evt2_file(tmp_path / "ok.raw", t, x, y, p)
    made = []
    real = _evt2_kernel.checked_batch
    monkeypatch.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", 8)
    monkeypatch.setattr(_evt2_kernel, "BLOCK_BYTES", 4096)
    monkeypatch.setattr(_evt2_kernel, "checked_batch", lambda *a, **k: made.append(1) or real(*a, **k))
    got = [c.copy() for c in io.iter_chunks(f, 777)]
    assert [len(c) for c in got[:-1]] == [777] * (len(got) - 1) and len(made) == n // 777
    np.testing.assert_array_equal(np.concatenate(got)["t"], t)
    x2 = x.copy()
    x2[15_000] = 64
    bad = _evt2_file(tmp_path / "bad.raw", t, x2, y, p, sensor=(65, 48))   # the file holds x = 64 ...
    bad.write_bytes(bad.read_bytes().replace(b"geometry 65x48", b"geometry 64x48"))   # ... a 64-wide sensor does not
    with pytest.raises(UserError) as e1:
        list(io.iter_chunks(bad, 777))
    monkeypatch.setattr(io, "check_in_place", lambda *a, **k: False)
    with pytest.raises(UserError) as e2:
        list(io.iter_chunks(bad, 777))
    assert str(e1.value) == str(e2.value) and "event 15000 at (x=64" in str(e1.value)


def test_damaged_files_read_the_same_in_halves_and_checked_or_not(tmp_path, monkeypatch):
    """Random byte mutations of an EVT2 file: the same events, or the same error, read in two
    halves with the kernel's check, in one pass, and with the registry checking every chunk."""
    from neuromap.events import Recording

    ev = _events(6500, t_max=2_000_000)
    good = _write(tmp_path, Recording(ev, SENSOR, None), ".raw").read_bytes()
    _, body, _ = prophesee._header_lines(good, stop_at_end=False)
    monkeypatch.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", 8)
    monkeypatch.setattr(_evt2_kernel, "BLOCK_BYTES", 4096)
    failed = 0
    for f in _mutants(tmp_path, good, body, ".raw", np.random.default_rng(5), k=40):
        got = _outcome(f)
        _same(got, _one_pass(f))
        with monkeypatch.context() as m:
            m.setattr(io, "check_in_place", lambda *a, **k: False)
            _same(got, _outcome(f))
        failed += isinstance(got, str)
    assert 0 < failed < 40


def test_kept_chunks_keep_their_events_and_an_abandoned_read_leaves_no_thread(tmp_path, monkeypatch):
    """Chunks kept by the consumer are never written again (the pool reuses only chunks nobody
    holds); a read abandoned half-way stops its second thread."""
    rng = np.random.default_rng(2)
    n = 30_000
    t = np.sort(rng.integers(0, 3_000_000, n))
    x, y, p = rng.integers(0, SENSOR[0], n), rng.integers(0, SENSOR[1], n), rng.integers(0, 2, n)
    f = _evt2_file(tmp_path / "k.raw", t, x, y, p)
    monkeypatch.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", 8)
    monkeypatch.setattr(_evt2_kernel, "BLOCK_BYTES", 8192)
    kept = list(io.iter_chunks(f, 1000))                  # views of the reader's chunks, all kept
    for _ in range(3):
        np.testing.assert_array_equal(_outcome(f, 1000)["t"], t)
    np.testing.assert_array_equal(np.concatenate(kept)["t"], t)
    before = threading.active_count()
    it = io.iter_chunks(f, 1000)
    head = [next(it).copy() for _ in range(5)]
    it.close()
    assert threading.active_count() == before
    np.testing.assert_array_equal(np.concatenate(head)["t"], t[:5000])


def test_block_and_chunk_sizes_agree_with_one_pass(tmp_path, monkeypatch):
    """A block boundary inside a burst, halves of one word, chunks of one event: the same events."""
    rng = np.random.default_rng(4)
    words = _words(rng, 5000, bad=False)
    f = tmp_path / "w.raw"
    f.write_bytes(b"% evt 2.0\n% geometry 2048x2048\n% end\n" + words.tobytes())
    want, _ = _evt2_kernel.decode_words(words)
    for block, split, chunk in [(8, 2, 1), (4096, 8, 3), (4 * 5000, 8, 5000), (4, 1, 2)]:
        monkeypatch.setattr(_evt2_kernel, "BLOCK_BYTES", block)
        monkeypatch.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", split)
        got = [(c.rows if isinstance(c, _lend.Batch) else c).copy()
               for c in _evt2_kernel.chunks(f, len(f.read_bytes()) - 4 * len(words), chunk, lambda: (2048, 2048))]
        assert all(len(c) == chunk for c in got[:-1])
        _same(np.concatenate(got), want)


def test_a_step_back_where_the_two_parts_meet_is_refused(tmp_path, monkeypatch):
    """The two parts' checks are joined where they meet: time going back exactly between the first
    part's last event and the second part's first (inside one chunk) is refused, as one pass
    refuses it."""
    m = 1000
    mid = int(m * _evt2_kernel.FIRST_SHARE)
    words = [(1 << 28) | (10 << 22) | (3 << 11) | 4] * mid + [(1 << 28) | (5 << 22) | (3 << 11) | 4] * (m - mid)
    f = tmp_path / "back.raw"
    f.write_bytes(b"% evt 2.0\n% geometry 64x48\n% end\n" + np.asarray(words, "<u4").tobytes())
    monkeypatch.setattr(_evt2_kernel, "SPLIT_MIN_WORDS", m)      # one block of m words, split
    got = _outcome(f, 100)
    assert isinstance(got, str) and f"decrease at event {mid}" in got, got
    assert got == _one_pass(f, 100)
