"""Training phase: learn the leg associations from a recording and write a model directory.

``neuromap train`` and the demo call :func:`train_to_dir`; the model directory's schema is
:mod:`neuromap.rundir`'s. ``lava-fixed`` maps the model before any work (as its training passes
do: :func:`neuromap.loihi.mapping.map_model` with ``firing_check``), so a model its Loihi mapping
cannot run faithfully is one ``error:`` line, exit 2, before the recording is read. Trained
weights that lava-fixed's 8-bit rounding would bias (:func:`neuromap.loihi.mapping.weight_warning`:
w_min = 0.05 on the default model, +17.7 %) are a ``warning:`` line, whatever the backend.
"""
from __future__ import annotations

from typing import Callable


def train_to_dir(recording, out_dir, *, roi=None, backend: str = "numpy", config="hexapod_gait",
                 max_loops: int | None = None, progress: Callable | None = None, deadline_s: float | None = None,
                 andpool: str | None = None, labels: str = "estimator", write_unconverged: bool = True):
    """Train on ``recording`` with the ``backend`` SNN and write the model directory ``out_dir``.

    ``progress(score)`` is called after every pass (a :class:`~neuromap.task.metrics.GaitScore`);
    the number of passes is at most ``max_loops`` (default: the model's ``max_loops``). Returns the
    :class:`~neuromap.task.training.TrainingResult`. ``deadline_s`` bounds its Lava runs
    (:func:`neuromap.lava_net.runner.command_deadline`; nothing is written when it passes).
    ``andpool`` (Lava backends): ``logic`` (default) or ``neurons`` trains in one Lava network from
    the events (Andpool and learning inside it, :mod:`neuromap.snn.lava_pipeline`); the learning
    counters in ``summary.json`` are then the Lava run's. ``host`` pools with numpy first.
    ``labels``: ``estimator`` or ``truth`` (:mod:`neuromap.task.labels`). With
    ``write_unconverged=False`` a training that did not converge writes nothing (``neuromap train``
    without ``--allow-unconverged``); the result says so (``iterations_to_converge`` None).
    """
    from neuromap.lava_net.runner import command_deadline

    with command_deadline(deadline_s):
        return _train(recording, out_dir, roi=roi, backend=backend, config=config, max_loops=max_loops,
                      progress=progress, andpool=andpool, labels=labels, write_unconverged=write_unconverged)


def _train(recording, out_dir, *, roi, backend, config, max_loops, progress, andpool, labels, write_unconverged):
    from neuromap.atomic import OutputDir
    from neuromap.config import load_model
    from neuromap.errors import UserError
    from neuromap.events.truth import load_truth
    from neuromap.frames.roi import roi_from_arg
    from neuromap.preprocess import preprocess_path
    from neuromap.rundir import train_summary, training_record, write_model_dir
    from neuromap.snn import get_backend
    from neuromap.snn.lava_pipeline import LAVA_BACKENDS, LavaPipeline, andpool_summary, backend_for, check_andpool
    from neuromap.task.training import train

    if max_loops is not None and max_loops < 1:
        raise UserError("--max-loops must be >= 1")
    cfg = load_model(config)
    be = get_backend(backend)
    if backend == "lava-fixed":
        from neuromap.loihi.mapping import map_model

        map_model(cfg, None, w_ref=cfg.w_max, firing_check=True)   # the mapping of every training pass
    if andpool is not None:
        check_andpool(andpool)
    if backend not in LAVA_BACKENDS:
        backend_for(backend, None, None, cfg, andpool)  # raises if --andpool logic|neurons without Lava
    truth = load_truth(recording)
    pre = preprocess_path(recording, cfg, roi_from_arg(roi, cfg.and_block),
                          roi_flag="--roi" if roi is not None else None)
    cfg = pre.config(cfg)
    be, form = backend_for(backend, recording, pre, cfg, andpool)
    res = train(pre, cfg, be, movements=None if truth is None else truth.movements,
                max_loops=max_loops or cfg.max_loops, progress=progress, labels_source=labels)
    _warn_weights(cfg, res.w)
    cfg = cfg.replace(prior_means=tuple(float(v) for v in res.priors.means),
                      prior_widths=tuple(float(v) for v in res.priors.widths), prior_rotation=0.0)
    training = training_record(res, cfg, backend=backend, recording=recording, truth=truth)
    summary = train_summary(res, cfg, pre, backend=backend, truth=truth)
    summary["andpool"] = andpool_summary(be, form)
    summary["weight_updates_counted_by"] = "host (lit frames with a leg label, per pass)"
    if isinstance(be, LavaPipeline):  # the learning counters the Lava run itself counted
        n = be.info["weight_updates"]
        summary.update(weight_updates=n, synapse_updates=n * cfg.n_inputs, weight_updates_host=res.weight_updates,
                       weight_updates_counted_by=("lava: Alg1Dense's update counter" if backend == "lava" else
                                                  "lava: LabelLIF's back-propagating spikes to LearningDense"))
    if res.iterations_to_converge is None and not write_unconverged:
        return res
    with OutputDir(out_dir) as out:
        write_model_dir(out, res, cfg, pre, training=training, summary=summary)
    return res


def _warn_weights(cfg, w) -> None:
    import warnings

    from neuromap.loihi.mapping import weight_warning

    if note := weight_warning(cfg, w):
        warnings.warn(f"lava-fixed (its Loihi mapping) of these trained weights: {note}", stacklevel=2)
