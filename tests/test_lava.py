"""Backend ``lava`` (float) and the Lava pooling processes against the numpy functions they
implement. Each Lava network costs ~2-3 s (start-up), so the inputs are short and few."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nm_deps import require  # noqa: E402

require("lava", "lava-nc")

from neuromap import pooling  # noqa: E402
from neuromap.lava_net import runner as lava_runner  # noqa: E402
from neuromap.config import load_model  # noqa: E402
from neuromap.errors import UserError  # noqa: E402
from neuromap.snn import lava_float as lb  # noqa: E402
from neuromap.snn import reference as ref  # noqa: E402
from neuromap.snn.model import NeuronState  # noqa: E402

from nm_testdata import lit_block_frames, trained_like  # noqa: E402

pytestmark = pytest.mark.lava


@pytest.fixture(scope="module")
def cfg():
    return load_model()


def assert_clean():
    """The last supervised run left no process of its group and none of its shm segments."""
    info = lava_runner.last_run
    assert info.pgid is not None
    assert lava_runner.group_members(info.pgid) == []
    assert info.shm_created, "the hook saw Lava's shared-memory segments"
    assert not [s for s in info.shm_created if (lava_runner.SHM_DIR / s).exists()]


def test_train_pass_is_algorithm1_bit_for_bit(cfg):
    rng = np.random.default_rng(1)
    T = 150
    frames = rng.random((T, 3600)) < 0.003
    frames[::7] = False            # some empty frames (no update there)
    labels = rng.integers(0, 7, T)
    w_ref = np.zeros((6, 3600))
    w_lava = w_ref.copy()
    st = NeuronState.initial(cfg)
    r_ref, s_ref = ref.train_pass(frames, labels, w_ref, cfg, state=st.copy(), step0=1000)
    r_lava, s_lava = lb.train_pass(frames, labels, w_lava, cfg, state=st.copy(), step0=1000)
    assert (w_ref > 0).sum() > 100
    np.testing.assert_array_equal(w_lava, w_ref)
    np.testing.assert_array_equal(r_lava.spikes, r_ref.spikes)
    np.testing.assert_array_equal(r_lava.v, r_ref.v)
    np.testing.assert_array_equal(s_lava.refrac, s_ref.refrac)
    assert lava_runner.last_run.outcome == "ok"
    assert_clean()


def test_train_loops_in_one_network_equals_repeated_passes(cfg):
    rng = np.random.default_rng(2)
    T = 80
    frames = rng.random((T, 3600)) < 0.003
    labels = rng.integers(0, 7, T)
    w_ref = np.zeros((6, 3600))
    st = None
    spikes = []
    for i in range(3):
        r, st = ref.train_pass(frames, labels, w_ref, cfg, state=st, step0=5 + i * T)
        spikes.append(r.spikes)
    w_lava = np.zeros((6, 3600))
    runs, st_lava = lb.train_loops(frames, labels, w_lava, cfg, 3, step0=5)
    np.testing.assert_array_equal(w_lava, w_ref)
    for a, b in zip(runs, spikes):
        np.testing.assert_array_equal(a.spikes, b)
    np.testing.assert_array_equal(st_lava.v, st.v)


@pytest.mark.parametrize("bad", [np.zeros((6, 3600), np.float32), np.zeros((6, 3600)).tolist()])
def test_train_loops_refuses_weights_it_cannot_update_in_place(cfg, bad):
    # train_loops writes the learned weights back into w: like train_pass, it must refuse (before
    # starting Lava) what would lose them (a list) or round them (float32)
    frames = np.zeros((4, 3600), bool)
    with pytest.raises(UserError, match="float64 numpy array"):
        lb.train_loops(frames, np.zeros(4, int), bad, cfg, 2)


def pool_images(rng, T=10, H=40, W=30, b=10):
    imgs = rng.random((T, H, W)) < 0.93
    imgs[1] = True
    imgs[2] = False
    imgs[2, :b, :b] = True
    imgs[2, 0, 0] = False          # a block with b*b - 1 lit pixels ...
    imgs[3] = imgs[2]              # ... twice in a row (the fixed-point residual case)
    imgs[4] = False
    imgs[5] = False
    imgs[5, 13, 17] = True         # one lit pixel (Orpool's threshold)
    return imgs


ALL = (("and", "logic"), ("and", "neurons"), ("or", "logic"), ("or", "neurons"))


@pytest.mark.parametrize("tag", ["floating_pt", "fixed_pt"])
def test_pools_bit_exact_both_realizations(tag):
    """AndPool/OrPool as logic and as neurons (Lava's Sparse + LIF), one network per tag."""
    rng = np.random.default_rng(7)
    imgs = pool_images(rng)
    got = lb.pools(imgs, 10, ALL, tag=tag)
    for op, real in ALL:
        want = pooling.andpool(imgs, 10) if op == "and" else pooling.orpool(imgs, 10)
        assert want.any() and not want.all()
        np.testing.assert_array_equal(got[(op, real)], want, err_msg=f"{op} {real} {tag}")


@pytest.mark.parametrize("tag", ["floating_pt", "fixed_pt"])
def test_k_of_b2_andpool_numpy_logic_neurons_agree(tag):
    """The k-of-b^2 Andpool (and_fraction < 1): numpy == Lava logic == Lava neurons, for random
    frames and fractions (one network per fraction), with blocks at exactly k and k - 1 lit pixels,
    twice in a row (the fixed-point residual case, threshold 2k - 1 on weight 2)."""
    rng = np.random.default_rng(17 if tag == "floating_pt" else 18)
    AND = (("and", "logic"), ("and", "neurons"))
    for f in (0.9, float(rng.uniform(0.05, 0.99)), float(rng.uniform(0.5, 0.99))):
        b = int(rng.integers(3, 11))
        k = pooling.and_threshold(b, f)
        T, H, W = 8, 4 * b + int(rng.integers(0, b)), 3 * b + int(rng.integers(0, b))
        imgs = rng.random((T, H, W)) < rng.uniform(0.5, 1.0, (T, 1, 1))
        for t, n in ((1, k), (2, k - 1), (3, k - 1), (4, k), (5, b * b)):
            blk = np.zeros(b * b, bool)
            blk[rng.permutation(b * b)[:n]] = True
            imgs[t, :b, :b] = blk.reshape(b, b)
        got = lb.pools(imgs, b, AND, tag=tag, fraction=f)
        want = pooling.andpool(imgs, b, f)
        assert want[[1, 4, 5], 0, 0].all() and not want[[2, 3], 0, 0].any()
        for v in AND:
            np.testing.assert_array_equal(got[v], want, err_msg=f"{v} {tag} f={f} b={b} k={k}")


def test_pool_streams_frames_from_a_generator():
    rng = np.random.default_rng(8)
    imgs = pool_images(rng, T=8, H=20, W=40)
    consumed = []

    def gen():  # the source pulls frames one by one (in the Lava worker)
        for k in range(len(imgs)):
            consumed.append(k)
            yield imgs[k]

    got = lb.pool(gen(), 10, "and", num_frames=len(imgs), shape=(20, 40))
    np.testing.assert_array_equal(got, pooling.andpool(imgs, 10))
    assert consumed == []          # consumed in the Lava worker, not in this process


def test_full_pipeline_andpool_and_snn_float(cfg):
    rng = np.random.default_rng(4)
    T, side = 60, 120
    small = cfg.replace(roi_size=side)
    frames = lit_block_frames(rng, T, side, 0.02)   # a few fully lit 10x10 blocks per frame, some noise
    i10 = pooling.andpool(frames, 10).reshape(T, -1)
    w = trained_like(rng, N=i10.shape[1], per=20)
    want = ref.run(i10, w, small)
    run, got_i10 = lb.run_pipeline(frames, w, small, andpool="logic")
    np.testing.assert_array_equal(got_i10, i10)
    assert want.spikes.sum() >= 3
    np.testing.assert_array_equal(run.spikes, want.spikes)


def test_recording_streamed_through_the_pipeline(cfg):
    """Events -> frames (inside the source process) -> Andpool -> SNN equals numpy preprocessing
    followed by the reference."""
    from neuromap.events import Recording, make_events
    from neuromap.preprocess import preprocess

    rng = np.random.default_rng(11)
    T, side, x0, y0 = 40, 100, 30, 20
    ts, xs, ys = [], [], []
    for k in range(T):
        for _ in range(int(rng.integers(0, 3))):       # whole 10x10 blocks lit by events
            i, j = rng.integers(0, side // 10, 2)
            yy, xx = np.mgrid[i * 10:(i + 1) * 10, j * 10:(j + 1) * 10]
            ts.append(k * 40_000 + rng.integers(0, 40_000, yy.size))
            xs.append(xx.ravel() + x0)
            ys.append(yy.ravel() + y0)
        n = 60                                           # noise, also outside the ROI
        ts.append(k * 40_000 + rng.integers(0, 40_000, n))
        xs.append(rng.integers(0, 200, n))
        ys.append(rng.integers(0, 150, n))
    t = np.concatenate(ts)
    order = np.argsort(t, kind="stable")
    ev = make_events(t[order], np.concatenate(xs)[order], np.concatenate(ys)[order], np.zeros(t.size, np.int8))
    rec = Recording(ev, sensor_size=(200, 150), duration_us=T * 40_000)
    small = cfg.replace(roi=(x0, y0, side, side))
    pre = preprocess(rec, small)
    w = trained_like(rng, N=pre.flat.shape[1], per=15)
    want = ref.run(pre.flat, w, small)
    run, i10 = lb.run_recording(rec, w, small)
    np.testing.assert_array_equal(i10, pre.flat)
    assert want.spikes.sum() >= 2
    np.testing.assert_array_equal(run.spikes, want.spikes)


def test_bad_pool_realization_is_a_user_error():
    # bad frames, weights and labels: tests/test_backend_conformance.py, for every backend alike
    with pytest.raises(UserError, match="realization"):
        lb.pool(np.zeros((2, 20, 20), bool), 10, realization="magic")


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.integers(1, 6), st.integers(1, 9), st.floats(0.0, 1.0), st.integers(0, 2 ** 32 - 1))
def test_pool_fast_path_equals_numpy(b, hb, wb8, density, seed):
    """The AndPool/OrPool models' packed fast path (W % 8 == 0) equals neuromap.pooling, ragged
    borders included."""
    rng = np.random.default_rng(seed)
    H, W = hb * b + int(rng.integers(0, b)), 8 * wb8 * max(1, -(-b // 8))
    if W < b:
        return
    f = rng.random((H, W)) < density
    f[:b, :b] = True

    packed = np.packbits(f.reshape(-1))
    assert np.array_equal(pooling.pool_packed(packed, H, W, b, True), pooling.andpool(f[None], b)[0])
    assert np.array_equal(pooling.pool_packed(packed, H, W, b, False), pooling.orpool(f[None], b)[0])


def _block_recording(T, seed, side=200, b=10):
    """Events lighting whole b x b blocks of a side x side sensor, a few per 40 ms frame (so the
    I10 frames carry input), with the frames' host I10."""
    from neuromap.events import Recording, make_events

    rng = np.random.default_rng(seed)
    frames = np.zeros((T, side, side), bool)
    for k in range(T):
        for _ in range(int(rng.integers(0, 4))):
            i, j = rng.integers(0, side // b, 2)
            frames[k, i * b:(i + 1) * b, j * b:(j + 1) * b] = True
    k, y, x = np.nonzero(frames)
    ev = make_events(k * 40_000 + 1_000, x, y, np.ones_like(x))
    return Recording(ev, (side, side), T * 40_000), pooling.andpool(frames, b).reshape(T, -1)


def test_training_passes_in_one_network_equal_one_pass_each(cfg):
    """LavaPipeline.train_passes (every pass in one network, the host deciding after each whether
    the next runs) = the reference's train_pass per pass with the state carried over: weights
    after each pass, spikes and final state identical; it stops when told, and cleans up."""
    from neuromap.snn.lava_pipeline import LavaPipeline

    T = 60
    rec, i10 = _block_recording(T, seed=5)
    c = cfg.replace(roi=(0, 0, 200, 200))
    labels = np.random.default_rng(6).integers(0, 7, T)
    be = LavaPipeline("lava", rec, (0, 0, 200, 200), c, i10)
    assert be.one_network_training
    w_ref, st, ref_w, ref_s = np.zeros((6, 400)), None, [], []
    for i in range(2):
        r, st = ref.train_pass(i10, labels, w_ref, c, state=st, step0=i * T)
        ref_w.append(w_ref.copy())
        ref_s.append(r.spikes)
    seen = []
    w = np.zeros((6, 400))

    def after_pass(run):
        seen.append((run.spikes, w.copy()))
        return len(seen) < 2       # stop after 2 of the 5 allowed passes

    st_lava = be.train_passes(i10, labels, w, c, max_loops=5, after_pass=after_pass)
    assert len(seen) == 2 and be.info["runs"] == 1 and be.info["i10_equal_host"]
    assert (ref_w[0] > 0).sum() > 10
    for (s, wp), s_ref, w_r in zip(seen, ref_s, ref_w):
        np.testing.assert_array_equal(wp, w_r)
        np.testing.assert_array_equal(s, s_ref)
    np.testing.assert_array_equal(w, ref_w[1])
    np.testing.assert_array_equal(st_lava.v, st.v)
    np.testing.assert_array_equal(st_lava.refrac, st.refrac)
    assert be.info["weight_updates"] == 2 * int((i10.any(axis=1) & (labels > 0)).sum())
    assert_clean()


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 17), st.integers(1, 4), st.integers(1, 4), st.integers(0, 7), st.floats(0.0, 1.0),
       st.integers(0, 2**32 - 1))
def test_count_blocks_is_the_lit_count_of_each_block(b, h, w, extra, p, seed):
    """The k-of-b^2 pool models' block count (rows added whole, then strided columns, in a narrow
    unsigned type) equals the plain 4-D sum, for blocks up to 17 x 17 (289 > 255: the uint16 case)
    and images with rows and columns left over."""
    from neuromap.pooling import count_blocks
    rng = np.random.default_rng(seed)
    H, W = h * b + extra % b if b > 1 else h, w * b + extra % b if b > 1 else w
    img = (rng.random((H, W)) < p).astype(np.uint8)
    want = img[: h * b, : w * b].reshape(h, b, w, b).sum(axis=(1, 3))
    np.testing.assert_array_equal(count_blocks(img, b), want)


@pytest.mark.parametrize("b,H,W", [(10, 600, 600), (10, 607, 600), (2, 6, 8), (4, 8, 24), (6, 13, 48),
                                   (8, 16, 16), (12, 36, 24), (14, 28, 56)])
@pytest.mark.parametrize("p", [0.0, 0.002, 0.5, 0.95, 1.0])
def test_count_blocks_word_path_is_the_lit_count_of_each_block(b, H, W, p):
    """The word-wise path of ``count_blocks`` (even b <= 14, W a multiple of b and 8: rows added
    8 pixels per uint64, columns 2 per uint16) gives the plain 4-D sum's counts, in uint8, up to
    full blocks (b*b lit: the largest byte sums), with rows left over."""
    from neuromap.pooling import count_blocks
    rng = np.random.default_rng(b * 1000 + H + int(p * 100))
    img = (rng.random((H, W)) < p).astype(np.uint8)
    h, w = H // b, W // b
    want = img[: h * b, : w * b].reshape(h, b, w, b).sum(axis=(1, 3))
    got = count_blocks(img, b)
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, want)


def _recording_child(ctx, frames, b):
    """A packed source and a logic AndPool recording its output itself, 9 rows, blocks of 2 rows,
    flush points after time steps 1 + 3i; run 4 + 2 steps, then stopped: what the file holds and
    what ``Recorder.read`` refuses at each point."""
    from lava.magma.core.run_conditions import RunSteps
    from lava.magma.core.run_configs import Loihi2SimCfg

    from neuromap.lava_net.procs import procs

    T, H, W = frames.shape
    procs._PortRecording.BLOCK_BYTES = 2 * (H // b) * (W // b)  # two rows per block (the forked workers inherit it)
    src = procs.PackedFrameSource(shape=(H, W), frames=frames, num_frames=T)
    pool = procs.AndPool(in_shape=(H, W), block=b, packed=True, flat=True)
    src.s_out.connect(pool.s_in)
    rec = lb.Recorder(ctx, 9, flush_every=3, flush_offset=1)
    rec.own(pool, "s_out", "i10")
    path = rec.paths["i10"]

    def state():
        have = int(np.fromfile(path + ".rows", dtype=np.int64)[0])
        return have, np.load(path)[:have].copy()

    def refused(n):
        try:
            rec.read("i10", 0, n)
        except RuntimeError:
            return True
        return False

    out = {}
    pool.run(condition=RunSteps(num_steps=4), run_cfg=Loihi2SimCfg(select_tag="floating_pt"))
    out["after 4"] = state() + (refused(4), refused(5))     # 4 = 1 + 3: a flush point
    pool.run(condition=RunSteps(num_steps=2), run_cfg=Loihi2SimCfg(select_tag="floating_pt"))
    out["after 6"] = state() + (refused(6),)                 # 6: a full block of 2 rows, not a flush point
    pool.run(condition=RunSteps(num_steps=1), run_cfg=Loihi2SimCfg(select_tag="floating_pt"))
    out["after 7"] = state() + (refused(7),)                 # 7 = 1 + 2 * 3: a flush point
    pool.run(condition=RunSteps(num_steps=1), run_cfg=Loihi2SimCfg(select_tag="floating_pt"))
    out["after 8"] = state() + (refused(8),)                 # 8: buffered only
    pool.stop()                                              # stop writes the buffered rows
    out["stopped"] = state() + (refused(8), refused(9))
    return out


def test_self_recording_is_in_its_file_at_flush_points_blocks_and_stop():
    """A process's own recording (``SelfRecording``, rows buffered in the model and written in
    blocks): the file holds exactly the rows written so far (the ``.rows`` count) at each flush
    point, each full block and after ``stop``; rows not yet in the file are refused by
    ``Recorder.read``, never read as zeros; what is in the file is the Andpool of each frame."""
    rng = np.random.default_rng(7)
    frames = rng.random((12, 16, 16)) < 0.6
    frames[:, :4, :4] = True
    want = pooling.andpool(frames, 2).reshape(12, -1)
    out = lava_runner.run_supervised(_recording_child, frames, 2, deadline_s=120)
    expect = {"after 4": (4, False, True), "after 6": (6, False), "after 7": (7, False), "after 8": (7, True),
              "stopped": (8, False, True)}
    for key, (have, *refusals) in expect.items():
        got_have, rows, *got_refusals = out[key]
        assert (got_have, *got_refusals) == (have, *refusals), key
        np.testing.assert_array_equal(rows, want[:have], err_msg=key)
    assert_clean()


def _nets():
    """Networks with every kind of neuromap process the backends build (not run)."""
    from lava.proc.dense.process import Dense

    from neuromap.lava_net.procs import procs

    rng = np.random.default_rng(0)
    out = []
    for tag, neuron in (("floating_pt", "cond"), ("fixed_pt", "refr"), ("fixed_pt", "int")):
        src = procs.PackedFrameSource(shape=(20, 20), frames=np.zeros((3, 20, 20), bool))
        pool = procs.AndPool(in_shape=(20, 20), block=2, packed=True, flat=True, threshold=3)
        orp = procs.OrPool(in_shape=(20, 20), block=2, packed=True, flat=True)
        unp = procs.BitUnpack(shape=(20, 20))
        for p in (pool, orp, unp):
            src.s_out.connect(p.s_in)
        conn = Dense(weights=rng.integers(0, 3, (6, 100)))
        pool.s_out.connect(conn.s_in)
        if neuron == "cond":
            neu = procs.CondLIF(shape=(6,), dt=0.04, tau=0.1, tau_ge=0.05, v_rest=-0.065, v_exc=0.0, v_thresh=-0.05,
                                v_reset=-0.065, refractory_steps=2, reset_conductance=False)
        elif neuron == "refr":
            neu = procs.RefractoryLIF(shape=(6,), du=100, dv=100, vth=10, refractory_period=2)
        else:
            neu = procs.CondLIFInt(shape=(6,), params={})
        conn.a_out.connect(neu.a_in)
        sink = procs.SpikeSink(shape=(6,), buffer=3)
        neu.s_out.connect(sink.a_in)
        out.append((tag, neu))
    src = procs.FrameSource(shape=(100,), frames=np.zeros((3, 100), bool), labels=np.ones(3, int))
    alg = procs.Alg1Dense(weights=np.zeros((6, 100)), omega=1, alpha=0, sigma=1, beta=0, w_min=0, w_max=1, dt=0.04)
    src.s_out.connect(alg.s_in)
    src.label_out.connect(alg.label_in)
    neu = procs.CondLIF(shape=(6,), dt=0.04, tau=0.1, tau_ge=0.05, v_rest=-0.065, v_exc=0.0, v_thresh=-0.05,
                        v_reset=-0.065, refractory_steps=2, reset_conductance=False)
    alg.a_out.connect(neu.a_in)
    out.append(("floating_pt", neu))
    src = procs.FrameSource(shape=(100,), frames=np.zeros((3, 100), bool))
    fused = procs.DenseCondLIF(weights=np.ones((6, 100)), dt=0.04, tau=0.1, tau_ge=0.05, v_rest=-0.065, v_exc=0.0,
                               v_thresh=-0.05, v_reset=-0.065, refractory_steps=2, reset_conductance=False)
    src.s_out.connect(fused.s_in)
    out.append(("floating_pt", fused))
    return out


def test_sim_config_chooses_the_models_lavas_own_search_chooses():
    """``sim_config`` maps each neuromap process of a network to the model Lava's compiler would
    find and select for the tag (its search executes procs.py again per process; the map skips
    it), and leaves Lava's own processes (Dense) to the compiler."""
    from lava.magma.compiler.compiler_graphs import ProcGroupDiGraphs, find_processes
    from lava.magma.core.run_configs import Loihi2SimCfg

    from neuromap.lava_net.procs.procs import sim_config

    seen = set()
    for tag, net in _nets():
        cfg = sim_config(tag, net)
        procs_ = find_processes(net)
        ours = [p for p in procs_ if type(p).__module__ == "neuromap.lava_net.procs.procs"]
        assert set(cfg.exception_proc_model_map) == set(ours)
        for p in ours:
            lava = Loihi2SimCfg(select_tag=tag).select(p, ProcGroupDiGraphs._find_proc_models(p))
            assert cfg.exception_proc_model_map[p] is lava, (tag, type(p).__name__)
            seen.add(type(p).__name__)
    assert seen >= {"PackedFrameSource", "AndPool", "OrPool", "BitUnpack", "CondLIF", "RefractoryLIF", "CondLIFInt",
                    "SpikeSink", "FrameSource", "Alg1Dense", "DenseCondLIF"}


def test_dense_cond_lif_is_dense_then_cond_lif_step_for_step(tmp_path):
    """``DenseCondLIF(W)`` (synapses and neurons in one process, what a run without learning
    builds) against Lava's ``Dense(W) -> CondLIF`` after a k-of-b^2 AndPool, on dense random
    frames and weights, with the refractory period and the conductance reset: the same spikes, v
    and g at every step (the same float sum, delivered one step later as Dense delivers it); and so
    is the pipeline's float form, a latched AndPool (its image one step later) before a
    ``DenseCondLIF(delay=False)``, whose recorded Andpool output is the unlatched one a step later."""
    from lava.magma.core.run_conditions import RunSteps
    from lava.proc.dense.process import Dense

    from neuromap.lava_net.procs import procs

    rng = np.random.default_rng(5)
    T, H, b = 80, 40, 2
    N = (H // b) ** 2
    frames = rng.random((T, H, H)) < 0.6
    w = rng.uniform(0, 5, (6, N))
    kw = dict(dt=0.04, tau=0.1, tau_ge=0.05, v_rest=-0.065, v_exc=0.0, v_thresh=-0.05, v_reset=-0.065,
              refractory_steps=3, reset_conductance=True, start=1)
    got = {}
    for form in ("split", "fused", "latched"):
        src = procs.PackedFrameSource(shape=(H, H), frames=frames)
        pool = procs.AndPool(in_shape=(H, H), block=b, packed=True, flat=True, threshold=3, latch=form == "latched")
        src.s_out.connect(pool.s_in)
        pool.record("s_out", str(tmp_path / f"{form}-i10.npy"), "int8", T + 1)
        if form == "split":
            conn = Dense(weights=w)
            neu = procs.CondLIF(shape=(6,), **kw)
            pool.s_out.connect(conn.s_in)
            conn.a_out.connect(neu.a_in)
        else:
            neu = procs.DenseCondLIF(weights=w, delay=form == "fused", **kw)
            pool.s_out.connect(neu.s_in)
        for port in ("s_out", "v_out", "g_out"):
            neu.record(port, str(tmp_path / f"{form}-{port}.npy"), "int8" if port == "s_out" else "float64", T + 1)
        neu.run(condition=RunSteps(num_steps=T + 1), run_cfg=procs.sim_config("floating_pt", neu))
        neu.stop()
        got[form] = {p: np.load(tmp_path / f"{form}-{p}.npy") for p in ("i10", "s_out", "v_out", "g_out")}
    for form in ("fused", "latched"):
        for k in ("s_out", "v_out", "g_out"):
            np.testing.assert_array_equal(got[form][k], got["split"][k], err_msg=f"{form} {k}")
    assert got["fused"]["s_out"].sum() > 20
    i10, late = got["split"]["i10"], got["latched"]["i10"]
    assert i10[:T].any() and not late[0].any()
    np.testing.assert_array_equal(late[1:], i10[:T])
