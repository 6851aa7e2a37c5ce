"""Cross-validation of the backends on one recording (``neuromap validate`` and the demo).

:func:`validate_to_dir` runs every named backend on the same input frames, compares them
pairwise (:mod:`neuromap.crossval.compare`), checks the lava-fixed run against brian2-loihi,
judges whether the backends meant to agree do (:mod:`neuromap.crossval.verdict`: a check that
cannot fail is none) and writes ``crossval.json`` with its report.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from neuromap.crossval.compare import compare
from neuromap.crossval.layers import layer_agreement
from neuromap.crossval.loihi_check import loihi_check
from neuromap.crossval.verdict import error_lines, judge
from neuromap.report.crossval import summary_lines, write
from neuromap.snn.backend import SnnRun


def _others(backends, name: str) -> str:
    """The ``--backends`` that leave ``name`` out, as a hint ending a refusal."""
    others = [b for b in dict.fromkeys(backends) if b != name]
    return (f"validate the others with --backends {','.join(others)}" if len(others) >= 2 else
            f"name at least two backends other than {name} with --backends (e.g. numpy,brian2,lava)")


def _check_fixed_fits(cfg, backends, net=None, w=None) -> None:
    """Refuse, before any backend runs, to validate lava-fixed on a model its mapping refuses: one
    Loihi 1 cannot hold (:func:`neuromap.loihi.mapping.check_loihi1`) or whose parameters its
    mapping refuses (:func:`neuromap.loihi.mapping.map_model` with the trained weights ``w``, as
    the backend's own run makes it: that run on no frames maps and stops before Lava starts, so
    every refusal of the mapping is found, decays beyond 12 bits included; an imported network:
    :func:`neuromap.loihi.graph_mapping.map_network` and ``check_loihi_weights``): one line naming
    lava-fixed, the reason and the ``--backends`` to validate the others with. (Up front, because
    the other backends otherwise ran first and the refusal then named no backend; refused rather
    than left out, because a cross-validation that quietly lacks one of the backends asked for
    would read as if all of them agreed.)"""
    if "lava-fixed" not in backends:
        return
    from neuromap.errors import UserError

    if net is not None:
        from neuromap.loihi.graph_mapping import check_loihi_weights, map_network

        try:
            check_loihi_weights(map_network(net))
            return
        except UserError as exc:
            why = f"the Loihi mapping refuses this network, so backend lava-fixed cannot run it ({exc})"
    else:
        from neuromap.loihi.mapping import loihi1_limits
        from neuromap.snn import get_backend

        problems = loihi1_limits(cfg)
        if problems:
            why = f"Loihi 1 cannot hold this model, so lava-fixed cannot run it ({'; '.join(problems)})"
        else:
            try:
                be = get_backend("lava-fixed")
            except UserError:   # not installed: reported with the other backends' failures (exit 3)
                return
            try:   # no frames: the run maps the model (map_model, with every refusal it makes) and stops
                be.run(np.zeros((0, w.shape[1]), bool), w, cfg)
                return
            except UserError as exc:
                why = f"the Loihi mapping refuses this model, so backend lava-fixed cannot run it ({exc})"
            except Exception:   # noqa: BLE001 - a crash, not a refusal: the run below reports it (exit 3)
                return
    raise UserError(f"{why}; nothing was run: {_others(backends, 'lava-fixed')}")


def validate_to_dir(recording, model_dir, out_dir, *, backends=None, roi=None, brian2_target: str | None = None,
                    loihi: bool = True, log: Callable[[str], None] | None = None,
                    deadline_s: float | None = None, andpool: str | None = None) -> dict:
    """``neuromap validate``: run ``backends`` (default all four) on the input frames of
    ``recording`` with the trained model in ``model_dir``, compare them pairwise (plus the Loihi
    check of the lava-fixed run when ``loihi``), write ``crossval.json`` and the report into
    ``out_dir``. The Lava backends run the Andpool in Lava (``andpool`` logic, the default, or
    neurons; their I10 must equal the host's) unless ``andpool="host"``; ``result["andpool"]``
    says per backend where it ran. ``deadline_s`` bounds the Lava runs (:func:`neuromap.lava_net.runner.command_deadline`).
    A model Loihi 1 cannot hold (refractory beyond 63 steps) with ``lava-fixed`` among ``backends``
    is refused before anything runs (:class:`~neuromap.errors.UserError`, exit 2, naming the
    ``--backends`` that leave it out), and so is one whose decays or threshold the Loihi mapping
    cannot represent. A backend that is missing or fails makes the whole command fail
    (:class:`~neuromap.errors.ToolError`, exit code 3, one line per failed backend, after the other
    backends ran) and nothing is written to ``out_dir``; so do backends meant to agree that do not
    (:func:`neuromap.crossval.verdict.judge`, ``result["verdict"]``; one line per failed check, after
    the comparison's lines were logged). ``log`` gets each backend's line, the comparison in words
    (:func:`neuromap.report.crossval.summary_lines`) and the Loihi check."""
    from neuromap.lava_net.runner import command_deadline

    with command_deadline(deadline_s):
        return _validate(recording, model_dir, out_dir, backends=backends, roi=roi, brian2_target=brian2_target,
                         loihi=loihi, log=log, andpool=andpool)


def _validate(recording, model_dir, out_dir, *, backends, roi, brian2_target, loihi, log, andpool) -> dict:
    import time

    from neuromap.frames.roi import roi_from_arg
    from neuromap.errors import ToolError, UserError
    from neuromap.lava_net.runner import DeadlinePassed
    from neuromap.preprocess import input_frames
    from neuromap.rundir import load_trained
    from neuromap.snn import BACKENDS, get_backend
    from neuromap.events.truth import load_truth

    log = log or (lambda msg: None)
    backends = list(backends or BACKENDS)
    unknown = [b for b in backends if b not in BACKENDS]
    if unknown:
        raise UserError(f"--backends: unknown backend(s) {', '.join(unknown)} (choose from {', '.join(BACKENDS)})")
    if len(set(backends)) < 2:
        raise UserError("--backends: name at least two different backends to compare")
    from neuromap.nir.model import check_network_andpool, is_network_model, load_network_model
    from neuromap.snn import graph, graph_backends

    net = None
    if is_network_model(model_dir):  # a network imported from NIR: the same runs and comparisons
        cfg, net = load_network_model(model_dir)
        andpool = check_network_andpool(andpool)
        n_in = net.n_inputs
        _check_fixed_fits(cfg, backends, net)
    else:
        cfg, w = load_trained(model_dir)
        n_in = w.shape[1]
        _check_fixed_fits(cfg, backends, w=w)
    truth = load_truth(recording)
    frames, pre = input_frames(recording, cfg, roi_from_arg(roi, cfg.and_block),
                               roi_flag="--roi" if roi is not None else None)
    if frames.shape[1] != n_in:
        raise UserError(f"region of interest {pre.roi} gives {frames.shape[1]} inputs; the model has {n_in}")
    cfg = pre.config(cfg)    # the ROI and (--roi auto) the Andpool block these frames were made with
    layers = {}
    from neuromap.snn.lava_pipeline import LAVA_BACKENDS, andpool_summary, backend_for, check_andpool

    if andpool is not None:
        check_andpool(andpool)
    runs, notes, timing = {}, {}, {}
    pools = {}
    rec_obj = None
    failures = []
    fixed_raw = None
    for name in dict.fromkeys(backends):
        try:
            be = get_backend(name)
        except UserError as exc:  # not installed / not built: a failure, never a silent skip
            failures.append(f"validate: backend {name} is not available: {exc}")
            log(failures[-1])
            continue
        kw = {"target": brian2_target} if name == "brian2" and brian2_target else {}
        t0 = time.perf_counter()
        form = "host"
        try:
            if name in LAVA_BACKENDS and andpool != "host":
                if rec_obj is None:
                    from neuromap.events.io import read_recording

                    rec_obj = read_recording(recording)
                be, form = backend_for(name, rec_obj, pre, cfg, andpool)
            if net is not None:
                layers[name] = graph_backends.runner(name)(frames, net)
                r = graph.snn_run(layers[name], net)
                be = None
            else:
                r = be.run(frames, w, cfg, **kw)
            pools[name] = andpool_summary(be, form)
        except DeadlinePassed:
            raise
        except UserError as exc:   # the input cannot run there: exit 2, not a crash, naming the backend
            raise UserError(f"validate: backend {name} cannot run this input: {exc}; "
                            f"{_others(backends, name)}") from None
        except Exception as exc:  # noqa: BLE001 - run the others, then fail listing every failure
            failures.append(f"validate: backend {name} failed: {type(exc).__name__}: {' '.join(str(exc).split())}")
            log(failures[-1])
            continue
        timing[name] = time.perf_counter() - t0
        runs[name] = SnnRun(np.asarray(r.spikes, bool), np.asarray(r.v, np.float64), np.asarray(r.g, np.float64))
        if name == "lava-fixed" and net is None:
            fixed_raw = r
        where = (f", Andpool {form} in Lava ({pools[name]['lava_processes']} Lava processes)"
                 if pools[name]["ran_in"] == "lava" else "")
        log(f"{name}: {int(r.spikes.sum())} output spikes in {timing[name]:.2f} s{where}")
    if failures:
        raise ToolError(f"{len(failures)} backend(s) failed", lines=failures)
    movements = truth.movements if truth is not None else None
    v_thresh, n_ref = cfg.v_thresh, cfg.refractory_steps
    if net is not None:  # the output population's own (v_thresh only if one value for all neurons)
        po = net.pop(net.output)
        th = po.v_threshold
        v_thresh = float(th[0]) if th is not None and np.ptp(th) == 0 else None
        n_ref = po.refractory_steps
    result = compare(runs, cfg.dt, movements=movements, v_thresh=v_thresh, refractory_steps=n_ref, notes=notes,
                     v_unit=net.meta.get("v_unit") if net is not None else "V")
    if net is not None:
        result["network"] = layer_agreement(layers, net)
    result.update(recording=str(recording), model=str(model_dir), roi=list(pre.roi), n_inputs=int(frames.shape[1]),
                  input_spikes=int(frames.sum()), run_s=timing, andpool=pools,
                  brian2_target=(brian2_target or "numpy") if "brian2" in runs else None)
    if loihi and fixed_raw is not None:
        try:
            result["loihi_check"] = loihi_check(frames, w, fixed_raw)
        except Exception as exc:  # noqa: BLE001 - brian2-loihi missing or failing is a failure too
            raise ToolError(f"validate: the Loihi check (lava-fixed on brian2-loihi) failed: "
                            f"{type(exc).__name__}: {exc} (--no-loihi-check leaves it out)") from None
        log("Loihi check (lava-fixed vs brian2-loihi): " + (
            ("identical" if result["loihi_check"]["identical"] else "DIFFERENT") if result["loihi_check"].get("done")
            else result["loihi_check"]["why"]))
    elif loihi:
        result["loihi_check"] = {"done": False, "why": "a network imported from NIR has no brian2-loihi twin"
                                 if net is not None else "no lava-fixed run to check"}
    result["verdict"] = judge(result)
    for line in summary_lines(result):
        log(line)
    if not result["verdict"]["agree"]:
        bad = error_lines(result["verdict"])
        raise ToolError(f"{len(bad)} comparison(s) of backends meant to agree failed", lines=bad)
    write(out_dir, result, runs, movements=movements, title=f"Cross-validation: {Path(str(recording)).name}")
    return result
