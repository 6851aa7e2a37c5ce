r"""Backend ``lava-fixed``: the SNN mapped onto Loihi's fixed-point neuron, on Lava's CPU simulator.

Inference network (``Loihi2SimCfg(select_tag="fixed_pt")``, Lava's bit-accurate models)::

    FrameSource --> Dense(8-bit mantissas, weight_exp) --> RefractoryLIF(du, dv, vth, refractory; records itself)

with the parameters of :func:`neuromap.loihi.mapping.map_model` (see there for every equation and
approximation: the driving force V_exc - V is a constant folded into the weight scale, the
shunting term is dropped, weights are rounded to 8 bits; the model's ``reset_conductance`` resets
and holds the current u, which Loihi 1 itself does not). ``v`` and ``g`` of the returned
:class:`~neuromap.snn.reference.SnnRun` are the integer v and u converted back to volts and
conductance units (``V = V_rest + v / c_v``, ``g = u / c_u``); ``run.raw`` holds the integer
traces (``"u"``, ``"v"``, int) and the mapping (``"mapping"``). A model Loihi 1 cannot hold (a
refractory period beyond its 63 clamped steps) is refused with one line before Lava starts
(:func:`neuromap.loihi.mapping.check_loihi1`, by :func:`~neuromap.loihi.mapping.map_model`), and so
is one whose CUBA form does not fire like the model (``firing_check``: its smallest single-frame
firing drive more than 13 % from the reference's, :mod:`neuromap.loihi.driving_force`; measured
with v_thresh 0.1 mV below v_exc: 16.9 against 99.7, and lava-fixed fired 12 spikes where the
float backends fired none).

Learning (:func:`train_pass`) is the Loihi-native version of Algorithm 1: Lava's learning engine
(``LearningDense``, fixed point, bit-approximate to Loihi) with a three-factor rule whose third
factor is the leg label, delivered by :class:`~neuromap.lava_procs.procs.LabelLIF`::

    FrameSource --s--> LearningDense(dw = C_p x0 y2 + C_m x0 y3 - C_m u0 y3) --a--> LabelLIF (records itself)
         \--label (0 on frames with no lit pixel)---------------------------------^ (third factor)
    LabelLIF --bAP, y1, y2, y3--> LearningDense

The neuron sends ``y2 = round(Y_p e^{-alpha t'})`` and ``y3 = round(Y_m e^{-beta t'})`` to the
labelled leg's synapses (t' = time since the start of this pass) and 0 to the others; with
``C_p Y_p = p(t0)/q`` and ``C_m Y_m = m(t0)/q`` (t0 = ``step0 * dt``, q the weight scale) the
rule adds p to the labelled neuron's lit synapses and subtracts m from its unlit ones, in units of
the 8-bit weight mantissa, with Loihi's stochastic rounding. Where this is not Algorithm 1:

- p and m are products of a 4-bit-mantissa constant (``m * 2^e``, m in 1..7, e in -7..8, Lava's
  rule language) and a 7-bit trace: their values at the start of a pass are matched to ~1 % (the
  chosen constants are in ``describe_learning``), their decay within the pass is quantized to
  1/Y; the rule's constants cannot change during a run, so the decay of p, m is carried by the
  third factor the neuron computes (Loihi 2-style graded third factor; Loihi 1's fixed trace
  impulses could not do this), and the host re-programs the constants between passes;
- "any pixel of I10[t] lit" is not a synapse-local quantity: the source gates the label (label 0
  on empty frames), i.e. the host, not the learning engine, decides when a step learns;
- depression of unlit inputs needs the every-epoch dependency ``u0`` on all 3600 synapses of the
  labelled neuron; the fractional part of each update is rounded stochastically (on average
  right), with one random number per step shared by all synapses (Lava's ``ConnVarRandom``), so
  when m is below one mantissa step (w_max 20, sigma 0.02: m = 0.25 step) a step depresses all
  unlit synapses of the neuron by 1 or none of them;
- rates below 1/128 of a mantissa step per event cannot be represented at all (smallest literal
  2^-7 times a trace of 1); the rule's relative errors are in ``describe_learning``;
- weights saturate at 0 and 255 mantissa steps (= w_max), which is the reference's clip.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuromap.config import ModelConfig
from neuromap.errors import UserError
from neuromap.lava_net.runner import deadline_for, run_supervised
from neuromap.loihi.mapping import LoihiMapping, map_model
from neuromap.snn.backend import as_frames, as_labels, as_trainable_weights, as_weights
from neuromap.snn.backend import SnnRun
from neuromap.snn.model import NeuronState

TAG = "fixed_pt"
LEAD = 1
RNG_SEED = 12345  # Lava's learning engine rounds stochastically; fixed seed = reproducible runs


@dataclass
class FixedState(NeuronState):
    """Neuron state of the fixed-point network: the float view (v volts, g) plus the integers."""

    u_int: np.ndarray = None
    v_int: np.ndarray = None
    c_u: float = 1.0
    c_v: float = 1.0

    def copy(self) -> "FixedState":
        return FixedState(self.v.copy(), self.g.copy(), self.refrac.copy(), self.u_int.copy(),
                          self.v_int.copy(), self.c_u, self.c_v)


def _int_state(state: NeuronState | None, m: LoihiMapping, n: int):
    if state is None:
        return np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64)
    if isinstance(state, FixedState) and state.u_int is not None and state.c_u == m.c_u and state.c_v == m.c_v:
        return state.u_int.copy(), state.v_int.copy(), np.asarray(state.refrac, np.int64).copy()
    return m.u_int(state.g), m.v_int(state.v), np.asarray(state.refrac, np.int64).copy()


def _make_state(out, m: LoihiMapping, state: NeuronState | None) -> FixedState:
    u, v, r = (np.asarray(x, dtype=np.int64) for x in out["state"])
    fs = FixedState(m.volts(v), m.conductance(u), r, u, v, m.c_u, m.c_v)
    if state is not None:  # advance the caller's object in place, like the reference
        state.v, state.g, state.refrac = fs.v, fs.g, fs.refrac
        if isinstance(state, FixedState):
            state.u_int, state.v_int, state.c_u, state.c_v = u, v, m.c_u, m.c_v
    return fs


def _snn_fixed_child(ctx, frames, mant, mp: dict, init, labels, learn: dict | None, fast: bool = True):
    from lava.magma.core.run_conditions import RunSteps
    from neuromap.lava_net.procs.procs import sim_config

    from neuromap.lava_net.procs.procs import FrameSource
    from neuromap.snn.lava_float import Recorder

    T = len(frames)
    n, N = mant.shape
    steps = T + LEAD
    u0, v0, r0 = init
    src = FrameSource(shape=(N,), frames=frames, num_frames=T, labels=labels, gate_labels=True,
                      label_width=n, name="frames")
    if learn is None:
        from lava.proc.dense.process import Dense

        from neuromap.lava_net.procs.procs import RefractoryLIF

        conn = Dense(weights=mant, weight_exp=mp["weight_exp"], num_weight_bits=mp["num_weight_bits"], name="synapses")
        neu = RefractoryLIF(shape=(n,), u=u0, v=v0, refrac=r0, du=mp["du"], dv=mp["dv"], vth=mp["vth"],
                            refractory_period=mp["refractory_steps"], reset_current=mp["reset_current"], start=LEAD, name="neurons")
    else:
        from lava.magma.core.learning.learning_rule import Loihi3FLearningRule
        from lava.proc.dense.process import LearningDense
        from lava.utils.weightutils import SignMode

        from neuromap.lava_net.procs.procs import LabelLIF

        rule = Loihi3FLearningRule(dw=learn["dw"], t_epoch=1, rng_seed=learn["seed"])
        conn = LearningDense(weights=mant, learning_rule=rule, weight_exp=mp["weight_exp"],
                             num_weight_bits=mp["num_weight_bits"], sign_mode=SignMode.EXCITATORY,
                             dump_path=str(ctx.workdir / "weights.npy") if fast else None, dump_at=steps,
                             name="plastic")
        neu = LabelLIF(shape=(n,), u=u0, v=v0, refrac=r0, du=mp["du"], dv=mp["dv"], vth=mp["vth"],
                       refractory_period=mp["refractory_steps"], reset_current=mp["reset_current"], start=LEAD, alpha=learn["alpha"],
                       beta=learn["beta"], dt=learn["dt"], step0=0, y2_scale=learn["Y_p"],
                       y3_scale=learn["Y_m"], label_lead=0, name="neurons")
        src.label_out.connect(neu.a_third_factor_in)
        neu.s_out_bap.connect(conn.s_in_bap)
        neu.s_out_y1.connect(conn.s_in_y1)
        neu.s_out_y2.connect(conn.s_in_y2)
        neu.s_out_y3.connect(conn.s_in_y3)
    src.s_out.connect(conn.s_in)
    conn.a_out.connect(neu.a_in)
    rec = Recorder(ctx, steps)
    rec.own(neu, "s_out", "spikes")
    rec.own(neu, "u_out", "u", "int64")
    rec.own(neu, "v_out", "v", "int64")
    exceptions = {}
    if learn is not None and fast:
        from lava.proc.dense.process import LearningDense

        from neuromap.lava_net.procs.procs import PyLearningDenseModelBitApproxFast

        exceptions[LearningDense] = PyLearningDenseModelBitApproxFast
    neu.run(condition=RunSteps(num_steps=steps),
            run_cfg=sim_config(TAG, neu, exceptions))
    out = {
        "spikes": rec.read("spikes", LEAD).astype(bool),
        "u": rec.read("u", LEAD),
        "v": rec.read("v", LEAD),
        "state": (neu.u.get().copy(), neu.v.get().copy(), neu.refrac.get().copy()),
    }
    if learn is not None:
        out["w"] = (np.load(str(ctx.workdir / "weights.npy")) if fast
                    else np.asarray(conn.weights.get())).astype(np.int64)
    ctx.deliver(out)
    neu.stop()


def _result(out, m: LoihiMapping) -> SnnRun:
    return SnnRun(out["spikes"], m.volts(out["v"]), m.conductance(out["u"]),
                  raw={"u": out["u"], "v": out["v"], "mapping": m.to_dict()})


def run(frames: np.ndarray, w: np.ndarray, cfg: ModelConfig, state: NeuronState | None = None, *,
        driving_force="calibrated", deadline_s: float | None = None) -> SnnRun:
    """Run the Loihi fixed-point mapping of the SNN with weights ``w`` (n, N) over ``frames``."""
    s = as_frames(frames, cfg)
    w = as_weights(w, cfg)
    m = map_model(cfg, w, driving_force=driving_force, firing_check=True)
    n = cfg.n_neurons
    if len(s) == 0:
        return _result({"spikes": np.zeros((0, n), bool), "u": np.zeros((0, n), np.int64),
                        "v": np.zeros((0, n), np.int64)}, m)
    out = run_supervised(_snn_fixed_child, s, m.quantize(w), m.to_dict(), _int_state(state, m, n), None, None,
                         deadline_s=deadline_s or deadline_for(len(s)), label="Lava SNN run (fixed point)")
    _make_state(out, m, state)
    return _result(out, m)


def rule_constants(target: float, *, max_trace: int = 127) -> tuple[int, int, int, float]:
    """Best ``(mantissa, exponent, Y)`` with ``mantissa * 2**exponent * Y ~ target`` (weight
    mantissa units per event): mantissa 1..7, exponent -7..8 (Lava's rule literals), Y 1..127 (a
    7-bit trace). Minimizes relative error + 0.5/Y (the trace's rounding). Returns also the
    relative error of the product."""
    if not target > 0:
        return 0, 0, 0, 0.0
    best = None
    for mant in range(1, 8):
        for e in range(-7, 9):
            c = mant * 2.0 ** e
            Y = int(round(target / c))
            if not 1 <= Y <= max_trace:
                continue
            err = abs(c * Y - target) / target
            key = err + 0.5 / Y
            if best is None or key < best[0]:
                best = (key, mant, e, Y, err)
    if best is None:
        raise UserError(f"learning rate {target:g} weight steps per event is out of Loihi's rule range")
    return best[1], best[2], best[3], best[4]


def learning_rule(cfg: ModelConfig, m: LoihiMapping, step0: int = 0) -> dict:
    """The three-factor rule of this pass (string for Lava, constants, traces, their errors)."""
    t0 = step0 * cfg.dt
    P = cfg.omega * np.exp(-cfg.alpha * t0) / m.q
    M = cfg.sigma * np.exp(-cfg.beta * t0) / m.q
    mp_, ep, Yp, errp = rule_constants(P)
    mm, em, Ym, errm = rule_constants(M)
    terms = []
    if mp_:
        terms.append(f"{mp_} * 2^{ep} * x0 * y2")
    if mm:
        terms.append(f"{mm} * 2^{em} * x0 * y3")
        terms.append(f"- {mm} * 2^{em} * u0 * y3")
    if not terms:
        terms = ["0 * x0"]
    dw = " + ".join(terms).replace("+ -", "-")
    return {"dw": dw, "alpha": cfg.alpha, "beta": cfg.beta, "dt": cfg.dt, "Y_p": Yp, "Y_m": Ym,
            "C_p": mp_ * 2.0 ** ep, "C_m": mm * 2.0 ** em, "p_target": P, "m_target": M,
            "p_rel_error": errp, "m_rel_error": errm, "seed": RNG_SEED, "t0": t0}


def train_pass(frames: np.ndarray, labels: np.ndarray, w: np.ndarray, cfg: ModelConfig, *,
               state: NeuronState | None = None, step0: int = 0,
               deadline_s: float | None = None) -> tuple[SnnRun, FixedState]:
    """One pass of Algorithm 1 as Lava's fixed-point learning engine runs it (module docstring).

    ``w`` (float, conductance units) is updated in place to the learned 8-bit weights times the
    weight scale q = w_max / 255 (so the reference's clip at w_max is the 8-bit saturation)."""
    s = as_frames(frames, cfg)
    as_trainable_weights(w, cfg)
    lab = as_labels(labels, len(s))
    if cfg.w_min != 0:
        raise UserError("lava-fixed learning needs w_min = 0 (Loihi's excitatory weights saturate at 0)")
    m = map_model(cfg, None, w_ref=cfg.w_max, firing_check=True)
    n = cfg.n_neurons
    if len(s) == 0:
        return _result({"spikes": np.zeros((0, n), bool), "u": np.zeros((0, n), np.int64),
                        "v": np.zeros((0, n), np.int64)}, m), _make_state(
            {"state": _int_state(state, m, n)}, m, state)
    learn = learning_rule(cfg, m, step0)
    out = run_supervised(_snn_fixed_child, s, m.quantize(w), m.to_dict(), _int_state(state, m, n), lab, learn,
                         deadline_s=deadline_s or deadline_for(len(s), steps_per_s=20.0),
                         label="Lava training pass (fixed point, learning engine)")
    w[...] = m.weights_from_mantissa(out["w"])
    run_ = _result(out, m)
    run_.raw["rule"] = learn
    return run_, _make_state(out, m, state)


def describe_learning(cfg: ModelConfig, step0: int = 0) -> dict:
    """The rule a pass starting at ``step0`` uses, and how far it is from Algorithm 1."""
    m = map_model(cfg, None, w_ref=cfg.w_max)
    d = learning_rule(cfg, m, step0)
    d.pop("seed")
    d["weight_scale_q"] = m.q
    return d


def describe_mapping(cfg: ModelConfig, w: np.ndarray, *, driving_force="calibrated") -> dict:
    """Parameters, quantization report and Loihi resource table of the mapping this backend runs."""
    from neuromap.loihi.resources import describe

    d = describe(cfg, as_weights(w, cfg), driving_force=driving_force)
    d["backend"] = ("lava-fixed (fixed_pt: Lava's bit-accurate Loihi LIF + refractory delay"
                    + (" + current reset at the spike and during the refractory period, reset_conductance)"
                       if cfg.reset_conductance else ")"))
    d["learning"] = describe_learning(cfg)
    return d


def describe(cfg: ModelConfig, w: np.ndarray) -> dict:
    """What this backend runs, with its Loihi mapping (:func:`describe_mapping`)."""
    return {"backend": "lava-fixed (fixed_pt)", "arithmetic": "fixed", "mapping": describe_mapping(cfg, w)}
