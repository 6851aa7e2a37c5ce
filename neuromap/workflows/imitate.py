"""Test phase: run a trained model on a recording, score it, drive the student, write a run dir.

``neuromap imitate`` and the demo call :func:`imitate_to_dir`; the run directory's schema
(``spikes.csv``, ``input_spikes.npz``, ``summary.json``, ``activity.npz``, ``traces.npz``,
``student.csv``, ``student_cycles.csv``, ``gait.png``) is :mod:`neuromap.rundir`'s. An existing
``out_dir`` is checked before any work (:func:`neuromap.rundir.check_run_out`: not the model, not
inside a model directory, nothing but a previous run directory) and replaced whole.

``lava-fixed`` maps the model before any work (:func:`neuromap.loihi.mapping.map_model` with
``firing_check``): a model its Loihi mapping cannot run faithfully (decays, threshold, a CUBA
form that fires on drives the model does not fire on) is one ``error:`` line, exit 2, and weights
its 8-bit rounding biases (:func:`neuromap.loihi.mapping.weight_bias_note`) a ``warning:`` line.
The float backends need no mapping: ``lava``'s summary marks it unavailable where there is none.
"""
from __future__ import annotations

from neuromap.atomic import OutputDir
from neuromap.events.truth import load_truth
from neuromap.frames.roi import roi_from_arg
from neuromap.preprocess import preprocess_path
from neuromap.rundir import check_run_out, load_trained, test_summary, write_run_dir
from neuromap.snn import get_backend
from neuromap.task.metrics import LATENCY_S, score
from neuromap.task.student import simulate


def imitate_to_dir(recording, model_dir, out_dir, *, backend: str = "numpy", roi=None,
                   deadline_s: float | None = None, andpool: str | None = None) -> dict:
    """Run the trained model in ``model_dir`` on ``recording`` and write the run directory
    ``out_dir``; ``deadline_s`` bounds its Lava runs (nothing is written when it passes).
    ``andpool`` (Lava backends): ``logic`` (default) or ``neurons`` runs the Andpool inside the Lava
    network, which frames the events itself (:mod:`neuromap.snn.lava_pipeline`); ``host`` pools
    with numpy first. ``summary["andpool"]`` says which ran."""
    from neuromap.lava_net.runner import command_deadline

    with command_deadline(deadline_s):
        return _imitate(recording, model_dir, out_dir, backend=backend, roi=roi, andpool=andpool)


def _check_fixed(cfg, w) -> None:
    """Refuse a model lava-fixed cannot run faithfully and warn of biased weights (module doc)."""
    import warnings

    from neuromap.loihi.mapping import map_model, weight_bias_note

    m = map_model(cfg, w, firing_check=True)
    if note := weight_bias_note(m, w):
        warnings.warn(f"lava-fixed: {note}; its spikes may differ from the float backends'", stacklevel=2)


def _imitate(recording, model_dir, out_dir, *, backend: str, roi, andpool) -> dict:
    from neuromap.snn.lava_pipeline import LAVA_BACKENDS, andpool_summary, backend_for, check_andpool

    from neuromap.nir.model import check_network_andpool, is_network_model, load_network_model
    from neuromap.snn import graph, graph_backends

    check_run_out(out_dir, model_dir)   # before any work (and again at the commit)
    net = None
    if is_network_model(model_dir):  # a network imported from NIR (neuromap import)
        cfg, net = load_network_model(model_dir)
        get_backend(backend)  # unknown name or missing package: before any work
        andpool = check_network_andpool(andpool)
        n_in = net.n_inputs
    else:
        cfg, w = load_trained(model_dir)
        get_backend(backend)  # unknown name or missing package: before any work
        if backend == "lava-fixed":
            _check_fixed(cfg, w)
        if andpool is not None:
            check_andpool(andpool)
        if backend not in LAVA_BACKENDS:
            backend_for(backend, None, None, cfg, andpool)  # raises if --andpool logic|neurons without Lava
        n_in = w.shape[1]
    truth = load_truth(recording)
    pre = preprocess_path(recording, cfg, roi_from_arg(roi, cfg.and_block),
                          roi_flag="--roi" if roi is not None else None)
    if pre.flat.shape[1] != n_in:
        from neuromap.errors import UserError

        raise UserError(f"region of interest {pre.roi} gives {pre.flat.shape[1]} inputs; the model has {n_in}")
    cfg = pre.config(cfg)    # the ROI and (--roi auto) the Andpool block these frames were made with
    if net is not None:
        g = graph_backends.runner(backend)(pre.flat, net)
        run = graph.snn_run(g, net)
        be, form, mapping = None, "host", g.mapping
    else:
        be, form = backend_for(backend, recording, pre, cfg, andpool)
        run = be.run(pre.flat, w, cfg)
        mapping = be.describe(cfg, w).get("mapping")
    student = simulate(run.spikes, cfg.dt, cycle_s=cfg.cpg_cycle, hip_amp=cfg.hip_amplitude,
                       lift_amp=cfg.lift_amplitude)
    summary = test_summary(run, cfg, pre, backend=backend, recording=recording, model_dir=model_dir, truth=truth,
                           student=student, latency_s=LATENCY_S,
                           gait_score=score(run.spikes, truth.movements, cfg.dt).to_dict() if truth is not None else None,
                           mapping=mapping)
    summary["andpool"] = andpool_summary(be, form)
    act = None
    if net is not None:
        from neuromap.energy.network import activity

        act = activity(g, net, pre.flat)
        summary["network"] = {"source": "NIR (neuromap import)", "n_neurons_total": net.n_neurons,
                              "output": net.output, "spikes": g.counts(),
                              "synaptic_ops": int(act["synaptic_ops"].sum())}
    with OutputDir(out_dir, replace=lambda final: check_run_out(final, model_dir)) as out:
        write_run_dir(out, run, cfg, pre, summary=summary, student=student, network_activity=act)
        from neuromap.report.figures import gait_diagram

        gait_diagram(truth.movements if truth is not None else None, student, pre.n_frames * cfg.dt,
                     out.path("gait.png"), title=f"{summary['gait_name'] or recording} [{backend}]")
    return summary
