r"""The model directory and the run directory: their schema, written and read here only.

Over 400 lines on purpose: both directory kinds, their writers, the checks of an existing ``--out``
they replace and the validating reader stay in one module so that the on-disk schema has one home.

A **model directory** (``neuromap train REC --out MODEL_DIR``) holds

* ``weights.npz``  ``w``: float (n_neurons, n_inputs), the trained weights
* ``model.toml``   every parameter used (:meth:`neuromap.config.ModelConfig.to_toml`), ROI and priors included
* ``training.json`` :func:`training_record`: ``iterations_to_converge``, ``loops``, ``converged``,
  ``backend``, ``recording``, ``movements_source``, ``label_accuracy``, ``labels``
  (:func:`neuromap.task.labels.label_report`), ``pooling`` (ROI, Andpool block), ``priors``, ``per_loop``,
  ``timing`` (the movements against the refractory period, :func:`neuromap.task.training.timing_limits`)
* ``summary.json`` (phase ``train``), ``activity.npz``, ``spikes.csv`` as a run directory, plus
  ``training_traces.npz`` (V, g and spikes of the first and last pass, labels, theta)

A **run directory** (``neuromap imitate REC --model MODEL_DIR --out RUN_DIR``) holds

* ``summary.json``  :func:`test_summary` (phase ``test``): dt, frame and event counts, ROI, sizes
  (``and_block`` and ``and_threshold`` k, the lit pixels that light a block; absent in directories
  written before it existed, which used the strict AND: k = and_block²),
  spike counts, the gait score when the recording has ground truth, the Loihi mapping for Lava runs
* ``activity.npz``  per-frame ``events_per_frame``, ``i0_lit_per_frame``, ``i10_lit_per_frame``
  (:func:`save_activity`)
* ``spikes.csv``    ``step,time_s,neuron`` (neuron 1-based, :func:`spikes_table`)
* ``input_spikes.npz`` ``s``: bool (T, n_inputs), the I10 frames fed to the SNN; ``traces.npz``
  (``v``, ``g``); ``student.csv``, ``student_cycles.csv``, ``gait.png``
* ``roi_frames.npz`` ``bits``: uint8 (T, h, ceil(width/8)), the 40 ms event frames inside the ROI
  OR-pooled by ``pool`` (:func:`neuromap.preprocess.preview_pool`: 600x600 -> 120x120) and
  bit-packed along x (``np.unpackbits(bits, axis=-1, count=width)``); for display only
  (``neuromap animate``), measured 290 kB for 12 s of video at 0.5 Hz/pixel noise

A run of a network imported from NIR also holds ``network_activity.npz`` (:func:`neuromap.energy.network.activity`).

A training directory is a run directory of phase ``train`` whose ``activity.npz`` covers one pass
(``frames_per_loop``) while ``n_frames`` and ``spikes.csv`` span all ``loops`` passes.

:func:`read_run_dir` validates a run or training directory into a :class:`RunDir` (one-line
:class:`~neuromap.errors.UserError` naming the file for anything missing, malformed or
inconsistent); :func:`load_trained` reads a model directory's (cfg, w).

**Writing over an existing folder** (:func:`check_run_out`, :func:`check_model_out`; the writers
declare them with :meth:`neuromap.atomic.OutputDir.replace_whole`). A run directory's ``--out`` may
be a new folder, an empty one or a previous run directory (holding ``summary.json`` and only the
files of :data:`RUN_FILES`), which is then replaced whole; it may not be a model directory (one
holding ``weights.npz``, ``model.toml`` or ``network.nir``), lie inside one, or be the ``--model``
the run uses, and a folder holding anything else (a file of the user's, a recording) is refused,
never merged into. A model directory's ``--out`` likewise: new, empty, or a previous model
directory (only :data:`MODEL_FILES`), not inside another model directory. The commands check this
before their work (``imitate``, ``train``) and :class:`~neuromap.atomic.OutputDir` again at the
commit, under the ``--out`` lock.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.csv_io import read_csv
from neuromap.errors import UserError

#: Files without which a directory has no activity counters.
COUNTER_FILES = ("summary.json", "activity.npz")
ACTIVITY_ARRAYS = ("events_per_frame", "i0_lit_per_frame", "i10_lit_per_frame")
#: A test run of a network imported from NIR: its own per-frame work (neuromap.energy.network.activity).
NETWORK_ACTIVITY_FILE = "network_activity.npz"
NETWORK_ACTIVITY_ARRAYS = ("synaptic_ops", "synaptic_ops_nonzero", "neuron_updates_active", "spikes", "neurons")
#: What a run directory holds (:func:`write_run_dir`, ``gait.png`` from its caller, provenance).
RUN_FILES = frozenset({"spikes.csv", "input_spikes.npz", "traces.npz", "activity.npz", NETWORK_ACTIVITY_FILE,
                       "roi_frames.npz", "student.csv", "student_cycles.csv", "summary.json", "gait.png",
                       "provenance.json"})
#: What a model directory holds (:func:`write_model_dir`, provenance).
MODEL_FILES = frozenset({"weights.npz", "model.toml", "training.json", "summary.json", "activity.npz",
                         "spikes.csv", "training_traces.npz", "provenance.json"})
#: Files that make a folder a model directory (trained: weights.npz; imported from NIR: network.nir).
MODEL_MARKS = ("weights.npz", "model.toml", "network.nir")


# ---- writing ---------------------------------------------------------------------------------
def spikes_table(spikes, dt: float):
    """``spikes.csv`` rows ``step,time_s,neuron`` (neuron 1-based) of a (T, n) bool spike array."""
    import pandas as pd

    step, neuron = np.nonzero(spikes)
    return pd.DataFrame({"step": step.astype(np.int64), "time_s": np.round(step * dt, 6),
                         "neuron": (neuron + 1).astype(np.int64)})


def save_activity(pre, path: Path) -> None:
    """``activity.npz``: per-frame counts of a :class:`~neuromap.preprocess.Preprocessed` for the
    energy accounting (see :mod:`neuromap.energy.counters`)."""
    with open(path, "wb") as f:
        np.savez_compressed(f, events_per_frame=pre.events_per_frame, i0_lit_per_frame=pre.i0_lit_per_frame,
                            i10_lit_per_frame=pre.i10_lit_per_frame)


def training_record(res, cfg, *, backend: str, recording, truth) -> dict:
    """``training.json`` of a :class:`~neuromap.task.training.TrainingResult` (``cfg`` holds the fitted priors)."""
    return {
        "iterations_to_converge": res.iterations_to_converge,
        "loops": res.loops,
        "converged": res.iterations_to_converge is not None,
        "backend": backend,
        "recording": str(recording),
        "movements_source": "ground truth" if truth is not None else "leg estimator",
        "label_accuracy": res.label_accuracy,
        "labels": res.label_report, "pooling": {"roi": list(cfg.roi), "and_block": cfg.and_block,
                                                "and_fraction": cfg.and_fraction, "and_threshold": cfg.and_threshold,
                                                "body_blocks": [cfg.body_and_block, cfg.body_or_block]},
        "priors": {"mode": cfg.priors, "means_rad": list(cfg.prior_means), "widths_rad": list(cfg.prior_widths)},
        "per_loop": res.per_loop,
        "timing": dict(res.timing),
    }


def train_summary(res, cfg, pre, *, backend: str, truth) -> dict:
    """``summary.json`` of a training directory (phase ``train``)."""
    T = pre.n_frames
    return {
        "backend": backend, "phase": "train", "dt": cfg.dt, "n_frames": T * res.loops,
        "frames_per_loop": T, "loops": res.loops, "n_events": pre.n_events * res.loops,
        "roi": list(pre.roi), "and_block": cfg.and_block, "and_threshold": cfg.and_threshold, "n_neurons": cfg.n_neurons, "n_inputs": cfg.n_inputs,
        "movements": int(len(truth.movements)) * res.loops if truth is not None else None,
        "weight_updates": res.weight_updates, "synapse_updates": res.weight_updates * cfg.n_inputs,
        "output_spikes": int(res.spikes.sum()),
        "activity_note": "activity.npz covers one pass; training ran `loops` passes over it",
    }


def _names(names) -> str:
    names = sorted(names)
    return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")


def _model_dir_above(final: Path) -> Path | None:
    """The model directory (model.toml beside weights.npz or network.nir) ``final`` lies inside."""
    for d in Path(final).absolute().resolve().parents:
        if (d / "model.toml").is_file() and ((d / "weights.npz").is_file() or (d / "network.nir").is_file()):
            return d
    return None


def _check_out(final, what: str, files: frozenset, marks: tuple, model_dir=None) -> None:
    from neuromap.atomic import check_out_path

    final = Path(final)
    check_out_path(final)
    if model_dir is not None:
        m = Path(model_dir).absolute().resolve()
        f = final.absolute().resolve()
        if f == m:
            raise UserError(f"--out {final} is the model directory the run uses (--model): a {what} there would "
                            f"replace the model's summary.json, spikes.csv, activity.npz and provenance.json; "
                            f"choose another --out")
        if m in f.parents:
            raise UserError(f"--out {final} lies inside the model directory the run uses (--model {model_dir}); "
                            f"choose another --out")
    above = _model_dir_above(final)
    if above is not None:
        raise UserError(f"--out {final} lies inside the model directory {above}; write the {what} elsewhere")
    if not final.is_dir():
        return
    held = {p.name for p in final.iterdir()}
    if not held:
        return
    if what != "model directory" and any(n in held for n in MODEL_MARKS):
        raise UserError(f"--out {final} is a model directory (it holds {_names(held & set(MODEL_MARKS))}): the "
                        f"{what} would replace its files; choose another --out")
    foreign = held - files
    if foreign or not any(n in held for n in marks):
        why = f"holds {_names(foreign)}, which no {what} holds" if foreign else f"holds no {' or '.join(marks)}"
        raise UserError(f"--out {final} exists and is not a previous {what} (it {why}); neuromap replaces "
                        f"only an empty folder or a previous {what}, whole: choose another --out or move the files")


def check_run_out(final, model_dir=None) -> None:
    """Refuse (:class:`UserError`) an ``--out`` a run directory may not be written to (the module
    docstring): a model directory, a folder inside one or ``model_dir`` itself, a folder holding
    anything but a previous run directory's files."""
    _check_out(final, "run directory", RUN_FILES, ("summary.json",), model_dir)


def check_model_out(final) -> None:
    """Refuse an ``--out`` a model directory may not be written to (the module docstring)."""
    _check_out(final, "model directory", MODEL_FILES, ("model.toml", "weights.npz"))


def write_model_dir(out, res, cfg, pre, *, training: dict, summary: dict) -> None:
    """Stage a model directory's files into ``out`` (an :class:`~neuromap.atomic.OutputDir`, which
    then replaces an existing ``--out`` whole, after :func:`check_model_out`)."""
    from neuromap.atomic import save_npz

    if out.replace is None:
        out.replace_whole(check_model_out)
    save_npz(out.path("weights.npz"), w=res.w)
    out.write_text("model.toml", cfg.to_toml())
    out.write_json("training.json", training)
    out.write_json("summary.json", summary)
    save_activity(pre, out.path("activity.npz"))
    spikes_table(res.spikes, cfg.dt).to_csv(out.path("spikes.csv"), index=False)
    first, last = res.runs[0], res.runs[-1]
    save_npz(out.path("training_traces.npz"), v_first=first.v, g_first=first.g, spikes_first=first.spikes,
             v_last=last.v, g_last=last.g, spikes_last=last.spikes, labels=res.labels, theta=res.theta)


def test_summary(run, cfg, pre, *, backend: str, recording, model_dir, truth, student, gait_score,
                 latency_s: float, mapping: dict | None) -> dict:
    """``summary.json`` of a test run directory (phase ``test``)."""
    summary = {
        "backend": backend, "phase": "test", "recording": str(recording), "model": str(model_dir),
        "dt": cfg.dt, "n_frames": pre.n_frames, "n_events": pre.n_events,
        "n_events_roi": int(pre.events_per_frame.sum()), "roi": list(pre.roi), "and_block": cfg.and_block, "and_threshold": cfg.and_threshold,
        "n_neurons": cfg.n_neurons, "n_inputs": cfg.n_inputs,
        "input_spikes": int(pre.flat.sum()), "output_spikes": int(run.spikes.sum()),
        "output_spikes_per_neuron": run.spikes.sum(axis=0).astype(int).tolist(),
        "movements": int(len(truth.movements)) if truth is not None else None,
        "student_cycles": len(student.cycles), "student_dropped_spikes": student.dropped,
        "latency_allowance_s": latency_s,
        "gait_name": truth.params.get("gait") if truth is not None else None,
    }
    if gait_score is not None:
        summary["gait"] = gait_score
    if mapping is not None:
        summary["mapping"] = mapping
    return summary


def write_run_dir(out, run, cfg, pre, *, summary: dict, student, network_activity: dict | None = None) -> None:
    """Stage a test run directory's files into ``out`` (an :class:`~neuromap.atomic.OutputDir`,
    which then replaces an existing ``--out`` whole, after :func:`check_run_out`; the caller may
    declare its own check naming the model); the caller adds ``gait.png``. ``network_activity`` (a
    network imported from NIR: :func:`neuromap.energy.network.activity`) goes into
    ``network_activity.npz``."""
    import pandas as pd

    from neuromap.atomic import save_npz
    from neuromap.task.student import write_csv

    if out.replace is None:
        out.replace_whole(check_run_out)
    spikes_table(run.spikes, cfg.dt).to_csv(out.path("spikes.csv"), index=False)
    save_npz(out.path("input_spikes.npz"), s=pre.flat)
    save_npz(out.path("traces.npz"), v=run.v, g=run.g)
    save_activity(pre, out.path("activity.npz"))
    if network_activity is not None:
        save_npz(out.path(NETWORK_ACTIVITY_FILE), **network_activity)
    if pre.preview is not None:  # display copy of the ROI event frames (neuromap animate)
        from neuromap.preprocess import preview_pool

        save_npz(out.path("roi_frames.npz"), bits=pre.preview, pool=preview_pool(cfg.and_block),
                 width=pre.roi[2] // preview_pool(cfg.and_block))
    write_csv(student, out.path("student.csv"))
    pd.DataFrame(student.cycles, columns=["leg", "start_s", "end_s"]).to_csv(out.path("student_cycles.csv"),
                                                                            index=False)
    out.write_json("summary.json", summary)


# ---- reading ---------------------------------------------------------------------------------
@dataclass
class RunDir:
    """A validated run or training directory (see the module docstring)."""

    path: Path
    summary: dict
    phase: str                      # "test" or "train"
    dt: float
    n_frames: int                   # frames of the phase (training: frames_per_loop * loops)
    frames_per_loop: int
    loops: int
    n_neurons: int
    n_inputs: int
    and_block: int
    roi: tuple
    movements: int | None
    gait: str | None
    activity: dict                  # ACTIVITY_ARRAYS -> (frames_per_loop,) int64
    spikes: np.ndarray              # (n_frames, n_neurons) bool
    weight_updates: int = 0
    synapse_updates: int = 0
    input_spikes_file: Path | None = None
    meta: dict = field(default_factory=dict)
    network_activity: dict | None = None   # NETWORK_ACTIVITY_ARRAYS -> (n_frames,) int64, or None
    and_threshold: int | None = None       # k of the Andpool (None read as and_block², the AND)

    @property
    def block_threshold(self) -> int:
        """k: lit pixels of a block that light its I10 pixel (and_block² = the paper's AND)."""
        return self.and_block ** 2 if self.and_threshold is None else self.and_threshold

    @property
    def n_blocks(self) -> int:
        return (self.roi[2] // self.and_block) * (self.roi[3] // self.and_block)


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


def load_spikes(path: Path, n_frames: int, n_neurons: int) -> np.ndarray:
    """The (n_frames, n_neurons) bool spikes of a run's ``spikes.csv``, checked: a UserError names
    the file where a step or a neuron is not an integer in range."""
    out = np.zeros((n_frames, n_neurons), dtype=bool)
    if not path.is_file():
        _bad(path.parent, "run directory without counters (no spikes.csv)")
    import pandas as pd

    try:
        df = read_csv(path)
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


def read_run_dir(run_dir: str | Path) -> RunDir:
    """Read and validate a test run or training directory.

    Raises :class:`UserError` ('run directory without counters') when summary.json or activity.npz
    is missing, and a one-line UserError naming the file for anything malformed or inconsistent.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: " + ("is a file, not a run directory" if run_dir.exists()
                                           else "run directory not found (no such folder)"))
    missing = [n for n in COUNTER_FILES if not (run_dir / n).is_file()]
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
    act = _load_npz(ap, ACTIVITY_ARRAYS)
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
    k = _int(s, "and_threshold", sp, minimum=1, default=b * b)
    if k > b * b:
        _bad(sp, f"'and_threshold' {k} exceeds the {b * b} pixels of a {b}x{b} Andpool block")
    if np.any(i0 < k * i10):
        _bad(ap, f"i0_lit_per_frame < {k} x i10_lit_per_frame in some frame: every lit I10 pixel needs {k} lit "
                 f"pixels of its block" + (" (a fully lit block)" if k == b * b else ""))

    isp = run_dir / "input_spikes.npz"
    isp_file = None
    if isp.is_file():
        inp = _load_npz(isp, ("s",))["s"]
        if inp.shape != (per_loop, n_inputs):
            _bad(isp, f"'s' must have shape ({per_loop}, {n_inputs}), got {inp.shape}")
        if not np.array_equal(inp.reshape(per_loop, -1).astype(bool).sum(axis=1), i10):
            _bad(isp, "input spikes disagree with activity.npz i10_lit_per_frame")
        isp_file = isp

    spikes = load_spikes(run_dir / "spikes.csv", n_frames, n_neurons)
    net_act = None
    nap = run_dir / NETWORK_ACTIVITY_FILE
    if phase == "test" and nap.is_file():
        net_act = _load_npz(nap, NETWORK_ACTIVITY_ARRAYS)
        for key, arr in net_act.items():
            if arr.shape != (n_frames,) or arr.dtype.kind not in "iu" or (arr.size and arr.min() < 0):
                _bad(nap, f"'{key}' must be ({n_frames},) non-negative integers")
            net_act[key] = arr.astype(np.int64)
        na = net_act
        if np.any(na["neuron_updates_active"] > na["neurons"]) or np.any(na["spikes"] < spikes.sum(axis=1)):
            _bad(nap, "more active neurons than neurons, or fewer spikes than spikes.csv, in some frame")
        if np.any(na["spikes"] > na["neurons"]) or np.any(na["neurons"] != (na["neurons"][:1] if n_frames else 0)) \
                or np.any(na["neurons"] < n_neurons):
            _bad(nap, f"'neurons' must be one network size, at least the {n_neurons} output neurons of "
                      "summary.json, and no frame may hold more spikes than neurons")
    wu = _int(s, "weight_updates", sp, default=0) if phase == "train" else 0
    su = _int(s, "synapse_updates", sp, default=wu * n_inputs) if phase == "train" else 0
    return RunDir(path=run_dir, summary=s, phase=phase, dt=float(dt), n_frames=n_frames, frames_per_loop=per_loop,
                  loops=loops, n_neurons=n_neurons, n_inputs=n_inputs, and_block=b, roi=tuple(roi),
                  movements=movements, gait=gait, activity=arrs, spikes=spikes, weight_updates=wu,
                  synapse_updates=su, input_spikes_file=isp_file, network_activity=net_act, and_threshold=k)


def input_spikes(run_dir: str | Path) -> np.ndarray:
    """The run's SNN input spikes ``s`` (T, N) bool from ``input_spikes.npz`` (test runs only)."""
    p = Path(run_dir) / "input_spikes.npz"
    if not p.is_file():
        raise UserError(f"{run_dir}: no input_spikes.npz (a test run directory from 'neuromap imitate' has one)")
    return _load_npz(p, ("s",))["s"].astype(bool)


def model_dir_of(run_dir: str | Path, summary: dict) -> Path | None:
    """The trained model directory a test run (``summary['phase'] == 'test'``) came from, if it
    holds training counters."""
    m = summary.get("model")
    if summary.get("phase", "test") != "test" or not isinstance(m, str):
        return None
    p = Path(m)
    if not p.is_absolute() and not p.exists():
        p = Path(run_dir) / m
    return p if all((p / n).is_file() for n in COUNTER_FILES) else None


def load_trained(model_dir: str | Path):
    """(cfg, w) of a trained model directory (``model.toml`` + ``weights.npz``), validated."""
    from neuromap.config import load_model

    d = Path(model_dir)
    if not d.is_dir():
        raise UserError(f"{d}: " + ("is a file, not a model directory" if d.exists()
                                     else "model directory not found (no such folder)"))
    for name in ("model.toml", "weights.npz"):
        if not (d / name).is_file():
            raise UserError(f"{d}: model directory lacks {name} (train one with 'neuromap train')")
    cfg = load_model(d / "model.toml")
    if cfg.roi == "auto":
        raise UserError(f"{d / 'model.toml'}: a trained model must have an explicit roi [x, y, w, h]")
    try:
        with np.load(d / "weights.npz", allow_pickle=False) as z:
            if "w" not in z.files:
                raise UserError(f"{d / 'weights.npz'}: lacks array 'w'")
            w = np.array(z["w"], dtype=np.float64)
    except UserError:
        raise
    except Exception as exc:  # zip/npy decoding errors of a corrupt file
        raise UserError(f"{d / 'weights.npz'}: not a readable weights file ({type(exc).__name__})") from None
    if w.shape != (cfg.n_neurons, cfg.n_inputs):
        raise UserError(f"{d / 'weights.npz'}: weights have shape {w.shape}, expected "
                        f"({cfg.n_neurons}, {cfg.n_inputs}) for this model")
    if not np.all(np.isfinite(w)):
        raise UserError(f"{d / 'weights.npz'}: weights hold NaN or infinite values")
    return cfg, w
