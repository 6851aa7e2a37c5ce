r"""Backend ``lava``: the SNN as Lava processes on Lava's CPU simulator, floating point.

The network (``Loihi2SimCfg(select_tag="floating_pt")``)::

    FrameSource(I10 frames) --s--> DenseCondLIF(W: Dense and CondLIF in one process, records itself)
    FrameSource(I10 frames, leg labels) --s--> Alg1Dense(W, Algorithm 1) --a--> CondLIF(6)   (training)
                                  \--label-------------^

``CondLIF``'s float model is the numpy reference's update, same expressions in the same order
(:mod:`neuromap.lava_net.procs.procs`), and ``Alg1Dense`` is the reference's Algorithm 1
(:mod:`neuromap.lava_net.procs.procs`), so spikes are identical to
:mod:`neuromap.snn.reference` and learned weights equal it to the last bit (``train_pass`` sums
the drive the same way the reference does; ``run`` sums as Lava's own ``Dense`` does, which may
differ from the reference's matrix product in the last bit of v). Lava's ``Dense`` (and
``DenseCondLIF``) delivers on step t+1 what it received on step t, so the neuron idles for that
first step (``start=1``) and the traces are read from step 2 on: step k of the result is frame k,
exactly like the reference.

Every network runs in a supervised child process group (:func:`neuromap.lava_net.runner.run_supervised`):
errors come back as one-line :class:`~neuromap.lava_runner.LavaRunError` s, nothing is left
behind. Outputs (spikes, v, g) are written by the neuron process itself into ``.npy`` files
(:class:`~neuromap.lava_net.procs.procs.SelfRecording`), never through ``Monitor``/``Var.get``
(Lava moves Var data one value per message) and without a sink process (each Lava process costs a
handshake every step). Cost: see benchmarks/README.md ("Lava at its own speed limit"), measured:
~0.2-0.4 s to build, compile and start a network once Lava is imported, then ~1,000 steps/s for
the pipeline on the 2-core machine. A training loop of L passes pays the start-up L times;
:func:`train_loops` runs several passes in one network instead.

Also here: :func:`pool` (Andpool/Orpool in Lava, as logic or as neurons) and :func:`run_pipeline`
(frames -> Andpool -> SNN in one Lava network, streaming the frames).
"""
from __future__ import annotations

import numpy as np

from neuromap.config import ModelConfig, window_us
from neuromap.errors import UserError
from neuromap.lava_net.runner import deadline_for, run_supervised
from neuromap.snn.backend import SnnRun, as_frames, as_labels, as_trainable_weights, as_weights
from neuromap.snn.model import NeuronState

TAG = "floating_pt"
LEAD = 1  # Lava steps between a frame leaving the source and its drive reaching the neuron


def neuron_kwargs(cfg: ModelConfig) -> dict:
    return dict(dt=cfg.dt, tau=cfg.tau, tau_ge=cfg.tau_ge, v_rest=cfg.v_rest, v_exc=cfg.v_exc,
                v_thresh=cfg.v_thresh, v_reset=cfg.v_reset, refractory_steps=cfg.refractory_steps,
                reset_conductance=cfg.reset_conductance)


# ---------------------------------------------------------------------------------------------
# the network (runs in the supervised child)

class Recorder:
    """File-backed recordings of a network, in the supervised run's private folder.

    ``flush_every``/``flush_offset``: for a network run in several ``run`` calls and read between
    them, the time steps after which the processes' own recordings must be in their files (see
    :class:`~neuromap.lava_net.procs.procs.SelfRecording`); without, they are complete at the
    last step."""

    def __init__(self, ctx, steps: int, flush_every: int = 0, flush_offset: int = 0):
        self.dir = ctx.workdir
        self.steps = int(steps)
        self.flush = (int(flush_every), int(flush_offset))
        self.paths = {}
        self._own = set()

    def add(self, port, shape, key: str, dtype: str = "int8"):
        from neuromap.lava_net.procs.procs import SpikeSink

        path = str(self.dir / f"rec-{key}.npy")
        sink = SpikeSink(shape=tuple(shape), buffer=self.steps, path=path, dtype=dtype, name=f"rec_{key}")
        port.connect(sink.a_in)
        self.paths[key] = path
        return sink

    def own(self, proc, port: str, key: str, dtype: str = "int8"):
        """Record ``proc``'s out-port ``port`` in ``proc`` itself
        (:class:`~neuromap.lava_net.procs.procs.SelfRecording`: no sink process)."""
        path = str(self.dir / f"rec-{key}.npy")
        proc.record(port, path, dtype, self.steps, *self.flush)
        self.paths[key] = path
        self._own.add(key)

    def read(self, key: str, lead: int = 0, length: int | None = None) -> np.ndarray:
        """Rows ``lead`` .. ``lead + length`` (to the end without ``length``) of recording ``key``;
        a process's own recording must hold them already (``RuntimeError`` otherwise: rows that
        were never written are not read as zeros)."""
        mm = np.load(self.paths[key], mmap_mode="r")
        end = len(mm) if length is None else lead + length
        if key in self._own:
            have = int(np.fromfile(self.paths[key] + ".rows", dtype=np.int64)[0])
            if have < min(end, len(mm)):
                raise RuntimeError(f"recording {key!r}: rows up to {end} asked for, {have} written")
        return np.array(mm[lead:] if length is None else mm[lead:lead + length])

def _snn_child(ctx, frames, w, cfg: ModelConfig, state: NeuronState, labels, step0: int, learn: bool,
               loops: int = 1):
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config

    from neuromap.lava_net.procs.procs import FrameSource
    from neuromap.lava_net.procs.procs import Alg1Dense
    from neuromap.lava_net.procs.procs import CondLIF

    T = len(frames)
    n, N = w.shape
    total = T * loops
    steps = total + LEAD
    if loops == 1:
        src_frames, src_labels = frames, labels
    else:  # the recording looped, streamed (never copied `loops` times)
        src_frames = (frames[k % T] for k in range(total))
        src_labels = None if labels is None else _Looped(labels, loops)
    src = FrameSource(shape=(N,), frames=src_frames, num_frames=total, labels=src_labels, name="frames")
    w_path = str(ctx.workdir / "weights.npy")
    if learn:
        conn = Alg1Dense(weights=w, omega=cfg.omega, alpha=cfg.alpha, sigma=cfg.sigma, beta=cfg.beta,
                         w_min=cfg.w_min, w_max=cfg.w_max, dt=cfg.dt, step0=step0, lead=0,
                         dump_path=w_path, dump_at=steps, name="alg1")
        src.label_out.connect(conn.label_in)
        neu = CondLIF(shape=(n,), v=state.v, g=state.g, refrac=state.refrac, start=LEAD, name="neurons",
                      **neuron_kwargs(cfg))
        src.s_out.connect(conn.s_in)
        conn.a_out.connect(neu.a_in)
    else:
        neu = float_snn(w, cfg, start=LEAD, v=state.v, g=state.g, refrac=state.refrac)
        src.s_out.connect(neu.s_in)
    rec = Recorder(ctx, steps)
    rec.own(neu, "s_out", "spikes")
    rec.own(neu, "v_out", "v", "float64")
    rec.own(neu, "g_out", "g", "float64")
    neu.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(TAG, neu))
    out = {
        "spikes": rec.read("spikes", LEAD).astype(bool),
        "v": rec.read("v", LEAD),
        "g": rec.read("g", LEAD),
        "state": (neu.v.get().copy(), neu.g.get().copy(), neu.refrac.get().astype(np.int64)),
    }
    if learn:
        out["w"] = np.load(w_path)
    ctx.deliver(out)
    neu.stop()


class _Looped:
    """labels[k % T] without copying (indexable, what FrameSource reads)."""

    def __init__(self, labels, loops):
        self._l, self._T = labels, len(labels)

    def __getitem__(self, k):
        return self._l[k % self._T]


def _state_from(out, state: NeuronState | None) -> NeuronState:
    v, g, r = out["state"]
    if state is None:
        return NeuronState(v, g, r)
    state.v, state.g, state.refrac = v, g, r
    return state


# ---------------------------------------------------------------------------------------------
# public API (same signatures as neuromap.snn.reference)

def run(frames: np.ndarray, w: np.ndarray, cfg: ModelConfig, state: NeuronState | None = None, *,
        deadline_s: float | None = None) -> SnnRun:
    """Run the SNN with fixed weights ``w`` (n, N) over ``frames`` (T, N) bool (or (T, H, W)) in
    Lava (float). Like the reference, a given ``state`` is advanced in place."""
    s = as_frames(frames, cfg)
    w = as_weights(w, cfg)
    st = state.copy() if state is not None else NeuronState.initial(cfg)
    T = len(s)
    if T == 0:
        return SnnRun(np.zeros((0, cfg.n_neurons), bool), np.zeros((0, cfg.n_neurons)), np.zeros((0, cfg.n_neurons)))
    out = run_supervised(_snn_child, s, w, cfg, st, None, 0, False,
                         deadline_s=deadline_s or deadline_for(T), label="Lava SNN run (float)")
    _state_from(out, state)
    return SnnRun(out["spikes"], out["v"], out["g"])


def train_pass(frames: np.ndarray, labels: np.ndarray, w: np.ndarray, cfg: ModelConfig, *,
               state: NeuronState | None = None, step0: int = 0,
               deadline_s: float | None = None) -> tuple[SnnRun, NeuronState]:
    """One pass of Algorithm 1 inside the Lava network (``Alg1Dense``), same semantics as
    :func:`neuromap.snn.reference.train_pass`: ``w`` is updated in place, the run and the final
    neuron state are returned."""
    s = as_frames(frames, cfg)
    as_trainable_weights(w, cfg)
    lab = as_labels(labels, len(s))
    st = state.copy() if state is not None else NeuronState.initial(cfg)
    T = len(s)
    if T == 0:
        return SnnRun(np.zeros((0, cfg.n_neurons), bool), np.zeros((0, cfg.n_neurons)),
                      np.zeros((0, cfg.n_neurons))), (state or st)
    out = run_supervised(_snn_child, s, w.copy(), cfg, st, lab, int(step0), True,
                         deadline_s=deadline_s or deadline_for(T), label="Lava training pass (float)")
    w[...] = out["w"]
    return SnnRun(out["spikes"], out["v"], out["g"]), _state_from(out, state)


def train_loops(frames: np.ndarray, labels: np.ndarray, w: np.ndarray, cfg: ModelConfig, loops: int, *,
                state: NeuronState | None = None, step0: int = 0,
                deadline_s: float | None = None) -> tuple[list[SnnRun], NeuronState]:
    """``loops`` passes of Algorithm 1 over the same recording in ONE Lava network (one start-up
    instead of ``loops``): equal to calling :func:`train_pass` ``loops`` times with
    ``step0 + i*T``. Returns one :class:`SnnRun` per pass and the final state; ``w`` in place."""
    s = as_frames(frames, cfg)
    as_trainable_weights(w, cfg)
    lab = as_labels(labels, len(s))
    loops = int(loops)
    if loops < 1:
        raise UserError("loops must be >= 1")
    st = state.copy() if state is not None else NeuronState.initial(cfg)
    T = len(s)
    out = run_supervised(_snn_child, s, w.copy(), cfg, st, lab, int(step0), True, loops,
                         deadline_s=deadline_s or deadline_for(T * loops), label="Lava training (float)")
    w[...] = out["w"]
    runs = [SnnRun(out["spikes"][i * T:(i + 1) * T], out["v"][i * T:(i + 1) * T], out["g"][i * T:(i + 1) * T])
            for i in range(loops)]
    return runs, _state_from(out, state)


def describe_mapping(cfg: ModelConfig, w: np.ndarray) -> dict:
    """The Loihi mapping of this model (parameters, quantization report, resource table); the
    float backend runs the paper's equations, the numbers say what the chip version costs. A model
    the mapping cannot represent (decays beyond 12 bits, a threshold below one unit) runs all the
    same: ``{"available": False, "reason": ...}`` (tau_ge = 1000 s was refused outright before)."""
    from neuromap.loihi.resources import describe

    backend = "lava (floating_pt: exact conductance model; mapping shown for the Loihi target)"
    w = as_weights(w, cfg)
    try:
        d = describe(cfg, w)
    except UserError as exc:
        return {"backend": backend, "available": False,
                "reason": f"no Loihi mapping (this float run does not need one): {exc}"}
    d["backend"] = backend
    return d


def describe(cfg: ModelConfig, w: np.ndarray) -> dict:
    """What this backend runs, with the Loihi mapping of the model (:func:`describe_mapping`)."""
    return {"backend": "lava (floating_pt)", "arithmetic": "float", "mapping": describe_mapping(cfg, w)}


# ---------------------------------------------------------------------------------------------
# pooling and the whole pipeline in Lava

def _pool_procs(H: int, W: int, b: int, op: str, realization: str, tag: str, packed_src, k: int | None = None,
                latch: bool = False):
    """Build the pooling stage after a (packed) source port; return (out port, lead steps, the
    pooling process when it can record its own output (logic), else None). ``k`` (Andpool): lit
    pixels that light a block (:func:`neuromap.pooling.and_threshold`), None = b*b (the AND).
    ``latch`` (logic only): the AndPool sends each pooled image one step later (lead 1), so that
    the SNN after it, then without a synaptic delay of its own, gets its input without waiting
    for the pooling (:func:`float_snn`)."""
    from neuromap.lava_net.procs.procs import BitUnpack
    from neuromap.lava_net.procs.procs import AndPool, OrPool

    k = b * b if k is None or op != "and" else int(k)
    if realization == "logic":
        if op == "and":
            pool = AndPool(in_shape=(H, W), block=b, packed=True, flat=True, threshold=k, latch=latch, name="andpool")
        else:
            pool = OrPool(in_shape=(H, W), block=b, packed=True, flat=True, latch=latch, name="orpool")
        packed_src.connect(pool.s_in)
        return pool.s_out, 1 if latch else 0, pool
    if realization != "neurons":
        raise UserError(f"pool realization must be 'logic' or 'neurons', got {realization!r}")
    import scipy.sparse as sp
    from lava.proc.lif.process import LIF
    from lava.proc.sparse.process import Sparse

    h, w_ = H // b, W // b
    # one neuron per block; unit synapses from its b*b pixels (a ragged border is not connected)
    rows, cols = [], []
    for i in range(h):
        for j in range(w_):
            rr, cc = np.meshgrid(np.arange(i * b, (i + 1) * b), np.arange(j * b, (j + 1) * b), indexing="ij")
            cols.append((rr * W + cc).reshape(-1))
            rows.append(np.full(b * b, i * w_ + j))
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    fixed = tag == "fixed_pt"
    # AND (k of b^2 lit pixels; k = b^2 the paper's AND): the neuron fires iff its block's count >= k.
    # Fixed point: weight 2 per pixel and threshold 2 k - 1 (<< 6): Loihi's largest voltage
    # decay (dv = 4095) leaves v/4096 of the last step, which a threshold of k - 1 with unit
    # weights would let through on a second frame with k - 1 lit pixels
    # (k = 100: v = trunc(99*64 / 4096) + 99*64 = 6337 > 99 << 6; tested in tests/test_lava.py); with
    # weight 2, k - 1 lit pixels give at most 128 (k - 1) (1 + 1/4095) < 128 k - 64 for k < 2048
    # and k lit pixels 128 k > (2 k - 1) << 6.
    wv = 2 if (fixed and op == "and") else 1
    conn = Sparse(weights=sp.csr_matrix((np.full(rows.size, wv, dtype=float), (rows, cols)), shape=(h * w_, H * W)),
                  num_message_bits=8, name=f"{op}pool_synapses")
    if fixed:
        vth = (2 * k - 1) if op == "and" else 0
        neu = LIF(shape=(h * w_,), du=4095, dv=4095, vth=vth, name=f"{op}pool_neurons")
    else:
        vth = (k - 0.5) if op == "and" else 0.5
        neu = LIF(shape=(h * w_,), du=1.0, dv=1.0, vth=vth, name=f"{op}pool_neurons")
    unpack = BitUnpack(shape=(H, W), out_shape=(H * W,), name=f"{op}pool_unpack")
    packed_src.connect(unpack.s_in)
    unpack.s_out.connect(conn.s_in)
    conn.a_out.connect(neu.a_in)
    return neu.s_out, 1, None


def _pool_child(ctx, frames, T, H, W, b, variants, tag, k=None):
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config

    from neuromap.lava_net.procs.procs import PackedFrameSource

    src = PackedFrameSource(shape=(H, W), frames=frames, num_frames=T, name="frames")
    n_out = (H // b) * (W // b)
    leads = [_pool_procs(H, W, b, op, real, tag, src.s_out, k) for op, real in variants]
    steps = T + max(lead for _, lead, _ in leads)
    rec = Recorder(ctx, steps)
    for (op, real), (port, _, proc) in zip(variants, leads):
        if proc is not None:
            rec.own(proc, "s_out", f"{op}_{real}")
        else:
            rec.add(port, (n_out,), f"{op}_{real}")
    src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(tag, src))
    out = {(op, real): rec.read(f"{op}_{real}", lead, T).astype(bool).reshape(T, H // b, W // b)
           for (op, real), (_, lead, _) in zip(variants, leads)}
    ctx.deliver(out)
    src.stop()


def _pool_input(images, num_frames, shape):
    if isinstance(images, np.ndarray):
        if images.ndim != 3:
            raise UserError(f"pool needs images (T, H, W), got shape {images.shape}")
        return images.shape
    if num_frames is None or shape is None:
        raise UserError("pool of an iterable needs num_frames and shape")
    return int(num_frames), int(shape[0]), int(shape[1])


def pools(images, block: int, variants=(("and", "logic"), ("and", "neurons"), ("or", "logic"), ("or", "neurons")),
          *, tag: str = TAG, num_frames: int | None = None, shape: tuple[int, int] | None = None,
          deadline_s: float | None = None, fraction: float = 1.0) -> dict:
    """Several pooling stages fed by one streaming source in one Lava network: returns
    ``{(op, realization): (T, H//b, W//b) bool}``; ``fraction``: the Andpools'. See :func:`pool`."""
    from neuromap.pooling import and_threshold

    variants = tuple((str(op), str(real)) for op, real in variants)
    for op, real in variants:
        if op not in ("and", "or"):
            raise UserError(f"pool op must be 'and' or 'or', got {op!r}")
        if real not in ("logic", "neurons"):
            raise UserError(f"pool realization must be 'logic' or 'neurons', got {real!r}")
    if tag not in ("floating_pt", "fixed_pt"):
        raise UserError(f"tag must be 'floating_pt' or 'fixed_pt', got {tag!r}")
    T, H, W = _pool_input(images, num_frames, shape)
    b = int(block)
    try:
        k = and_threshold(b, fraction)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if T == 0:
        return {v: np.zeros((0, H // b, W // b), dtype=bool) for v in variants}
    return run_supervised(_pool_child, images, T, H, W, b, variants, tag, k,
                          deadline_s=deadline_s or deadline_for(T, steps_per_s=10.0),
                          label=f"Lava pooling ({tag})")


def pool(images, block: int, op: str = "and", *, realization: str = "logic", tag: str = TAG,
         num_frames: int | None = None, shape: tuple[int, int] | None = None,
         deadline_s: float | None = None, fraction: float = 1.0) -> np.ndarray:
    """Andpool (``op="and"``) or Orpool (``"or"``) of binary images (T, H, W) in Lava.

    ``realization="logic"``: the ``AndPool``/``OrPool`` logic processes; ``"neurons"``: one Lava
    ``LIF`` neuron per block fed by Lava's ``Sparse`` connection with unit weights from its pixels,
    full decay each step, threshold just under k = :func:`neuromap.pooling.and_threshold` (block,
    ``fraction``) (AND; k = b*b for fraction 1) or just over 0 (OR). ``images`` may be an
    iterable of frames (then give ``num_frames`` and ``shape``): frames are streamed, packed."""
    return pools(images, block, ((op, realization),), tag=tag, num_frames=num_frames, shape=shape,
                 deadline_s=deadline_s, fraction=fraction)[(op, realization)]


def float_snn(w, cfg: ModelConfig, *, start: int, v=None, g=None, refrac=None, delay: bool = True):
    """The float SNN of a run (no learning): ``DenseCondLIF(W)``, Lava's ``Dense`` and the
    conductance neuron in one process (same spikes as ``Dense -> CondLIF``, one process and its
    per-step handshake fewer: benchmarks/README.md). Connect the I10 image to its ``s_in``.
    ``delay=False`` drops Dense's one-step synaptic delay, for an input that already arrives a step
    late (a latched AndPool, :func:`_pool_procs`): the same step-by-step timing end to end."""
    from neuromap.lava_net.procs.procs import DenseCondLIF

    return DenseCondLIF(weights=w, delay=delay, v=v, g=g, refrac=refrac, start=start, name="neurons",
                        **neuron_kwargs(cfg))


def record(rec: Recorder, i10_port, pool_proc, n_i10: int, neu, traces) -> None:
    """Record a pipeline's I10 (``i10``), spikes (``spikes``) and neuron ``traces`` ((key, port,
    dtype)) in the processes that compute them: the logic Andpool and the neuron write their own
    outputs (:class:`~neuromap.lava_net.procs.procs.SelfRecording`); only Lava's own LIF (the
    Andpool as neurons) needs a sink. Measured: a separate recording process cost ~0.5x of the
    whole network's time (``benchmarks/test_bench_lava_floor.py``)."""
    if pool_proc is not None:
        rec.own(pool_proc, "s_out", "i10")
    else:
        rec.add(i10_port, (n_i10,), "i10")
    rec.own(neu, "s_out", "spikes")
    for key, port, dt_ in traces:
        rec.own(neu, port, key, dt_)


def _pipeline_child(ctx, frames, T, H, W, w, cfg: ModelConfig, realization: str, tag: str, fixed_params):
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config
    from lava.proc.dense.process import Dense

    from neuromap.lava_net.procs.procs import PackedFrameSource
    from neuromap.lava_net.procs.procs import RefractoryLIF

    b = cfg.and_block
    n = cfg.n_neurons
    src = PackedFrameSource(shape=(H, W), frames=frames, num_frames=T, name="frames")
    # float: the logic AndPool latched, the SNN without its own delay (the same timing, the stages
    # in parallel: benchmarks/README.md)
    latch = fixed_params is None and realization == "logic"
    i10_port, lead_pool, pool_proc = _pool_procs(H, W, b, "and", realization, tag, src.s_out, cfg.and_threshold,
                                                 latch=latch)
    lead = lead_pool + (0 if latch else LEAD)
    steps = T + lead
    rec = Recorder(ctx, steps)
    if fixed_params is None:
        neu = float_snn(w, cfg, start=lead, delay=not latch)
        i10_port.connect(neu.s_in)
        traces = (("v", "v_out", "float64"), ("g", "g_out", "float64"))
    else:
        mant, m = fixed_params
        conn = Dense(weights=mant, weight_exp=m["weight_exp"], num_weight_bits=m["num_weight_bits"], name="synapses")
        neu = RefractoryLIF(shape=(n,), du=m["du"], dv=m["dv"], vth=m["vth"],
                            refractory_period=m["refractory_steps"], reset_current=m["reset_current"], start=lead, name="neurons")
        traces = (("v", "v_out", "int64"), ("u", "u_out", "int64"))
        i10_port.connect(conn.s_in)
        conn.a_out.connect(neu.a_in)
    record(rec, i10_port, pool_proc, (H // b) * (W // b), neu, traces)
    neu.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(tag, neu))
    out = {"spikes": rec.read("spikes", lead).astype(bool), "i10": rec.read("i10", lead_pool, T).astype(bool)}
    for key, _, _ in traces:
        out[key] = rec.read(key, lead)
    ctx.deliver(out)
    neu.stop()


def run_pipeline(frames, w: np.ndarray, cfg: ModelConfig, *, andpool: str = "logic", fixed: bool = False,
                 num_frames: int | None = None, shape: tuple[int, int] | None = None,
                 driving_force="calibrated", deadline_s: float | None = None) -> tuple[SnnRun, np.ndarray]:
    """Frames (T, H, W) of the ROI (or an iterable of them, streamed) -> Andpool -> SNN, all in one
    Lava network. Returns the SNN run (step k = frame k) and the I10 frames (T, N) the SNN got.
    ``fixed=True`` runs the Loihi fixed-point mapping (``fixed_pt``) instead of the float model."""
    if isinstance(frames, np.ndarray):
        if frames.ndim != 3:
            raise UserError(f"run_pipeline needs frames (T, H, W), got shape {frames.shape}")
        T, H, W = frames.shape
    else:
        if num_frames is None or shape is None:
            raise UserError("run_pipeline of an iterable needs num_frames and shape")
        T, (H, W) = int(num_frames), (int(shape[0]), int(shape[1]))
    N = (H // cfg.and_block) * (W // cfg.and_block)
    w = as_weights(w, cfg, N)
    tag = "fixed_pt" if fixed else TAG
    fixed_params = None
    m = None
    if fixed:
        from neuromap.loihi.mapping import map_model

        m = map_model(cfg, w, driving_force=driving_force, firing_check=True)
        fixed_params = (m.quantize(w), m.to_dict())
    out = run_supervised(_pipeline_child, frames, T, H, W, w, cfg, andpool, tag, fixed_params,
                         deadline_s=deadline_s or deadline_for(T, steps_per_s=10.0),
                         label=f"Lava pipeline ({andpool} Andpool, {tag})")
    if fixed:
        run_ = SnnRun(out["spikes"], m.volts(out["v"]), m.conductance(out["u"]), raw={"u": out["u"], "v": out["v"]})
    else:
        run_ = SnnRun(out["spikes"], out["v"], out["g"])
    return run_, out["i10"]


def run_recording(rec, w: np.ndarray, cfg: ModelConfig, roi=None, *, andpool: str = "logic", fixed: bool = False,
                  chunk_events: int = 500_000, driving_force="calibrated",
                  deadline_s: float | None = None) -> tuple[SnnRun, np.ndarray]:
    """A :class:`~neuromap.events.Recording` through the whole Lava pipeline, streaming: events are
    framed chunk by chunk (:func:`neuromap.frames.binning.iter_frames`, frame k = [k dt, (k+1) dt) from
    t = 0) inside the source process, cropped to ``roi`` (default: the model's, ``"auto"`` found
    from the activity), Andpooled and fed to the SNN; no frame stack is ever built. Returns the
    SNN run and the I10 frames (T, N) it received."""
    from neuromap.frames.binning import iter_frames, n_frames
    from neuromap.frames.roi import auto_roi, check_roi

    win = window_us(cfg.dt)
    roi = cfg.roi if roi is None else roi
    if roi == "auto":
        roi = auto_roi(rec.events, rec.sensor_size, size=cfg.roi_size, block=cfg.and_block, window_us=win)
    x0, y0, rw, rh = check_roi(roi, rec.sensor_size, cfg.and_block)
    T = n_frames(rec.duration_us, win)
    ev = rec.events
    step = max(1, int(chunk_events))
    chunks = (ev[i:i + step] for i in range(0, len(ev), step))
    frames = iter_frames(chunks, rec.sensor_size, win, roi=(x0, y0, rw, rh), num_frames=T)
    return run_pipeline(frames, w, cfg, andpool=andpool, fixed=fixed, num_frames=T, shape=(rh, rw),
                        driving_force=driving_force, deadline_s=deadline_s)
