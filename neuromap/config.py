"""The model specification (``models/*.toml``) as a typed, validated object.

:class:`ModelConfig` holds every constant the pipeline uses; :func:`load_model` reads a shipped
name (``hexapod_gait``) or a path, checks types, ranges and relations (``v_rest < v_thresh <
v_exc``, ``0 <= w_min <= w_max``, ``converged_loops <= max_loops``...), and
:meth:`ModelConfig.to_toml` writes the fully resolved form that goes into a trained model
directory as ``model.toml``.

Limits of single values are :data:`LIMITS` (each with the reason for its bounds) and the two
whole-number rules below, defined here once:

- ``dt`` is a whole number of microseconds, at least 1 us: frames are cut from the events'
  microsecond timestamps with a window of ``round(dt * 1e6)`` us (the framing contract,
  :mod:`neuromap.frames.binning`: a positive whole number of microseconds), which equals dt only
  then (1e-7 s gave a window of 0 us);
- ``refractory`` is a whole number of steps of dt (0 included), at most 2^31 - 1 steps (Lava fixed
  point's refractory register): a neuron is held at v_reset for whole steps, and 0.5 s at dt =
  0.04 s would silently be 12 steps (0.48 s), 0.02 s none. The rule NIR import applies to a graph's
  ``neuromap_refractory_s`` (:mod:`neuromap.nir.nodes`), with the same relative tolerance
  :data:`WHOLE_TOL`; the refused value's message gives the two nearest whole-step values (the model
  of an imported NIR graph carries its output population's period, :mod:`neuromap.nir.model`).

A region of interest must be square (:func:`square_roi_problem`: ``n_inputs`` comes from its
width), in a model file and on ``--roi`` (:func:`neuromap.frames.roi.roi_from_arg`). A model file
that sets ``and_block`` to another value than the paper's 10 while ``roi = "auto"`` and
``auto_pool = true`` (the block is then chosen from the robot's extent) loads with a
:class:`ModelWarning` saying so and how to keep it (``auto_pool = false``).
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

from neuromap.data import data_file
from neuromap.errors import UserError
from neuromap.toml_io import dumps_toml, load_toml

#: The hexapod's legs: one output neuron each (paper Sec. III-B).
N_LEGS = 6

#: Relative tolerance of "a whole number" (of microseconds for dt, of steps for refractory): a value
#: stored as float32 (NIR files: 0.04 s is 0.0399999991 s) still counts (NIR import uses it too).
WHOLE_TOL = 1e-6
#: Lava fixed point counts refractory steps in an int32 register (NIR import uses it too).
MAX_REFRACTORY_STEPS = 2**31 - 1

#: Ranges of single values, defined here once: key -> (low, low included, high, unit, reason).
LIMITS = {
    "cpg_cycle": (0.1, True, 60.0, "s",
                  "the student's servos are sampled every 10 ms (neuromap.task.student), so a shorter cycle has "
                  "fewer than 10 samples (5 in its swing); a leg is busy for a whole cycle per spike (spikes "
                  "meanwhile are dropped) and the trajectory runs a cycle past the recording, so one of over a "
                  "minute is no gait (neuromap's synthetic experts step every 0.2-20 s)"),
    "hip_amplitude": (0.0, False, math.pi / 2, "rad",
                      "the hip swings by +-hip_amplitude about its rest angle: 0 does not move the leg and a "
                      "negative value swings it backwards first; 90 deg is a standard 180-degree hobby servo's "
                      "half range, further the leg would sweep into the body and its neighbours"),
    "lift_amplitude": (0.0, False, math.pi / 2, "rad",
                       "a leg swings where its lift is above 0 (StudentRun.swing, read by the gait scores), so 0 "
                       "or less never swings one; 90 deg is the servo's half range, further the foot would rise "
                       "over the body"),
}


class ModelWarning(UserWarning):
    """A model file value that neuromap will not use as given (printed as one ``warning:`` line)."""


def window_us(dt: float) -> int:
    """The frame window of a step ``dt`` (seconds) in microseconds, ``round(dt * 1e6)``: the one
    definition every stage frames events with (the loader keeps it equal to dt, module doc)."""
    return int(round(dt * 1e6))


def whole_steps(value: float, step: float) -> int | None:
    """``value / step`` as an int when it is a whole number to a relative :data:`WHOLE_TOL`, else None."""
    n = value / step
    k = round(n)
    return int(k) if abs(n - k) <= WHOLE_TOL * max(1.0, k) else None


def _nearest(value: float, step: float, low: int = 0, steps: bool = True) -> str:
    """The two whole multiples of ``step`` nearest ``value`` (at least ``low`` of them), for a message:
    in seconds, with their number of steps when ``steps``."""
    k = max(math.floor(value / step), low)
    opts = [k] if k * step > value else [k, k + 1]
    return " or ".join(f"{j * step:.9g} s" + (f" ({j} step{'s' * (j != 1)})" if steps else "") for j in opts)


def square_roi_problem(w: int, h: int) -> str | None:
    """Why a ``w`` x ``h`` region of interest cannot feed the SNN (None if it can): its input is one
    square image, ``n_inputs = (roi width / and_block)^2`` (the paper's 600x600 I0 -> 60x60 I10)."""
    if w == h:
        return None
    return (f"{w}x{h} is not square: the network's input is a square image, (side / and_block)^2 pixels "
            f"from the region's width (the paper's 600x600 -> 60x60), so a {w}x{h} region would give frames of "
            f"another size than the model takes; give a square region X,Y,S,S or auto")


@dataclass(frozen=True)
class ModelConfig:
    name: str = "hexapod_gait"
    # frames
    dt: float = 0.04
    roi: object = "auto"            # "auto" or (x, y, w, h)
    roi_size: int = 600
    auto_pool: bool = True          # roi = auto: ROI side and Andpool block from the robot's extent
    input_side: int = 60            # I10 side kept by auto_pool
    # pooling
    and_block: int = 10
    and_fraction: float = 1.0       # Andpool lit at >= ceil(f b^2) pixels; absent = 1.0, the AND older model files used
    body_and_block: int = 2
    body_or_block: int = 5
    body_history: int = 10
    # neuron
    n_neurons: int = 6
    tau: float = 4.0
    tau_ge: float = 0.3
    v_rest: float = -0.065
    v_exc: float = -0.030
    v_thresh: float = -0.052
    v_reset: float = -0.065
    refractory: float = 2.0
    reset_conductance: bool = True  # g_e <- 0 at a spike and held at 0 (input not integrated) while refractory
    input_order: str = "before_update"
    # learning
    omega: float = 1.5
    alpha: float = 0.004
    sigma: float = 0.1
    beta: float = 0.004
    w_min: float = 0.0
    w_max: float = 5.0
    max_loops: int = 20
    converged_loops: int = 2
    # student
    cpg_cycle: float = 1.2
    hip_amplitude: float = 0.436
    lift_amplitude: float = 0.524
    # leg estimator
    leg_estimator: str = "clusters"   # "clusters" (robust, neuromap.task.leg_clusters) or "paper" (Algorithm 2)
    label_vote: bool = True
    priors: str = "fit"
    prior_means: tuple = (2.36, 1.57, 0.79, -0.79, -1.57, -2.36)
    prior_widths: tuple = (0.35,) * 6
    prior_rotation: float = 0.0

    # ---- derived ------------------------------------------------------------------------
    @property
    def refractory_steps(self) -> int:
        """Steps a neuron stays at v_reset after a spike: refractory / dt, a whole number (the
        loader refuses any other refractory period, module doc)."""
        return int(round(self.refractory / self.dt))

    @property
    def and_threshold(self) -> int:
        """k of the I10 Andpool: lit pixels of an and_block x and_block block that light it
        (:func:`neuromap.pooling.and_threshold`; and_block² = the paper's AND)."""
        from neuromap.pooling import and_threshold

        return and_threshold(self.and_block, self.and_fraction)

    @property
    def body_and_threshold(self) -> int:
        """k of the I_body Andpool (body_and_block; the same and_fraction)."""
        from neuromap.pooling import and_threshold

        return and_threshold(self.body_and_block, self.and_fraction)

    @property
    def n_inputs(self) -> int:
        side = self.roi_side // self.and_block
        return side * side

    @property
    def roi_side(self) -> int:
        return int(self.roi[2]) if isinstance(self.roi, tuple) else int(self.roi_size)

    @property
    def input_shape(self) -> tuple[int, int]:
        if isinstance(self.roi, tuple):
            return (int(self.roi[3]) // self.and_block, int(self.roi[2]) // self.and_block)
        s = self.roi_size // self.and_block
        return (s, s)

    def replace(self, **kw) -> "ModelConfig":
        return _validated(dataclasses.replace(self, **kw), self.name)

    def to_dict(self) -> dict:
        d = {}
        for f in fields(self):
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, tuple) else v
        return d

    def to_toml(self) -> str:
        head = ("# neuromap model: every parameter this model was trained/run with (SI units).\n"
                "# Written by neuromap; see models/hexapod_gait.toml for each value's source.\n")
        return head + dumps_toml(self.to_dict())


_INT = {f.name for f in fields(ModelConfig) if f.type == "int"}
_FLOAT = {f.name for f in fields(ModelConfig) if f.type == "float"}


def _validated(cfg: ModelConfig, source: str) -> ModelConfig:
    def bad(msg):
        raise UserError(f"{source}: {msg}")

    if not isinstance(cfg.name, str):
        bad(f"name must be a string, got {cfg.name!r}")
    for k in _INT:
        v = getattr(cfg, k)
        if isinstance(v, bool) or not isinstance(v, int):
            bad(f"{k} must be an integer, got {v!r}")
    for k in _FLOAT:
        v = getattr(cfg, k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            bad(f"{k} must be a finite number, got {v!r}")
    for k in ("dt", "tau", "tau_ge", "refractory", "cpg_cycle"):
        if getattr(cfg, k) <= 0 and not (k == "refractory" and cfg.refractory == 0):
            bad(f"{k} must be positive, got {getattr(cfg, k)}")
    for k in ("omega", "alpha", "sigma", "beta"):
        if getattr(cfg, k) < 0:
            bad(f"{k} must be >= 0, got {getattr(cfg, k)}")
    for k in ("and_block", "body_and_block", "body_or_block", "body_history", "n_neurons", "roi_size", "input_side",
              "max_loops", "converged_loops"):
        if getattr(cfg, k) < 1:
            bad(f"{k} must be >= 1, got {getattr(cfg, k)}")
    if cfg.n_neurons != N_LEGS:
        bad(f"n_neurons must be {N_LEGS}: each output neuron drives one leg of the hexapod (paper Sec. III-B), "
            f"and the student, the leg labels and the gait scores read them so; got {cfg.n_neurons}")
    if not 0.0 < cfg.and_fraction <= 1.0:
        bad(f"and_fraction must be in (0, 1] (1 = the paper's AND of all b^2 pixels), got {cfg.and_fraction}")
    if not cfg.v_rest < cfg.v_thresh < cfg.v_exc:
        bad(f"need v_rest < v_thresh < v_exc, got {cfg.v_rest}, {cfg.v_thresh}, {cfg.v_exc}")
    if not cfg.v_reset < cfg.v_thresh:
        bad("v_reset must be below v_thresh")
    if cfg.dt >= cfg.tau or cfg.dt >= cfg.tau_ge:
        bad("dt must be smaller than tau and tau_ge (forward Euler would be unstable)")
    if cfg.w_min < 0:
        bad(f"w_min must be >= 0, got {cfg.w_min}: a weight is a conductance increment, which cannot be negative "
            f"(a negative g_e drives V below v_rest without bound: the model diverges, and Loihi's excitatory "
            f"weights have no sign to hold it)")
    if cfg.w_min > cfg.w_max:
        bad("w_min must not exceed w_max")
    if cfg.converged_loops > cfg.max_loops:
        bad(f"converged_loops ({cfg.converged_loops}) must not exceed max_loops ({cfg.max_loops}): training "
            f"converges after converged_loops correct passes in a row, which max_loops passes can never give")
    if cfg.body_and_block * cfg.body_or_block != cfg.and_block:
        bad(f"body_and_block*body_or_block ({cfg.body_and_block}*{cfg.body_or_block}) must equal and_block "
            f"({cfg.and_block}) so I_body lands on the I10 grid")
    if cfg.input_order not in ("before_update",):
        bad(f"input_order must be 'before_update', got {cfg.input_order!r}")
    for k in ("label_vote", "auto_pool", "reset_conductance"):
        if not isinstance(getattr(cfg, k), bool):
            bad(f"{k} must be true or false, got {getattr(cfg, k)!r}")
    if cfg.leg_estimator not in ("clusters", "paper"):
        bad(f"leg_estimator must be 'clusters' or 'paper', got {cfg.leg_estimator!r}")
    if cfg.priors not in ("fit", "fixed"):
        bad(f"priors must be 'fit' or 'fixed', got {cfg.priors!r}")
    for k in ("prior_means", "prior_widths"):
        v = getattr(cfg, k)
        if len(v) != cfg.n_neurons or not all(isinstance(a, (int, float)) and math.isfinite(a) for a in v):
            bad(f"{k} must be {cfg.n_neurons} numbers")
    if any(w <= 0 for w in cfg.prior_widths):
        bad("prior_widths must be positive")
    if cfg.roi != "auto":
        r = cfg.roi
        if not (isinstance(r, tuple) and len(r) == 4 and all(isinstance(a, int) and not isinstance(a, bool) for a in r)):
            bad(f"roi must be 'auto' or [x, y, w, h] integers, got {r!r}")
        if r[0] < 0 or r[1] < 0 or r[2] <= 0 or r[3] <= 0:
            bad(f"roi {list(r)} must have x, y >= 0 and w, h > 0")
        if r[2] % cfg.and_block or r[3] % cfg.and_block:
            bad(f"roi size {r[2]}x{r[3]} must be a multiple of and_block {cfg.and_block}")
        if (why := square_roi_problem(r[2], r[3])) is not None:
            bad(f"roi {list(r)}: {why}")
    elif cfg.roi_size % cfg.and_block:
        bad(f"roi_size {cfg.roi_size} must be a multiple of and_block {cfg.and_block}")
    for k, (lo, lo_in, hi, unit, why) in LIMITS.items():
        v = getattr(cfg, k)
        if not ((lo <= v) if lo_in else (lo < v)) or not v <= hi:
            deg = f" ({math.degrees(lo):g} to {math.degrees(hi):g} deg)" if unit == "rad" else ""
            bad(f"{k} = {v:g} {unit} is outside {'[' if lo_in else '('}{lo:g}, {hi:g}] {unit}{deg}: {why}")
    _check_steps(cfg, bad)
    return cfg


def _check_steps(cfg: ModelConfig, bad) -> None:
    """The two whole-number rules of the module doc: dt in microseconds, refractory in steps."""
    us = whole_steps(cfg.dt, 1e-6)
    if us is None or us < 1:
        bad(f"dt = {cfg.dt:g} s is not a whole number of microseconds of at least 1 us: frames are cut from "
            f"the events' microsecond timestamps with a window of round(dt * 1e6) = {round(cfg.dt * 1e6)} us "
            f"(neuromap.frames.binning), which would not be dt; give {_nearest(cfg.dt, 1e-6, 1, steps=False)}")
    n = cfg.refractory / cfg.dt
    if n > MAX_REFRACTORY_STEPS:
        bad(f"refractory = {cfg.refractory:g} s is more than {MAX_REFRACTORY_STEPS} steps of dt = {cfg.dt:g} s "
            f"(Lava fixed point counts them in an int32 register)")
    if whole_steps(cfg.refractory, cfg.dt) is None:
        bad(f"refractory = {cfg.refractory:g} s is not a whole number of steps of dt = {cfg.dt:g} s ({n:.6g} "
            f"steps): a neuron is held at v_reset for whole steps, and rounding would change the period; give "
            f"{_nearest(cfg.refractory, cfg.dt)}")


def model_from_dict(d: dict, source: str = "model") -> ModelConfig:
    known = {f.name for f in fields(ModelConfig)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise UserError(f"{source}: unknown key(s) {', '.join(unknown)}")
    kw = dict(d)
    for k in ("prior_means", "prior_widths"):
        if k in kw:
            if not isinstance(kw[k], list):
                raise UserError(f"{source}: {k} must be a list")
            kw[k] = tuple(kw[k])
    if "roi" in kw:
        r = kw["roi"]
        if isinstance(r, list):
            kw["roi"] = tuple(r)
        elif r != "auto":
            raise UserError(f"{source}: roi must be 'auto' or [x, y, w, h], got {r!r}")
    for k in _FLOAT:
        if k in kw and isinstance(kw[k], int) and not isinstance(kw[k], bool):
            kw[k] = float(kw[k])
    cfg = _validated(ModelConfig(**kw), source)
    default = ModelConfig.and_block
    if "and_block" in d and cfg.and_block != default and cfg.roi == "auto" and cfg.auto_pool:
        warnings.warn(f"{source}: and_block = {cfg.and_block} is not used: with roi = \"auto\" and auto_pool = "
                      f"true the Andpool block is chosen from the robot's measured extent, so that I10 stays "
                      f"{cfg.input_side}x{cfg.input_side} ({default} for the paper's robot); set auto_pool = false "
                      f"to keep and_block = {cfg.and_block} (the auto region is then roi_size = {cfg.roi_size} px, "
                      f"I10 {cfg.roi_size // cfg.and_block}x{cfg.roi_size // cfg.and_block})",
                      ModelWarning, stacklevel=2)
    return cfg


def load_model(name_or_path: str | Path = "hexapod_gait") -> ModelConfig:
    """Load a model spec: a shipped name (``hexapod_gait``) or a path to a TOML file or model dir."""
    p = Path(name_or_path)
    if p.is_dir():
        p = p / "model.toml"
    elif not p.exists() and not str(name_or_path).endswith(".toml") and "/" not in str(name_or_path):
        p = data_file("models", str(name_or_path))
    return model_from_dict(load_toml(p), str(p))
