"""The fast paths of the synthetic recordings (issue 10's population benchmark) give what the
straightforward ones give: the signal/noise merge of ``synthesize``, the re-cut's merge of sorted
pieces, and the population's crop to the ROI before the re-cut."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from neuromap.events import EVENT_DTYPE
from neuromap.events.synth.dvs import DVSParams, noise_events, noise_parts
from neuromap.events.synth.edit import Piece, superimpose
from neuromap.events.synth.engine import merge_noise


def _events(rng, n, t_max, sensor=(40, 30)):
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, max(t_max, 1), n))
    ev["x"] = rng.integers(0, sensor[0], n)
    ev["y"] = rng.integers(0, sensor[1], n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n_pieces=st.integers(0, 5), t_max=st.integers(1, 50))
def test_superimpose_is_the_stable_sort_of_the_shifted_pieces(seed, n_pieces, t_max):
    rng = np.random.default_rng(seed)
    placed = []
    for _ in range(n_pieces):
        ev = _events(rng, int(rng.integers(0, 30)), t_max)      # small t range: many equal times
        placed.append((Piece(1, 0, 1, (0, t_max), ev), int(rng.integers(-20, 20))))
    want = [p.shifted(s) for p, s in placed]
    want = np.concatenate(want) if want else np.zeros(0, dtype=EVENT_DTYPE)
    want = want[want["t"] >= 0]
    want = want[np.argsort(want["t"], kind="stable")]
    got = superimpose(placed, (40, 30))
    assert got.events.dtype == want.dtype and np.array_equal(got.events, want)   # (padding bytes aside)
    for p, _ in placed:                                           # the pieces are left alone
        assert (np.diff(p.events["t"]) >= 0).all()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n_signal=st.integers(0, 200), hz=st.sampled_from([0.0, 20.0, 300.0]),
       hot=st.sampled_from([0.0, 2e-3]))
def test_merge_noise_is_the_stable_sort_of_signal_then_noise(seed, n_signal, hz, hot):
    """merge_noise gives what synthesize gave before it (noise_events, floor, stable sort)."""
    rng = np.random.default_rng(seed)
    dur = 20_000
    sig = _events(rng, n_signal, dur // 50) if n_signal else np.zeros(0, dtype=EVENT_DTYPE)
    sig["t"] *= 50                                                # coarse times: ties with noise
    params = DVSParams(noise_hz=hz, hot_pixel_fraction=hot, hot_pixel_hz=(1000.0, 2000.0))
    parts = noise_parts((40, 30), dur, params, np.random.default_rng(seed + 1))
    got = merge_noise(sig["t"].copy(), sig["x"].copy(), sig["y"].copy(), sig["p"].copy(), parts, dur - 1, 40)
    t, x, y, p = noise_events((40, 30), dur, params, np.random.default_rng(seed + 1))
    noise = np.empty(t.size, dtype=EVENT_DTYPE)
    noise["t"], noise["x"], noise["y"], noise["p"] = np.minimum(np.floor(t), dur - 1), x, y, p
    want = np.concatenate([sig, noise])
    want = want[np.argsort(want["t"], kind="stable")]
    assert got.dtype == want.dtype and np.array_equal(got, want)
    assert got.size == n_signal + t.size


def test_population_crop_to_roi_gives_the_same_recut_frames(demo_recordings):
    from neuromap.config import load_model
    from neuromap.events.io import read_recording
    from neuromap.events.synth import recut
    from neuromap.events.truth import load_truth
    from neuromap.preprocess import preprocess
    from neuromap.workflows.population import crop_to_roi

    rec, truth = read_recording(demo_recordings["train"]), load_truth(demo_recordings["train"])
    cfg = load_model("hexapod_gait")
    pre = preprocess(rec, cfg, "auto")
    cfg = cfg.replace(roi=pre.roi, **pre.pooling)
    small = crop_to_roi(rec, pre.roi)
    assert 0 < len(small) < len(rec) and small.duration_us == rec.duration_us
    for gait in ("tripod", "ripple"):
        a, ta = recut(rec, truth, gait, 1)
        b, tb = recut(small, truth, gait, 1)
        assert np.array_equal(ta.movements, tb.movements) and a.duration_us == b.duration_us
        pa, pb = preprocess(a, cfg, pre.roi), preprocess(b, cfg, pre.roi)
        assert np.array_equal(pa.flat, pb.flat) and np.array_equal(pa.i10, pb.i10)
        assert pa.i10.any()
