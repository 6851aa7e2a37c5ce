r"""One Lava network from events to output spikes: what ``--backend lava|lava-fixed`` runs.

For ``imitate``, ``train`` and ``validate`` with a Lava backend and ``--andpool logic|neurons``
(default ``logic``), a single Lava network runs the whole test or training pass::

    PackedFrameSource --packed ROI frame--> Andpool (logic | neurons) --I10--> SNN (records itself)
     (frames the events            (AndPool process, or Sparse + LIF)        |
      itself, in its own                                                   (training: the leg
      Lava process)                                                         label of each frame)

- **Source**: the recording's events (in memory) are framed chunk by chunk *inside the source's
  Lava process* (:func:`neuromap.frames.binning.iter_frames`, frame k = [k dt, (k+1) dt), cropped
  to the model's ROI), packed 1 bit per pixel. No frame stack is built; a training loop of L
  passes frames the events again each pass.
- **Andpool**: ``logic`` is the ``AndPool`` process (CMOS logic, same step), ``neurons`` is one
  Lava ``LIF`` per 10x10 block behind Lava's ``Sparse`` (one step later); see
  :func:`neuromap.snn.lava_float.pool`. ``--andpool host`` is the explicit alternative: numpy pools
  on the host (:mod:`neuromap.preprocess`) and the Lava network starts at the I10 frames.
- **SNN**: float (``lava``: ``DenseCondLIF``, Lava's ``Dense`` and ``CondLIF`` in one process,
  after a latched logic AndPool that holds the synaptic delay instead of Dense; or ``Alg1Dense`` +
  ``CondLIF`` learning Algorithm 1) or
  fixed point (``lava-fixed``: the Loihi 1 CUBA mapping, ``Dense`` + ``RefractoryLIF``, or Lava's
  learning engine ``LearningDense`` + ``LabelLIF``), as in :mod:`neuromap.snn.lava_float` and
  :mod:`neuromap.snn.lava_fixed`; every delay the Andpool adds is absorbed (the neuron idles for
  ``start`` steps, the labels are delayed by the Andpool's lead), so step k of the result is frame
  k, exactly as with host pooling.

The leg labels that drive training come from the host's leg estimator (the paper's Gaussian
classifier on I_body, which is not part of the SNN); the host also pools with numpy once for that
estimator and for the energy counts, and every run checks that the I10 frames the Lava Andpool
produced are identical to the host's (``i10_equal_host`` in the run's ``lava`` info).

:class:`LavaPipeline` wraps this as a backend object (``run``, ``train_pass``, and for ``lava``
``train_passes``: every pass of a training in one network, the host's convergence check between
passes) for :func:`neuromap.task.training.train` and the workflows; ``info`` says which Andpool form ran, how
many Lava processes the network had, and the learning counters the Lava run counted.
"""
from __future__ import annotations

import numpy as np

from neuromap.config import ModelConfig, window_us
from neuromap.errors import ToolError, UserError
from neuromap.lava_net.runner import deadline_for, run_supervised
from neuromap.snn.backend import SnnRun, as_weights
from neuromap.snn.lava_float import LEAD, Recorder, _pool_procs, float_snn, neuron_kwargs, record
from neuromap.lava_net.streams import DelayedLabels, EventFrames
from neuromap.snn.model import NeuronState

ANDPOOL_FORMS = ("logic", "neurons", "host")
DEFAULT_ANDPOOL = "logic"
LAVA_BACKENDS = ("lava", "lava-fixed")


def check_andpool(form: str) -> str:
    if form not in ANDPOOL_FORMS:
        raise UserError(f"--andpool must be one of {', '.join(ANDPOOL_FORMS)}, got {form!r}")
    return form


def _net_child(ctx, frames: EventFrames, T: int, loops: int, andpool: str, cfg: ModelConfig, fixed: dict | None,
               w, init, labels, step0: int, session: bool = False):
    """Build and run the network (in the supervised child); see the module docstring. With
    ``session`` (float training only): up to ``loops`` passes in this one network, run one pass at a
    time; after each, its spikes, traces, I10 and weights go to the supervisor (``ctx.part``), whose
    answer says whether the next pass runs."""
    from lava.magma.compiler.compiler_graphs import find_processes
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config

    from neuromap.lava_net.procs.procs import PackedFrameSource

    H, W = frames.roi[3], frames.roi[2]
    b = cfg.and_block
    n, N = cfg.n_neurons, (H // b) * (W // b)
    tag = "fixed_pt" if fixed is not None else "floating_pt"
    learn = labels is not None
    # a float run without learning: the logic AndPool latched and the SNN without its own delay
    # (lava_float.float_snn: the same timing, the stages in parallel)
    latch = fixed is None and not learn and andpool == "logic"
    lead_pool = 0 if andpool == "logic" and not latch else 1
    total = T * loops
    lead = lead_pool + (0 if latch else LEAD)
    steps = total + lead
    frames.tail = lead_pool  # the source also sends the steps the labels are delayed by
    lab = None if not learn else DelayedLabels(labels, loops, lead_pool)
    src = PackedFrameSource(shape=(H, W), frames=frames, num_frames=total + lead_pool, labels=lab,
                            label_width=n if fixed is not None else 1, name="frames")
    i10_port, lp, pool_proc = _pool_procs(H, W, b, "and", andpool, tag, src.s_out, cfg.and_threshold, latch=latch)
    assert lp == lead_pool
    # a session is read after each pass: pass p ends at time step lead + (p + 1) T
    rec = Recorder(ctx, steps, flush_every=T if session else 0, flush_offset=lead)
    exceptions, extra = {}, {}
    u0, v0, r0 = init
    if fixed is None:
        from neuromap.lava_net.procs.procs import CondLIF

        if learn:
            from neuromap.lava_net.procs.procs import Alg1Dense

            dump = dict(dump_path=str(ctx.workdir / "w-{}.npy"), dump_every=T) if session else dict(
                dump_path=str(ctx.workdir / "weights.npy"), dump_at=steps)
            conn = Alg1Dense(weights=w, omega=cfg.omega, alpha=cfg.alpha, sigma=cfg.sigma, beta=cfg.beta,
                             w_min=cfg.w_min, w_max=cfg.w_max, dt=cfg.dt, step0=step0, lead=lead_pool,
                             name="alg1", **dump)
            src.label_out.connect(conn.label_in)
            neu = CondLIF(shape=(n,), v=v0, g=u0, refrac=r0, start=lead, name="neurons", **neuron_kwargs(cfg))
        else:   # synapses and neurons in one process (lava_float.float_snn)
            conn = neu = float_snn(w, cfg, start=lead, v=v0, g=u0, refrac=r0, delay=not latch)
        traces = (("v", "v_out", "float64"), ("g", "g_out", "float64"))
    else:
        mp = fixed["mapping"]
        if learn:
            from lava.magma.core.learning.learning_rule import Loihi3FLearningRule
            from lava.proc.dense.process import LearningDense
            from lava.utils.weightutils import SignMode

            from neuromap.lava_net.procs.procs import LabelLIF, PyLearningDenseModelBitApproxFast

            rl = fixed["rule"]
            rule = Loihi3FLearningRule(dw=rl["dw"], t_epoch=1, rng_seed=rl["seed"])
            conn = LearningDense(weights=w, learning_rule=rule, weight_exp=mp["weight_exp"],
                                 num_weight_bits=mp["num_weight_bits"], sign_mode=SignMode.EXCITATORY,
                                 dump_path=str(ctx.workdir / "weights.npy"), dump_at=steps, name="plastic")
            neu = LabelLIF(shape=(n,), u=u0, v=v0, refrac=r0, du=mp["du"], dv=mp["dv"], vth=mp["vth"],
                           refractory_period=mp["refractory_steps"], reset_current=mp["reset_current"], start=lead, alpha=rl["alpha"],
                           beta=rl["beta"], dt=rl["dt"], step0=0, y2_scale=rl["Y_p"], y3_scale=rl["Y_m"],
                           label_lead=lead_pool, name="neurons")
            src.label_out.connect(neu.a_third_factor_in)
            neu.s_out_bap.connect(conn.s_in_bap)
            neu.s_out_y1.connect(conn.s_in_y1)
            neu.s_out_y2.connect(conn.s_in_y2)
            neu.s_out_y3.connect(conn.s_in_y3)
            rec.own(neu, "s_out_bap", "bap")
            exceptions[LearningDense] = PyLearningDenseModelBitApproxFast
        else:
            from lava.proc.dense.process import Dense

            from neuromap.lava_net.procs.procs import RefractoryLIF

            conn = Dense(weights=w, weight_exp=mp["weight_exp"], num_weight_bits=mp["num_weight_bits"], name="synapses")
            neu = RefractoryLIF(shape=(n,), u=u0, v=v0, refrac=r0, du=mp["du"], dv=mp["dv"], vth=mp["vth"],
                                refractory_period=mp["refractory_steps"], reset_current=mp["reset_current"], start=lead, name="neurons")
        traces = (("v", "v_out", "int64"), ("u", "u_out", "int64"))
    i10_port.connect(conn.s_in)
    if conn is not neu:
        conn.a_out.connect(neu.a_in)
    # recorded where computed: no recording process (one cost ~as much as the rest of the network)
    record(rec, i10_port, pool_proc, N, neu, traces)
    procs = find_processes(neu)
    extra["n_processes"] = len(procs)
    extra["processes"] = sorted(type(p).__name__ for p in procs)
    run_cfg = sim_config(tag, neu, exceptions)
    if session:
        if fixed is not None or not learn:
            raise UserError("a training session runs the float learning network (lava) only")
        for p in range(loops):  # pass p ends at time step lead + (p+1) T (its last frame's spikes)
            neu.run(condition=RunSteps(num_steps=T + lead if p == 0 else T), run_cfg=run_cfg)
            a, b = p * T, (p + 1) * T
            part = {"spikes": rec.read("spikes", lead + a, T).astype(bool),
                    "i10": rec.read("i10", lead_pool + a, T).astype(bool),
                    "w": np.load(str(ctx.workdir / f"w-{p}.npy")),
                    "weight_updates": int(np.load(str(ctx.workdir / f"w-{p}-count.npy")).reshape(-1)[0])}
            for key, _, _ in traces:
                part[key] = rec.read(key, lead + a, T)
            if p == 0:
                part["extra"] = extra
            if not ctx.part(part):
                break
        ctx.deliver({"state": (neu.g.get().copy(), neu.v.get().copy(), neu.refrac.get().astype(np.int64))})
        neu.stop()
        return
    neu.run(condition=RunSteps(num_steps=steps), run_cfg=run_cfg)
    out = {"spikes": rec.read("spikes", lead).astype(bool), "i10": rec.read("i10", lead_pool, total).astype(bool)}
    for key, _, _ in traces:
        out[key] = rec.read(key, lead)
    if fixed is None:
        out["state"] = (neu.g.get().copy(), neu.v.get().copy(), neu.refrac.get().astype(np.int64))
    else:
        out["state"] = (neu.u.get().copy(), neu.v.get().copy(), neu.refrac.get().astype(np.int64))
    if learn:
        out["w"] = np.load(str(ctx.workdir / "weights.npy"))
        if fixed is None:
            extra["weight_updates"] = int(np.asarray(conn.n_updates.get()).reshape(-1)[0])
        else:  # one learning step of the labelled neuron per back-propagating spike
            extra["weight_updates"] = int(rec.read("bap", lead_pool, total).sum())
    out["extra"] = extra
    ctx.deliver(out)
    neu.stop()


def backend_for(name: str, recording, pre, cfg: ModelConfig, andpool: str | None):
    """The backend object a workflow runs: for ``lava``/``lava-fixed`` with ``andpool`` logic or
    neurons (``None`` = :data:`DEFAULT_ANDPOOL`) a :class:`LavaPipeline` of ``recording`` (a path or
    a :class:`~neuromap.events.Recording`); otherwise the backend module (host pooling). Returns
    ``(backend, andpool form that runs)``."""
    from neuromap.snn import get_backend

    if name not in LAVA_BACKENDS:
        if andpool not in (None, "host"):
            raise UserError(f"--andpool {andpool} runs the Andpool in Lava: it needs --backend lava or lava-fixed")
        return get_backend(name), "host"
    form = check_andpool(andpool or DEFAULT_ANDPOOL)
    if form == "host":
        return get_backend(name), "host"
    from neuromap.events import Recording

    if not isinstance(recording, Recording):
        from neuromap.events.io import read_recording

        recording = read_recording(recording)
    get_backend(name)  # a missing package is reported now, not inside the network
    return LavaPipeline(name, recording, pre.roi, cfg, pre.flat, andpool=form), form


def andpool_summary(be, form: str) -> dict:
    """What a run directory's summary says about where the Andpool ran."""
    if isinstance(be, LavaPipeline):
        i = be.info
        return {"form": form, "ran_in": "lava", "lava_processes": i["n_processes"], "processes": i["processes"],
                "lava_runs": i["runs"], "i10_equal_host": i["i10_equal_host"]}
    return {"form": "host", "ran_in": "host (numpy, neuromap.pooling)"}


def _set_state(st: NeuronState, gvr) -> NeuronState:
    st.g, st.v, st.refrac = gvr
    return st


class LavaPipeline:
    """A Lava backend (``lava`` or ``lava-fixed``) whose networks start at the recording's events.

    ``rec`` is the :class:`~neuromap.events.Recording` (in memory), ``roi`` the model's region of
    interest, ``host_i10`` the (T, N) I10 frames the host computed (checked against the Lava
    Andpool's every run). ``run`` and ``train_pass`` have the signatures of
    :mod:`neuromap.snn.reference` (their ``frames`` argument must be ``host_i10``: the network
    frames the events itself). ``info`` collects what ran (see the module docstring).
    """

    def __init__(self, backend: str, rec, roi, cfg: ModelConfig, host_i10: np.ndarray, *, andpool: str = DEFAULT_ANDPOOL):
        if backend not in LAVA_BACKENDS:
            raise UserError(f"the Lava pipeline runs the lava and lava-fixed backends, not {backend!r}")
        if check_andpool(andpool) == "host":
            raise UserError("LavaPipeline runs the Andpool in Lava; with --andpool host use the backend itself")
        from neuromap.frames.binning import n_frames
        from neuromap.frames.roi import check_roi

        self.name, self.andpool, self.cfg = backend, andpool, cfg
        self.fixed = backend == "lava-fixed"
        self.arithmetic = "fixed" if self.fixed else "float"
        self.rec = rec
        self.roi = check_roi(roi, rec.sensor_size, cfg.and_block)
        self.win = window_us(cfg.dt)
        self.T = n_frames(rec.duration_us, self.win)
        self.host_i10 = np.asarray(host_i10, bool).reshape(len(host_i10), -1)
        if len(self.host_i10) != self.T:
            raise UserError(f"host I10 has {len(self.host_i10)} frames, the recording {self.T}")
        self.info = {"andpool": andpool, "andpool_in_lava": True, "runs": 0, "n_processes": None,
                     "processes": None, "i10_equal_host": True, "weight_updates": 0}
        self._be = None

    @property
    def backend(self):
        if self._be is None:
            from neuromap.snn import get_backend

            self._be = get_backend(self.name)
        return self._be

    def _frames(self, loops=1):
        return EventFrames(self.rec.events, self.rec.sensor_size, self.roi, self.T, self.win, loops)

    def _check_frames(self, frames):
        f = np.asarray(frames)
        if f.shape != self.host_i10.shape or not np.array_equal(f.reshape(self.host_i10.shape), self.host_i10):
            raise UserError("LavaPipeline: frames must be the host I10 frames of this recording")

    def _go(self, w, init, labels, step0, fixed, label):
        T = self.T
        out = run_supervised(_net_child, self._frames(), T, 1, self.andpool, self.cfg, fixed, w, init, labels,
                             int(step0), deadline_s=deadline_for(T, steps_per_s=10.0),
                             label=f"Lava pipeline ({label}, {self.andpool} Andpool)")
        ex = out.pop("extra")
        self.info["runs"] += 1
        self.info["n_processes"], self.info["processes"] = ex["n_processes"], ex["processes"]
        self._check_i10(out["i10"], T)
        self.info["weight_updates"] += ex.get("weight_updates", 0)
        return out

    def _check_i10(self, i10, T):
        if not np.array_equal(i10, self.host_i10):
            self.info["i10_equal_host"] = False
            bad = int((i10 != self.host_i10).any(axis=1).sum())
            raise ToolError(f"Lava pipeline: the {self.andpool} Andpool in Lava gave other I10 frames than the host "
                            f"in {bad} of {T} frames")

    @property
    def one_network_training(self) -> bool:
        """Whether :meth:`train_passes` can run the passes of a training in one network (float)."""
        return not self.fixed

    def train_passes(self, frames, labels, w, cfg: ModelConfig, *, max_loops: int, after_pass,
                     state: NeuronState | None = None, step0: int = 0) -> NeuronState:
        """Up to ``max_loops`` passes of Algorithm 1 over the recording in ONE Lava network (float,
        Andpool in Lava): equal to :meth:`train_pass` called once per pass with ``step0 + i*T`` and
        the state carried over (tested), without a network start-up per pass. After each pass the
        network waits while ``after_pass(run)`` runs here (the host's convergence check); it returns
        whether the next pass runs. ``w`` holds the weights after the last pass that ran; returns
        the final neuron state (``state`` updated in place when given)."""
        lab = self._training_args(frames, labels, w, cfg)
        if not self.one_network_training:
            raise UserError("lava-fixed training runs one network per pass (train_pass)")
        loops = int(max_loops)
        if loops < 1:
            raise UserError("max_loops must be >= 1")
        T = self.T
        st = state.copy() if state is not None else NeuronState.initial(cfg)
        counted = [0]

        def on_pass(part) -> bool:
            ex = part.pop("extra", None)
            if ex is not None:
                self.info["n_processes"], self.info["processes"] = ex["n_processes"], ex["processes"]
            self._check_i10(part["i10"], T)
            w[...] = part["w"]
            self.info["weight_updates"] += part["weight_updates"] - counted[0]
            counted[0] = part["weight_updates"]
            return bool(after_pass(SnnRun(part["spikes"], part["v"], part["g"])))

        out = run_supervised(_net_child, self._frames(loops), T, loops, self.andpool, self.cfg, None, w.copy(),
                             (st.g, st.v, st.refrac), lab, int(step0), True, on_part=on_pass,
                             deadline_s=deadline_for(T * loops, steps_per_s=10.0),
                             label=f"Lava pipeline (float, Algorithm 1, {self.andpool} Andpool, up to {loops} passes)")
        self.info["runs"] += 1
        return _set_state(state or st, out["state"])

    def _training_args(self, frames, labels, w, cfg) -> np.ndarray:
        self._check_frames(frames)
        if not isinstance(w, np.ndarray) or w.dtype != np.float64:
            raise UserError("training needs the weights as a float64 numpy array (updated in place)")
        as_weights(w, cfg)
        lab = np.asarray(labels, np.int64).reshape(-1)
        if lab.shape != (self.T,):
            raise UserError(f"labels have {lab.size} entries for {self.T} frames")
        return lab

    # -- the backend interface ------------------------------------------------------------------

    def run(self, frames, w, cfg: ModelConfig, state: NeuronState | None = None, **_):
        self._check_frames(frames)
        w = as_weights(w, cfg)
        if not self.fixed:
            st = state.copy() if state is not None else NeuronState.initial(cfg)
            out = self._go(w, (st.g, st.v, st.refrac), None, 0, None, "float")
            r = SnnRun(out["spikes"], out["v"], out["g"])
            if state is not None:
                state.g, state.v, state.refrac = out["state"]
            return r
        from neuromap.loihi.mapping import map_model
        from neuromap.snn import lava_fixed as lf

        m = map_model(cfg, w, firing_check=True)
        out = self._go(m.quantize(w), lf._int_state(state, m, cfg.n_neurons), None, 0, {"mapping": m.to_dict()},
                       "fixed point")
        lf._make_state(out, m, state)
        return lf._result(out, m)

    def train_pass(self, frames, labels, w, cfg: ModelConfig, *, state: NeuronState | None = None, step0: int = 0,
                   **_):
        lab = self._training_args(frames, labels, w, cfg)
        if not self.fixed:
            st = state.copy() if state is not None else NeuronState.initial(cfg)
            out = self._go(w.copy(), (st.g, st.v, st.refrac), lab, step0, None, "float, Algorithm 1")
            w[...] = out["w"]
            return SnnRun(out["spikes"], out["v"], out["g"]), _set_state(state or st, out["state"])
        from neuromap.loihi.mapping import map_model
        from neuromap.snn import lava_fixed as lf

        if cfg.w_min != 0:
            raise UserError("lava-fixed learning needs w_min = 0 (Loihi's excitatory weights saturate at 0)")
        m = map_model(cfg, None, w_ref=cfg.w_max, firing_check=True)
        rule = lf.learning_rule(cfg, m, step0)
        gated = lab * self.host_i10.any(axis=1)  # learn only on frames with a lit I10 pixel (host decides)
        out = self._go(m.quantize(w), lf._int_state(state, m, cfg.n_neurons), gated, step0,
                       {"mapping": m.to_dict(), "rule": rule}, "fixed point, learning engine")
        w[...] = m.weights_from_mantissa(np.asarray(out["w"], np.int64))
        r = lf._result(out, m)
        r.raw["rule"] = rule
        return r, lf._make_state(out, m, state)

    def describe(self, cfg: ModelConfig, w) -> dict:
        return self.backend.describe(cfg, w)
