r"""The Loihi mapping of the SNN: fixed-point parameters and the quantization report.

**Neuron.** Loihi's neuron is current-based (CUBA) with integer state (Lava's bit-accurate
``PyLifModelBitAcc``; 24-bit u and v, 12-bit decays, weights are 8-bit mantissas times a shared
power of two, ``a_in`` is left-shifted by 6 and the threshold too):

.. math::

    u[k] = \mathrm{trunc}\Big(u[k-1]\,\frac{4096 - d_u - 1}{4096}\Big) + 64\,a[k],\quad
    a[k] = 2^{e_w}\sum_i m_i s_i[k] \qquad
    v[k] = \mathrm{trunc}\Big(v[k-1]\,\frac{4096 - d_v}{4096}\Big) + u[k]

spike iff :math:`v[k] > 64\,v_{th}`; then :math:`v = 0` for ``refractory`` steps (u keeps
integrating; with neuromap's ``reset_current``, below, u is reset and held at 0 instead). The paper's neuron is conductance-based; with :math:`x = V - V_{rest}`,
:math:`E = V_{exc} - V_{rest}`, :math:`\theta = V_{thresh} - V_{rest}` the reference step is

.. math::

    g[k] = g[k-1](1 - \Delta t/\tau_{g_e}) + W s[k], \qquad
    x[k] = x[k-1] + \tfrac{\Delta t}{\tau}\big(-x[k-1] + g[k]\,(E - x[k-1])\big).

The mapping replaces the driving force :math:`E - x` (which falls from E at rest to
:math:`E-\theta` at threshold) by a constant :math:`E_{eff}` and drops the shunting term
:math:`-g x`, which gives exactly the CUBA form with :math:`u \propto g`, :math:`v \propto x`:

- :math:`d_u = \mathrm{round}(4096\,\Delta t/\tau_{g_e}) - 1` (Lava adds Loihi's ``ds_offset`` 1),
  :math:`d_v = \mathrm{round}(4096\,\Delta t/\tau)`;
- scales: :math:`v = c_v x` with :math:`c_v = 64 v_{th}/\theta` (the threshold is exact),
  :math:`u = c_u g` with :math:`c_u = c_v\,(\Delta t/\tau)\,E_{eff}`: the driving force is folded
  into the weight scale;
- weights: one mantissa unit is :math:`q = 64\cdot 2^{e_w}/c_u` (conductance units), mantissas
  :math:`m = \mathrm{clip}(\mathrm{round}(w/q), 0, 255)`; :math:`v_{th}` is the largest integer
  with :math:`255\,q \ge w_{ref}` (the largest weight to represent), :math:`e_w = 0`;
- refractory: :math:`n_{ref} = \mathrm{round}(t_{ref}/\Delta t)` steps, v held at 0 (= V_reset
  only if V_reset = V_rest; otherwise this is one more approximation, reported); Loihi 1 holds at
  most 63 steps, and a model with more is refused (:func:`check_loihi1`).
- conductance reset (the model's ``reset_conductance``): u, the image of g, is set to 0 at a
  spike and held at 0 while refractory (``reset_current``, :mod:`neuromap.loihi.cuba`). Loihi 1's
  compartment resets only v, so this is a neuromap extension of the Loihi 1 neuron, reported in
  the mapping's notes.

- decays: :math:`d_u` and :math:`d_v` are 12-bit (0..4095). A time constant longer than
  :math:`8192\,\Delta t` rounds :math:`4096\,\Delta t/\tau_{g_e}` to 0, i.e. :math:`d_u = -1`: too long
  for Loihi's current decay at this dt (tau_ge = 1000 s at dt = 0.04 s); :math:`d_v` = 4096 (tau within
  0.012 % of dt) is too short for the voltage decay. Both are refused with that reason
  (:func:`decay_problems`); a tau that long gives :math:`d_v = 0`, no leak, which Loihi holds.

:math:`E_{eff}` (``driving_force``: ``"calibrated"``, ``"mid"``, ``"rest"`` or volts) and the
check that the CUBA form fires like the model (its smallest single-frame firing drive within
13 % of the reference's; refused by ``lava-fixed``, ``firing_check``) are
:mod:`neuromap.loihi.driving_force`'s. **Weight rounding** can bias the drive where weights are
only a few mantissa steps: a mean relative rounding error of the non-zero weights above
:data:`WEIGHT_BIAS_NOTE` (5 %) is a note of the mapping (:func:`weight_bias_note`), and
``imitate``/``train`` say it on stderr. Measured: 0.06-1.8 % on 41 trained models (all w_min = 0),
17.5 % with w_min = 0.05 (every 0.05 stored as 3 q = 0.0588, +17.7 %; lava-fixed then hit 9/12
movements where numpy hit 12/12); 5 % is about the default model's driving-force gap (4.5 %), so a
note says the rounding alone biases the drive as much as the mapping's main approximation.

The resources the mapped network needs on a Loihi 1 core, and the ``describe`` summary of the
mapping, are :mod:`neuromap.loihi.resources`'s; the integer twin of the neuron is
:mod:`neuromap.loihi.cuba`'s.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from neuromap.config import ModelConfig
from neuromap.errors import UserError
from neuromap.loihi.driving_force import (  # noqa: F401  (_ref_latency: kept importable from here)
    FIRING_DRIVE_TOLERANCE, _ref_latency, choose_driving_force, cuba_min_firing_drive, driving_force_table,
    firing_mismatch, min_firing_drive)

#: Loihi 1 per-core (and per-chip) limits, with their sources.
LOIHI1 = {
    "cores_per_chip": 128,               # Davies et al. 2018, IEEE Micro 38(1):82-99 ("128 neuromorphic cores")
    "compartments_per_core": 1024,       # Davies et al. 2018 (1,024 compartments per core; 131,072 per chip)
    "synaptic_memory_bits_per_core": 128 * 1024 * 8,  # 128 KiB: 16 MB synaptic memory / 128 cores (Davies et al. 2018); = NengoLoihi MAX_SYNAPSE_BITS 1,048,576
    "fan_in_axons_per_core": 4096,       # input axons per core: NengoLoihi MAX_IN_AXONS (Intel's Loihi backend)
    "fan_out_axons_per_core": 4096,      # output axons per core: NengoLoihi MAX_OUT_AXONS
    "weight_mantissa_bits": 8,           # Loihi synapse weight: up to 8-bit mantissa (+ sign) x 2^weight_exp (Lava Dense/weightutils)
    "weight_exp_max": 7,                 # weight exponent -8..7 (brian2-loihi LoihiSynapses: check_range_and_int(w_exp, low=-8, high=7))
    "decay_bits": 12,                    # du, dv: 12-bit (Lava PyLifModelBitAcc)
    "state_bits": 24,                    # u, v: 24-bit signed (Lava PyLifModelBitAcc)
    "threshold_bits": 17,                # vth: 17-bit unsigned mantissa, << 6 (Lava PyLifModelBitAcc)
    "refractory_max_steps": 63,          # clamped steps after a spike: brian2-loihi's Loihi refractory 1..64 = 0..63 clamped steps (see neuromap.loihi.cuba)
}
#: Where Loihi 1's refractory limit (``LOIHI1["refractory_max_steps"]``) comes from.
REFRACTORY_SOURCE = "brian2-loihi's Loihi refractory 1..64 = 0..63 clamped steps after a spike, neuromap.loihi.cuba"

LIMIT_SOURCES = (
    "Davies et al., 'Loihi: A Neuromorphic Manycore Processor with On-Chip Learning', IEEE Micro "
    "38(1):82-99, 2018: 128 cores per chip, 1,024 compartments per core, 16 MB synaptic memory per "
    "chip (128 KiB per core); per-core axon limits (4,096 fan-in, 4,096 fan-out) and the synapse "
    "memory encoding as implemented by NengoLoihi (nengo_loihi/block.py: MAX_COMPARTMENTS 1024, "
    "MAX_IN_AXONS 4096, MAX_OUT_AXONS 4096, MAX_SYNAPSE_BITS 1,048,576; Synapse.bits)")

DECAY_UNITY = 4096
SHIFT = 6  # Loihi MSB-aligns a_in and vth by 6 bits


# ---------------------------------------------------------------------------------------------
# what Loihi 1 cannot hold

def loihi1_limits(cfg: ModelConfig) -> list[str]:
    """What of model ``cfg`` Loihi 1's neuron cannot hold, one phrase each (empty: all of it): its
    refractory period beyond ``LOIHI1["refractory_max_steps"]`` clamped steps (the weights always
    fit, :func:`map_model` scales them to 8 bits with weight_exp 0 and refuses decays beyond 12 bits)."""
    n, lim = cfg.refractory_steps, LOIHI1["refractory_max_steps"]
    return [f"refractory = {cfg.refractory:g} s at dt = {cfg.dt:g} s is {n} clamped steps after a spike, and "
            f"Loihi 1 holds at most {lim} ({REFRACTORY_SOURCE})"] if n > lim else []


def check_loihi1(cfg: ModelConfig) -> None:
    """One-line :class:`UserError` when Loihi 1 cannot hold ``cfg`` (:func:`loihi1_limits`), as for a
    weight exponent beyond Loihi's (:func:`neuromap.loihi.graph_mapping.check_loihi_weights`): Lava's
    CPU simulator runs the longer clamp (only a number there) and the run looks fine; the chip cannot."""
    if problems := loihi1_limits(cfg):
        lim = LOIHI1["refractory_max_steps"]
        raise UserError(f"Loihi 1 cannot hold this model, so lava-fixed (its fixed-point mapping) cannot run it: "
                        f"{'; '.join(problems)}; use a model with refractory <= {lim * cfg.dt:g} s ({lim} steps of "
                        f"dt = {cfg.dt:g} s), or the numpy, brian2 or lava backend")


# ---------------------------------------------------------------------------------------------
# parameters

@dataclass
class LoihiMapping:
    """Loihi parameters of the mapped SNN and the scales that convert back to model units."""

    du: int
    dv: int
    vth: int
    weight_exp: int
    num_weight_bits: int
    refractory_steps: int
    e_eff: float            # V, the constant driving force folded into the weights
    c_v: float              # integer v units per volt of (V - V_rest)
    c_u: float              # integer u units per unit of conductance g
    q: float                # conductance per weight mantissa unit
    w_ref: float            # the weight mapped to mantissa 255 (or less)
    v_rest: float
    reset_current: bool = False   # u <- 0 at a spike and held at 0 while refractory (reset_conductance)
    notes: list = field(default_factory=list)

    # conversions ------------------------------------------------------------------------------
    def quantize(self, w: np.ndarray) -> np.ndarray:
        """Weight mantissas (int32) for conductance weights ``w``: round(w/q), clipped to 0..255."""
        m = np.rint(np.asarray(w, dtype=np.float64) / self.q)
        return np.clip(m, 0, 2 ** self.num_weight_bits - 1).astype(np.int32)

    def weights_from_mantissa(self, m: np.ndarray) -> np.ndarray:
        return np.asarray(m, dtype=np.float64) * self.q

    def volts(self, v_int: np.ndarray) -> np.ndarray:
        return self.v_rest + np.asarray(v_int, dtype=np.float64) / self.c_v

    def conductance(self, u_int: np.ndarray) -> np.ndarray:
        return np.asarray(u_int, dtype=np.float64) / self.c_u

    def v_int(self, volts: np.ndarray) -> np.ndarray:
        return np.rint((np.asarray(volts, dtype=np.float64) - self.v_rest) * self.c_v).astype(np.int64)

    def u_int(self, g: np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(g, dtype=np.float64) * self.c_u).astype(np.int64)

    def to_dict(self) -> dict:
        return asdict(self)


def decay_problems(cfg: ModelConfig, du: int, dv: int) -> list[str]:
    """Why the decays ``du``, ``dv`` of ``cfg`` do not fit Loihi's 12 bits (0..4095), one phrase
    each (module docstring: the time constant too long for the current decay, too short for either)."""
    out = []
    for name, tau, d, reg, off in (("tau_ge", cfg.tau_ge, du, "current", 1), ("tau", cfg.tau, dv, "voltage", 0)):
        sym = f"d{'u' if off else 'v'} = round(4096 dt/{name}){' - 1' if off else ''} = {d}"
        if d < 0:
            out.append(f"{name} = {tau:g} s is too long for Loihi's 12-bit {reg} decay at dt = {cfg.dt:g} s ({sym}; "
                       f"Loihi holds {name} < {2 * DECAY_UNITY * cfg.dt:g} s = 8192 dt)")
        elif d >= DECAY_UNITY:
            out.append(f"{name} = {tau:g} s is too short for Loihi's 12-bit {reg} decay at dt = {cfg.dt:g} s ({sym} "
                       f"> 4095; Loihi holds {name} > {cfg.dt * DECAY_UNITY / (DECAY_UNITY - 0.5 + off):.6g} s)")
    return out


def map_model(cfg: ModelConfig, w: np.ndarray | None = None, *, driving_force="calibrated",
              w_ref: float | None = None, chip_limits: bool = True, firing_check: bool = False) -> LoihiMapping:
    """Loihi parameters for model ``cfg`` whose weights are ``w`` (n, N) (see module docstring).

    ``w_ref`` is the weight to fit into 8 bits; default ``max(w)``, or ``cfg.w_max`` when ``w`` is
    None or all zero (e.g. before learning, so that learned weights up to w_max fit).
    ``chip_limits``: refuse a model Loihi 1 cannot hold (:func:`check_loihi1`, one-line
    :class:`UserError`), as every user of the integer parameters needs (the ``lava-fixed`` runs, the
    integer twin, the energy counters); False maps it anyway and says what Loihi 1 cannot hold in
    the notes (a description of the mapping beside a float run, :mod:`neuromap.loihi.resources`).
    ``firing_check`` (the ``lava-fixed`` runs): refuse a mapping whose CUBA form does not fire like
    the model (:func:`~neuromap.loihi.driving_force.firing_mismatch`); otherwise that is a note."""
    if chip_limits:
        check_loihi1(cfg)
    notes = []
    E = cfg.v_exc - cfg.v_rest
    th = cfg.v_thresh - cfg.v_rest
    if w_ref is None:
        wmax = float(np.max(w)) if w is not None and np.size(w) else 0.0
        w_ref = wmax if wmax > 0 else float(cfg.w_max)
    if not w_ref > 0:
        raise UserError("Loihi mapping: the weight scale must be positive (w_max or trained weights)")
    if w is not None and np.min(w) < 0:
        notes.append("negative weights are clipped to 0: a conductance increment cannot be negative "
                     "and the mapping uses Loihi's excitatory-only synapses")
    e_eff = choose_driving_force(cfg, driving_force)
    km = cfg.dt / cfg.tau
    du = int(round(DECAY_UNITY * cfg.dt / cfg.tau_ge)) - 1
    dv = int(round(DECAY_UNITY * cfg.dt / cfg.tau))
    if problems := decay_problems(cfg, du, dv):
        raise UserError(f"Loihi mapping: {'; '.join(problems)}")
    if mismatch := firing_mismatch(cfg, e_eff):
        if firing_check:
            raise UserError(f"lava-fixed cannot run this model faithfully: {mismatch}; use the numpy, brian2 or "
                            f"lava backend, or a model whose v_thresh lies further below v_exc")
        notes.append(f"the CUBA form does not fire like the model: {mismatch}")
    weight_exp = 0
    nbits = LOIHI1["weight_mantissa_bits"]
    # largest vth with 255 q >= w_ref, q = 2^e theta / (vth km e_eff)
    vth = int(math.floor((2 ** weight_exp) * th * (2 ** nbits - 1) / (km * e_eff * w_ref)))
    vmax = 2 ** LOIHI1["threshold_bits"] - 1
    if vth > vmax:
        notes.append(f"vth {vth} exceeds 17 bits; clipped to {vmax} (weights use fewer than 8 bits)")
        vth = vmax
    if vth < 1:
        raise UserError(f"Loihi mapping: weights too large for the threshold (vth < 1): the largest weight, "
                        f"{w_ref:.3g}, as mantissa 255 needs weights at most {th * (2 ** nbits - 1) / (km * e_eff):.4g} "
                        f"(w_max or the trained weights)")
    c_v = 64.0 * vth / th
    c_u = c_v * km * e_eff
    q = 64.0 * (2 ** weight_exp) / c_u
    n_ref = cfg.refractory_steps
    notes += [f"Loihi 1 cannot hold this model: {p}" for p in loihi1_limits(cfg)]   # (chip_limits=False only)
    if abs(cfg.v_reset - cfg.v_rest) > 1e-12:
        notes.append(f"Loihi resets v to 0, i.e. V_rest; the model's V_reset {cfg.v_reset} V is not representable")
    if cfg.reset_conductance:
        notes.append("reset_conductance: u is set to 0 at a spike and held at 0 while refractory; Loihi 1's "
                     "compartment resets only v (u integrates through the refractory delay), so neuromap's Lava "
                     "neuron adds this reset: not a stock Loihi 1 neuron")
    m = LoihiMapping(du=du, dv=dv, vth=vth, weight_exp=weight_exp, num_weight_bits=nbits,
                     refractory_steps=n_ref, e_eff=e_eff, c_v=c_v, c_u=c_u, q=q, w_ref=float(w_ref),
                     v_rest=cfg.v_rest, reset_current=bool(cfg.reset_conductance), notes=notes)
    if w is not None and (note := weight_bias_note(m, w)):
        notes.append(note)
    return m


#: mean relative rounding error of the non-zero weights above which the mapping notes a bias (module doc)
WEIGHT_BIAS_NOTE = 0.05


def _rounding(m: LoihiMapping, w: np.ndarray):
    """(w, stored weights, non-zero mask, relative error of the non-zero weights, signed)."""
    w = np.asarray(w, dtype=np.float64)
    wq = m.weights_from_mantissa(m.quantize(w))
    nz = w > 0
    return w, wq, nz, (wq[nz] - w[nz]) / w[nz] if nz.any() else np.zeros(0)


def weight_bias_note(m: LoihiMapping, w: np.ndarray) -> str | None:
    """The note that rounding ``w`` to 8-bit mantissas of ``m`` biases the drive (None: below
    :data:`WEIGHT_BIAS_NOTE`), stating the bias and its most frequent case."""
    w, wq, nz, rel = _rounding(m, w)
    if not rel.size or np.abs(rel).mean() <= WEIGHT_BIAS_NOTE:
        return None
    vals, counts = np.unique(w[nz], return_counts=True)
    top = float(vals[int(np.argmax(counts))])
    k = int(m.quantize(np.array([top]))[0])
    return (f"weight rounding biases the drive: the {int(nz.sum())} non-zero weights are stored "
            f"{np.abs(rel).mean():.1%} off on average (signed mean {rel.mean():+.1%}, their sum "
            f"{wq[nz].sum() / w[nz].sum() - 1:+.1%}), more than {WEIGHT_BIAS_NOTE:.0%}; the most frequent, {top:.4g} "
            f"({int(counts.max())} weights), is stored as {k} x q = {k * m.q:.4g} ({k * m.q / top - 1:+.1%}): one mantissa "
            f"step q = {m.q:.4g} (about w_ref / 255 = {m.w_ref:.4g} / 255) is too coarse for weights of a few q")


def weight_warning(cfg: ModelConfig, w: np.ndarray) -> str | None:
    """:func:`weight_bias_note` of the mapping lava-fixed would run ``w`` with (None where lava-fixed
    cannot map the model at all: it refuses it with its own reason)."""
    if loihi1_limits(cfg):
        return None
    try:
        return weight_bias_note(map_model(cfg, w), w)
    except UserError:
        return None


# ---------------------------------------------------------------------------------------------
# the integer twin of the lava-fixed network

def loihi_run(frames: np.ndarray, mant: np.ndarray, m: LoihiMapping, state=None):
    """Numpy twin of the ``lava-fixed`` network: (spikes, u, v) integer traces (T, n).

    :func:`neuromap.loihi.cuba.cuba_run` with this mapping's parameters in Lava's conventions
    (``du_offset=1``, 24-bit limits, frame k in u[k]); ``state`` (u, v, refrac) to start from."""
    from neuromap.loihi.cuba import cuba_run

    out = cuba_run(frames, mant, m.weight_exp, m.du, m.dv, m.vth, m.refractory_steps, du_offset=1,
                   convention="lava", state=state, reset_current=m.reset_current)
    return out["spikes"], out["u"], out["v"]


# ---------------------------------------------------------------------------------------------
# reports

def quantization_report(m: LoihiMapping, w: np.ndarray, cfg: ModelConfig) -> dict:
    """What quantization cost: bits, scale, saturated / rounded-to-zero weights, rounding error,
    and the driving-force approximation with its error."""
    w, wq, nz, rel = _rounding(m, w)
    rel = np.abs(rel)
    mant = m.quantize(w)
    maxm = 2 ** m.num_weight_bits - 1
    sat = w > (maxm + 0.5) * m.q
    zero = nz & (mant == 0)
    E = cfg.v_exc - cfg.v_rest
    th = cfg.v_thresh - cfg.v_rest
    df_lo, df_hi = E - th, E
    table = driving_force_table(cfg, m.e_eff)
    agree = sum(1 for r in table if r["reference_step"] == r["cuba_step"])
    within1 = sum(1 for r in table if r["reference_step"] is not None and r["cuba_step"] is not None
                  and abs(r["reference_step"] - r["cuba_step"]) <= 1)
    km = cfg.dt / cfg.tau
    ag = 1.0 - cfg.dt / cfg.tau_ge
    return {
        "weights": {
            "mantissa_bits": m.num_weight_bits,
            "weight_exp": m.weight_exp,
            "bits_used": int(max(1, int(mant.max()).bit_length())) if mant.size and mant.max() > 0 else 0,
            "scale_q": m.q,
            "scale_note": "conductance per mantissa unit; w = mantissa * q",
            "w_ref": m.w_ref,
            "n_weights": int(w.size),
            "n_nonzero": int(nz.sum()),
            "n_saturated": int(sat.sum()),
            "n_rounded_to_zero": int(zero.sum()),
            "max_rel_error": float(rel.max()) if rel.size else 0.0,
            "mean_rel_error": float(rel.mean()) if rel.size else 0.0,
        },
        "neuron": {
            "du": m.du, "dv": m.dv, "vth": m.vth, "vth_bits": int(m.vth).bit_length(),
            "refractory_steps": m.refractory_steps,
            "u_decay_per_step": 1 - (m.du + 1) / DECAY_UNITY, "u_decay_model": ag,
            "v_decay_per_step": 1 - m.dv / DECAY_UNITY, "v_decay_model": 1 - km,
            "c_v_per_volt": m.c_v, "c_u_per_conductance": m.c_u,
            "max_drive_without_overflow": float((2 ** 23 - 1) / m.c_u),
        },
        "driving_force": {
            "approximation": "g (V_exc - V) ~ g * E_eff, constant; the shunting term -g (V - V_rest) is dropped",
            "e_eff_v": m.e_eff,
            "true_range_v": [df_lo, df_hi],
            "max_rel_error": float(max(abs(m.e_eff - df_lo) / df_lo, abs(m.e_eff - df_hi) / df_hi)),
            "single_frame_drives": len(table),
            "same_step": agree,
            "within_1_step": within1,
            "min_firing_drive_reference": min_firing_drive(cfg),
            "min_firing_drive_cuba": cuba_min_firing_drive(cfg, m.e_eff),
            "min_firing_drive_tolerance": FIRING_DRIVE_TOLERANCE,
            "fires_like_model": firing_mismatch(cfg, m.e_eff) is None,
            "table": table,
        },
        "notes": list(m.notes),
    }
