r"""Activity counters of one run directory: what happened, counted the same way for every backend.

A run directory (``neuromap imitate`` for the test phase, ``neuromap train`` for the training phase;
DESIGN.md sec. 5) holds ``summary.json``, ``activity.npz`` (per-frame ``events_per_frame``,
``i0_lit_per_frame``, ``i10_lit_per_frame``), ``spikes.csv`` (``step,time_s,neuron``) and, for a test
run, ``input_spikes.npz`` (``s``: bool (T, N), the I10 frames fed to the SNN). :func:`collect` reads
them into :class:`Counters`; nothing here depends on a hardware profile (the profile's mapping and
logic parameters turn these into priced quantities in :mod:`neuromap.energy.account`).

Activity model (per 40 ms frame k; N inputs, n neurons, B Andpool blocks of b x b pixels):

* ``frames``              = 1
* ``events``              = DVS events inside the region of interest
* ``i0_lit``              = :math:`L_0[k]`, lit pixels of the cropped binary frame I0
* ``andpool_block_evals`` = B (every block's b*b-input AND is evaluated every frame)
* ``andpool_input_toggles`` = :math:`2 L_0[k]`: the AND inputs are loaded with frame k and cleared
  after it (return-to-zero), so each lit pixel rises once and falls once and dark pixels never move.
  This is also the upper bound of a hold-last-frame buffer (|I0[k] xor I0[k-1]| <= L0[k] + L0[k-1]).
* ``andpool_synaptic_ops`` = :math:`L_0[k]` and ``andpool_neuron_updates`` = B: the Andpool run as
  neurons instead (one neuron per block, weight 1 from each of its pixels, DESIGN.md sec. 2).
* ``input_spikes``        = :math:`L_{10}[k]`, lit I10 pixels = the SNN's input spikes
* ``synaptic_ops``        = :math:`n\,L_{10}[k]` (dense fan-out: every input reaches all n neurons,
  zero weights included, as a dense synapse memory processes them)
* ``neuron_updates_active`` = :math:`\sum_j [L_{10}[k] > 0 \lor \mathrm{spike}_j[k]]`: a neuron does
  work in a step when it integrates at least one synaptic event or fires; every other neuron-step is
  ``neuron_updates_inactive`` (the compartment is still serviced: decay only). Their sum is n.
* ``output_spikes``       = spikes of the n neurons at step k

Run-level (not per frame): ``synapse_updates`` (training: each learning step rewrites the labelled
neuron's N weights, ``summary.json`` ``weight_updates`` x N), ``movements`` (ground-truth leg
movements, when known) and ``gait_cycles`` = movements / n (each leg moves once per cycle in the
train, tripod, wave and ripple gaits).

A training directory's ``activity.npz`` covers one pass over the training recording; the pass ran
``loops`` times, so the per-frame arrays are tiled ``loops`` times (its ``spikes.csv`` already spans
every pass).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.errors import UserError

#: Per-frame counters, in the order they are reported.
FRAME_COUNTERS = ("frames", "events", "i0_lit", "andpool_block_evals", "andpool_input_toggles",
                  "andpool_synaptic_ops", "andpool_neuron_updates", "input_spikes", "synaptic_ops",
                  "neuron_updates_active", "neuron_updates_inactive", "neuron_updates", "output_spikes")
#: Run-level counters (no per-frame breakdown).
RUN_COUNTERS = ("synapse_updates", "weight_updates")

_NEEDED = ("summary.json", "activity.npz")


@dataclass
class Counters:
    """Counted activity of one phase of one run (see the module docstring for each counter)."""

    run_dir: Path
    phase: str                      # "test" or "train"
    dt: float
    n_frames: int                   # frames in the phase (training: frames_per_loop * loops)
    n_neurons: int
    n_inputs: int
    n_blocks: int
    block_inputs: int               # b*b inputs of one Andpool AND
    roi: tuple
    loops: int
    movements: int | None
    gait: str | None
    per_frame: dict = field(default_factory=dict)   # name -> (n_frames,) int64
    run_level: dict = field(default_factory=dict)   # name -> int
    output_spikes: np.ndarray | None = None         # (n_frames, n_neurons) bool
    meta: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.n_frames * self.dt

    @property
    def gait_cycles(self) -> float | None:
        return None if self.movements is None else self.movements / self.n_neurons

    def total(self, name: str) -> int:
        """Run total of counter ``name`` (per-frame or run-level)."""
        if name in self.per_frame:
            return int(self.per_frame[name].sum())
        if name in self.run_level:
            return int(self.run_level[name])
        raise KeyError(name)

    def totals(self) -> dict:
        d = {k: self.total(k) for k in FRAME_COUNTERS}
        d.update({k: int(v) for k, v in self.run_level.items()})
        d["movements"] = self.movements
        d["gait_cycles"] = self.gait_cycles
        return d

    def to_dict(self) -> dict:
        return {"run_dir": str(self.run_dir), "phase": self.phase, "dt": self.dt, "n_frames": self.n_frames,
                "duration_s": self.duration_s, "n_neurons": self.n_neurons, "n_inputs": self.n_inputs,
                "n_blocks": self.n_blocks, "block_inputs": self.block_inputs, "roi": list(self.roi),
                "loops": self.loops, "gait": self.gait, "totals": self.totals()}


# ---- reading ---------------------------------------------------------------------------------
def _bad(path: Path, msg: str):
    raise UserError(f"{path}: {msg}")


def _int(summary: dict, key: str, path: Path, *, minimum: int = 0, default=None) -> int:
    v = summary.get(key, default)
    if v is None:
        _bad(path, f"lacks '{key}'")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) != int(v) or int(v) < minimum:
        _bad(path, f"'{key}' must be an integer >= {minimum}, got {v!r}")
    return int(v)


def _load_summary(run_dir: Path) -> dict:
    p = run_dir / "summary.json"
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        _bad(p, f"not readable JSON ({type(exc).__name__})")
    if not isinstance(d, dict):
        _bad(p, "must hold a JSON object")
    return d


def _load_npz(path: Path, names: tuple) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [n for n in names if n not in z.files]
            if missing:
                _bad(path, f"lacks array(s) {', '.join(missing)}")
            return {n: np.asarray(z[n]) for n in names}
    except UserError:
        raise
    except Exception as exc:  # zip / npy decoding errors
        _bad(path, f"not a readable .npz file ({type(exc).__name__})")


def _load_spikes(path: Path, n_frames: int, n_neurons: int) -> np.ndarray:
    out = np.zeros((n_frames, n_neurons), dtype=bool)
    if not path.is_file():
        _bad(path.parent, "run directory without counters (no spikes.csv)")
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return out
    except (ValueError, UnicodeDecodeError) as exc:
        _bad(path, f"not a readable CSV ({type(exc).__name__})")
    if not {"step", "neuron"} <= set(df.columns):
        _bad(path, "needs columns step,time_s,neuron")
    if len(df) == 0:
        return out
    try:
        step = df["step"].to_numpy().astype(np.int64)
        neuron = df["neuron"].to_numpy().astype(np.int64)
    except (ValueError, TypeError):
        _bad(path, "step and neuron must be integers")
    if step.min() < 0 or step.max() >= n_frames:
        _bad(path, f"spike step outside 0..{n_frames - 1}")
    if neuron.min() < 1 or neuron.max() > n_neurons:
        _bad(path, f"neuron outside 1..{n_neurons}")
    out[step, neuron - 1] = True
    return out


def collect(run_dir: str | Path) -> Counters:
    """Read the activity counters of ``run_dir`` (a test run or a training directory).

    Raises :class:`UserError` ('run directory without counters') when summary.json or activity.npz
    is missing, and a one-line UserError naming the file for anything malformed or inconsistent.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: run directory not found")
    missing = [n for n in _NEEDED if not (run_dir / n).is_file()]
    if missing:
        raise UserError(f"{run_dir}: run directory without counters (no {', '.join(missing)}; "
                        "write one with 'neuromap imitate' or 'neuromap train')")
    sp = run_dir / "summary.json"
    s = _load_summary(run_dir)
    phase = s.get("phase", "test")
    if phase not in ("test", "train"):
        _bad(sp, f"'phase' must be 'test' or 'train', got {phase!r}")
    dt = s.get("dt")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        _bad(sp, f"'dt' must be a positive number, got {dt!r}")
    n_frames = _int(s, "n_frames", sp)
    n_neurons = _int(s, "n_neurons", sp, minimum=1)
    n_inputs = _int(s, "n_inputs", sp, minimum=1)
    b = _int(s, "and_block", sp, minimum=1)
    roi = s.get("roi")
    if not (isinstance(roi, list) and len(roi) == 4 and all(isinstance(v, int) and not isinstance(v, bool) for v in roi)):
        _bad(sp, f"'roi' must be [x, y, w, h] integers, got {roi!r}")
    w, h = roi[2], roi[3]
    if w <= 0 or h <= 0 or w % b or h % b:
        _bad(sp, f"'roi' size {w}x{h} is not a positive multiple of and_block {b}")
    n_blocks = (w // b) * (h // b)
    if n_blocks != n_inputs:
        _bad(sp, f"'n_inputs' {n_inputs} does not match the roi's {n_blocks} Andpool blocks")
    loops = _int(s, "loops", sp, minimum=1, default=1) if phase == "train" else 1
    per_loop = _int(s, "frames_per_loop", sp, default=n_frames // loops if loops else n_frames) if phase == "train" else n_frames
    if per_loop * loops != n_frames:
        _bad(sp, f"'n_frames' {n_frames} is not frames_per_loop {per_loop} x loops {loops}")
    movements = s.get("movements")
    if movements is not None:
        movements = _int(s, "movements", sp)
    gait = s.get("gait_name", s.get("gait"))
    gait = gait if isinstance(gait, str) else None

    ap = run_dir / "activity.npz"
    act = _load_npz(ap, ("events_per_frame", "i0_lit_per_frame", "i10_lit_per_frame"))
    arrs = {}
    for key, arr in act.items():
        if arr.ndim != 1 or len(arr) != per_loop:
            _bad(ap, f"'{key}' must have shape ({per_loop},), got {arr.shape}")
        if arr.dtype.kind not in "iub" or (arr.size and arr.min() < 0):
            _bad(ap, f"'{key}' must hold non-negative integers")
        arrs[key] = arr.astype(np.int64)
    i0, i10 = arrs["i0_lit_per_frame"], arrs["i10_lit_per_frame"]
    if np.any(i10 > n_inputs) or np.any(i0 > w * h):
        _bad(ap, "lit-pixel counts exceed the frame size")
    if np.any(i0 < b * b * i10):
        _bad(ap, f"i0_lit_per_frame < {b * b} x i10_lit_per_frame in some frame: every lit I10 pixel needs a fully lit block")

    meta = {"summary": s}
    isp = run_dir / "input_spikes.npz"
    if isp.is_file():
        inp = _load_npz(isp, ("s",))["s"]
        if inp.shape != (per_loop, n_inputs):
            _bad(isp, f"'s' must have shape ({per_loop}, {n_inputs}), got {inp.shape}")
        if not np.array_equal(inp.reshape(per_loop, -1).astype(bool).sum(axis=1), i10):
            _bad(isp, "input spikes disagree with activity.npz i10_lit_per_frame")
        meta["input_spikes_file"] = str(isp)

    spikes = _load_spikes(run_dir / "spikes.csv", n_frames, n_neurons)

    tile = (lambda a: np.tile(a, loops))
    i0, i10, ev = tile(i0), tile(i10), tile(arrs["events_per_frame"])
    n_out = spikes.sum(axis=1).astype(np.int64)
    has_input = i10 > 0
    active = np.where(has_input, n_neurons, n_out).astype(np.int64)
    ones = np.ones(n_frames, dtype=np.int64)
    pf = {
        "frames": ones,
        "events": ev,
        "i0_lit": i0,
        "andpool_block_evals": ones * n_blocks,
        "andpool_input_toggles": 2 * i0,
        "andpool_synaptic_ops": i0.copy(),
        "andpool_neuron_updates": ones * n_blocks,
        "input_spikes": i10,
        "synaptic_ops": n_neurons * i10,
        "neuron_updates_active": active,
        "neuron_updates_inactive": n_neurons - active,
        "neuron_updates": ones * n_neurons,
        "output_spikes": n_out,
    }
    wu = _int(s, "weight_updates", sp, default=0) if phase == "train" else 0
    su = _int(s, "synapse_updates", sp, default=wu * n_inputs) if phase == "train" else 0
    rl = {"weight_updates": wu, "synapse_updates": su}
    return Counters(run_dir=run_dir, phase=phase, dt=float(dt), n_frames=n_frames, n_neurons=n_neurons,
                    n_inputs=n_inputs, n_blocks=n_blocks, block_inputs=b * b, roi=tuple(roi), loops=loops,
                    movements=movements, gait=gait, per_frame=pf, run_level=rl, output_spikes=spikes, meta=meta)


def input_spikes(run_dir: str | Path) -> np.ndarray:
    """The run's SNN input spikes ``s`` (T, N) bool from ``input_spikes.npz`` (test runs only)."""
    p = Path(run_dir) / "input_spikes.npz"
    if not p.is_file():
        raise UserError(f"{run_dir}: no input_spikes.npz (a test run directory from 'neuromap imitate' has one)")
    return _load_npz(p, ("s",))["s"].astype(bool)


def training_dir_of(counters: Counters) -> Path | None:
    """The trained model directory a test run came from, if it holds training counters."""
    m = counters.meta.get("summary", {}).get("model")
    if counters.phase != "test" or not isinstance(m, str):
        return None
    p = Path(m)
    if not p.is_absolute() and not p.exists():
        p = counters.run_dir / m
    return p if all((p / n).is_file() for n in _NEEDED) else None
