"""neuromap.frames.binning: bin_events and the streaming framer against the definition, written out as a
plain Python loop over events (frame k = floor(t / window), crop to the ROI, polarities merged)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import neuromap.frames.binning as frames
from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.frames.binning import FrameStream, bin_events, bin_events_numpy, iter_frame_blocks, iter_frames, n_frames
from neuromap.pooling import andpool_numpy, orpool_numpy

SETTINGS = dict(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])


def brute_force(ev, sensor_size, window, roi=None, num_frames=None):
    """The definition, one event at a time."""
    W, H = sensor_size
    x0, y0, w, h = roi if roi is not None else (0, 0, W, H)
    ts = [int(t) for t in ev["t"]]
    if num_frames is None:
        num_frames = max(max(ts) // window + 1, 0) if ts else 0
    out = np.zeros((num_frames, h, w), dtype=bool)
    for t, x, y in zip(ts, ev["x"].tolist(), ev["y"].tolist()):
        k = t // window
        if 0 <= k < num_frames and x0 <= x < x0 + w and y0 <= y < y0 + h:
            out[k, y - y0, x - x0] = True
    return out


def make(t, x, y, p=None):
    ev = np.empty(len(t), dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"] = t, x, y
    ev["p"] = 0 if p is None else p
    return ev


@st.composite
def streams(draw, max_events=300, sort=True):
    W = draw(st.integers(1, 24))
    H = draw(st.integers(1, 24))
    window = draw(st.integers(1, 50))
    n = draw(st.integers(0, max_events))
    tmax = draw(st.integers(0, 20 * window))
    t = np.array(draw(st.lists(st.integers(0, tmax), min_size=n, max_size=n)), dtype=np.int64)
    x = np.array(draw(st.lists(st.integers(0, W - 1), min_size=n, max_size=n)), dtype=np.int64)
    y = np.array(draw(st.lists(st.integers(0, H - 1), min_size=n, max_size=n)), dtype=np.int64)
    if sort:
        t = np.sort(t)
    ev = make(t, x, y, draw(st.lists(st.integers(0, 1), min_size=n, max_size=n)))
    if draw(st.booleans()):
        rx, ry = draw(st.integers(0, W - 1)), draw(st.integers(0, H - 1))
        roi = (rx, ry, draw(st.integers(1, W - rx)), draw(st.integers(1, H - ry)))
    else:
        roi = None
    num_frames = draw(st.one_of(st.none(), st.integers(0, 25)))
    return ev, (W, H), window, roi, num_frames


@settings(**SETTINGS)
@given(streams(sort=True), st.sampled_from([None, 2, 3]))
def test_bin_events_sorted_matches_definition(case, threads):
    ev, sensor, window, roi, nf = case
    want = brute_force(ev, sensor, window, roi, nf)
    got = bin_events(ev, sensor, window, roi=roi, num_frames=nf, threads=threads)
    assert got.dtype == bool and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(bin_events_numpy(ev, sensor, window, roi=roi, num_frames=nf), want)


@settings(**SETTINGS)
@given(streams(sort=False), st.sampled_from([None, 2]))
def test_bin_events_unsorted_matches_definition(case, threads):
    ev, sensor, window, roi, nf = case
    want = brute_force(ev, sensor, window, roi, nf)
    np.testing.assert_array_equal(bin_events(ev, sensor, window, roi=roi, num_frames=nf, threads=threads), want)


def test_frame_boundaries_and_t0():
    # frame k is [k*w, (k+1)*w) from t = 0, not from the first event
    ev = make([100, 139, 140, 279, 280], [0, 1, 2, 3, 4], [0, 0, 0, 0, 0])
    f = bin_events(ev, (5, 1), 140)
    assert f.shape == (3, 1, 5)
    np.testing.assert_array_equal(f[:, 0], [[1, 1, 0, 0, 0], [0, 0, 1, 1, 0], [0, 0, 0, 0, 1]])
    assert bin_events(ev, (5, 1), 140, num_frames=2).shape == (2, 1, 5)
    assert bin_events(ev, (5, 1), 140, num_frames=6)[3:].sum() == 0
    assert n_frames(280, 140) == 2 and n_frames(281, 140) == 3 and n_frames(0) == 0


def test_polarities_merged_and_roi_crop():
    ev = make([0, 0, 5], [3, 3, 9], [2, 2, 7], [0, 1, 1])
    f = bin_events(ev, (10, 8), 10, roi=(2, 1, 4, 3))
    assert f.shape == (1, 3, 4)
    assert f.sum() == 1 and f[0, 1, 1]


def test_empty_and_degenerate():
    ev = np.empty(0, dtype=EVENT_DTYPE)
    assert bin_events(ev, (6, 4)).shape == (0, 4, 6)
    z = bin_events(ev, (6, 4), num_frames=3)
    assert z.shape == (3, 4, 6) and not z.any()
    assert bin_events(make([5], [1], [1]), (6, 4), 10, num_frames=0).shape == (0, 4, 6)


def test_other_integer_dtype_accepted():
    dt = np.dtype([("x", np.int16), ("y", np.int16), ("t", np.int64), ("p", np.int8)], align=True)
    ev = np.zeros(4, dtype=dt)
    ev["t"] = [0, 10, 20, 35]
    ev["x"] = [0, 1, 2, 3]
    ev["y"] = [0, 1, 1, 2]
    np.testing.assert_array_equal(bin_events(ev, (4, 3), 10), brute_force(ev, (4, 3), 10))


@pytest.mark.parametrize("kw, msg", [
    (dict(window_us=0), "window"),
    (dict(window_us=-40), "window"),
    (dict(window_us=2.5), "window"),
    (dict(roi=(0, 0, 11, 4)), "outside"),
    (dict(roi=(-1, 0, 2, 2)), "outside"),
    (dict(roi=(0, 0, 0, 2)), "positive"),
    (dict(num_frames=-1), "frames"),
])
def test_bad_arguments(kw, msg):
    ev = make([0, 1], [0, 1], [0, 1])
    with pytest.raises(UserError, match=msg):
        bin_events(ev, (10, 4), **kw)


def test_bad_events():
    with pytest.raises(UserError, match="structured"):
        bin_events(np.zeros((3, 4)), (10, 4))
    bad = np.zeros(2, dtype=[("t", float), ("x", np.uint16), ("y", np.uint16)])
    with pytest.raises(UserError, match="integer"):
        bin_events(bad, (10, 4))


# ------------------------------------------------------------------------------------ streaming
@st.composite
def chunked(draw):
    ev, sensor, window, roi, nf = draw(streams(max_events=200, sort=True))
    cuts = sorted(draw(st.lists(st.integers(0, len(ev)), max_size=8)))
    chunks = [ev[a:b] for a, b in zip([0] + cuts, cuts + [len(ev)])]
    return ev, chunks, sensor, window, roi, nf


@settings(**SETTINGS)
@given(chunked(), st.integers(1, 5), st.sampled_from([None, 1, 2, 3]), st.sampled_from(["and", "or"]))
def test_stream_equals_bin_events(case, block_frames, pool, op):
    ev, chunks, sensor, window, roi, nf = case
    want = brute_force(ev, sensor, window, roi, nf)
    if pool is not None:
        want = (andpool_numpy if op == "and" else orpool_numpy)(want, pool)
    blocks = list(iter_frame_blocks(chunks, sensor, window, roi, num_frames=nf, pool=pool, pool_op=op,
                                    block_frames=block_frames))
    starts = [s for s, _ in blocks]
    assert starts == sorted(starts)
    k = 0
    for s, b in blocks:  # consecutive, non-empty, bounded
        assert s == k and 1 <= len(b) <= block_frames
        k += len(b)
    got = np.concatenate([b for _, b in blocks]) if blocks else np.zeros((0,) + want.shape[1:], bool)
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def test_stream_gap_and_straddling_chunks():
    # events in frame 0, a frame split across two chunks, then a long gap
    ev = make([0, 5, 15, 16, 19, 995], [0, 1, 2, 3, 0, 1], [0, 0, 1, 1, 1, 0])
    chunks = [ev[:3], ev[3:4], ev[4:], ev[6:]]
    fs = FrameStream((4, 2), 10, block_frames=4)
    got = []
    for c in chunks:
        got += fs.push(c)
    # frame 0 is complete once frame 1 has begun; frame 1 waits for the event at 995
    assert [s for s, _ in got[:1]] == [0]
    got += fs.finish()
    assert max(len(b) for _, b in got) <= 4
    allf = np.concatenate([b for _, b in got])
    np.testing.assert_array_equal(allf, bin_events(ev, (4, 2), 10))
    assert allf.shape[0] == 100
    single = np.stack(list(iter_frames(chunks, (4, 2), 10)))
    np.testing.assert_array_equal(single, allf)


def test_stream_emits_completed_frames_early():
    fs = FrameStream((3, 1), 10, block_frames=8)
    assert fs.push(make([1, 2], [0, 1], [0, 0])) == []       # frame 0 may still grow
    out = fs.push(make([25], [2], [0]))
    assert [(s, len(b)) for s, b in out] == [(0, 2)]           # frames 0, 1 done
    rest = fs.finish()
    assert [(s, len(b)) for s, b in rest] == [(2, 1)]
    assert fs.push is not None and fs.finish() == []
    with pytest.raises(UserError, match="finished"):
        fs.push(make([30], [0], [0]))


def test_stream_time_going_back_is_refused():
    fs = FrameStream((3, 1), 10)
    fs.push(make([1, 35], [0, 1], [0, 0]))
    fs.push(make([31], [0], [0]))            # same (pending) frame: fine
    with pytest.raises(UserError, match="timestamps decrease"):
        fs.push(make([36, 12], [0, 0], [0, 0]))


def test_stream_bad_arguments():
    with pytest.raises(UserError):
        FrameStream((10, 10), 0)
    with pytest.raises(UserError):
        FrameStream((10, 10), 10, roi=(5, 5, 10, 10))
    with pytest.raises(UserError):
        FrameStream((10, 10), 10, pool=0)
    with pytest.raises(UserError):
        FrameStream((10, 10), 10, pool_op="xor")


def test_stream_memory_is_bounded():
    # 2,000 frames of 60x50 streamed in blocks of 16: the pending buffer never grows
    rng = np.random.default_rng(3)
    t = np.sort(rng.integers(0, 2000 * 100, 50_000))
    ev = make(t, rng.integers(0, 60, t.size), rng.integers(0, 50, t.size))
    fs = FrameStream((60, 50), 100, block_frames=16, pool=10)
    nbytes = fs._flat.nbytes
    n = 0
    for c in np.array_split(ev, 37):
        for s, b in fs.push(c):
            assert s == n and b.shape[1:] == (5, 6)
            n += len(b)
    n += sum(len(b) for _, b in fs.finish())
    assert n == 2000 and fs._flat.nbytes == nbytes == 16 * 3000 + frames._SINK


# ------------------------------------------------------------------------- numba-less fallback
@settings(**dict(SETTINGS, max_examples=25))
@given(chunked(), st.integers(1, 4))
def test_numpy_fallback_paths(case, block_frames):
    ev, chunks, sensor, window, roi, nf = case
    want = brute_force(ev, sensor, window, roi, nf)
    saved = frames._nb
    frames._nb = None
    try:
        np.testing.assert_array_equal(bin_events(ev, sensor, window, roi=roi, num_frames=nf), want)
        blocks = [b for _, b in iter_frame_blocks(chunks, sensor, window, roi, num_frames=nf,
                                                  block_frames=block_frames)]
    finally:
        frames._nb = saved
    got = np.concatenate(blocks) if blocks else np.zeros((0,) + want.shape[1:], bool)
    np.testing.assert_array_equal(got, want)
