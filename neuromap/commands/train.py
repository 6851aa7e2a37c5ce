"""``neuromap train REC --out MODEL_DIR``: learn the leg associations from a training recording."""
from __future__ import annotations


from neuromap.commands._common import add_deadline_arg, add_roi_arg, progress_bar
from neuromap.snn import BACKENDS


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the SNN on a one-leg-at-a-time recording",
                       description=__doc__)
    p.add_argument("recording")
    p.add_argument("--out", required=True, help="model directory to write (weights.npz, model.toml, training.json)")
    add_roi_arg(p)
    add_deadline_arg(p)
    p.add_argument("--backend", default="numpy", choices=BACKENDS)
    p.add_argument("--config", default="hexapod_gait", help="model spec: shipped name or TOML path")
    p.add_argument("--max-loops", type=int, default=None, help="cap on passes (default: the model's max_loops)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from neuromap.errors import UserError
    from neuromap.config import load_model
    from neuromap.rundir import OutputDir, save_npz, spikes_table
    from neuromap.frames.roi import roi_from_arg
    from neuromap.preprocess import preprocess_path, save_activity
    from neuromap.snn import get_backend
    from neuromap.task.training import train
    from neuromap.events.truth import load_truth

    if args.max_loops is not None and args.max_loops < 1:
        raise UserError("--max-loops must be >= 1")
    cfg = load_model(args.config)
    backend = get_backend(args.backend)
    truth = load_truth(args.recording)
    pre = preprocess_path(args.recording, cfg, roi_from_arg(args.roi, args.recording, cfg.and_block))
    cfg = cfg.replace(roi=pre.roi)
    loops = args.max_loops or cfg.max_loops
    from neuromap.lava_net.runner import command_deadline

    with command_deadline(args.deadline), progress_bar(loops, "training", "loop", args.quiet) as bar:
        def tick(sc):
            bar.update(1)
            bar.set_postfix(hit=f"{sc.hits}/{sc.movements}", false=sc.false_spikes)

        res = train(pre, cfg, backend, movements=None if truth is None else truth.movements,
                    max_loops=loops, progress=tick)
    cfg = cfg.replace(prior_means=tuple(float(v) for v in res.priors.means),
                      prior_widths=tuple(float(v) for v in res.priors.widths), prior_rotation=0.0)
    training = {
        "iterations_to_converge": res.iterations_to_converge,
        "loops": res.loops,
        "converged": res.iterations_to_converge is not None,
        "backend": args.backend,
        "recording": str(args.recording),
        "movements_source": "ground truth" if truth is not None else "leg estimator",
        "label_accuracy": res.label_accuracy,
        "priors": {"mode": cfg.priors, "means_rad": list(cfg.prior_means), "widths_rad": list(cfg.prior_widths)},
        "per_loop": res.per_loop,
    }
    T = pre.n_frames
    summary = {
        "backend": args.backend, "phase": "train", "dt": cfg.dt, "n_frames": T * res.loops,
        "frames_per_loop": T, "loops": res.loops, "n_events": pre.n_events * res.loops,
        "roi": list(pre.roi), "and_block": cfg.and_block, "n_neurons": cfg.n_neurons, "n_inputs": cfg.n_inputs,
        "movements": int(len(truth.movements)) * res.loops if truth is not None else None,
        "weight_updates": res.weight_updates, "synapse_updates": res.weight_updates * cfg.n_inputs,
        "output_spikes": int(res.spikes.sum()),
        "activity_note": "activity.npz covers one pass; training ran `loops` passes over it",
    }
    with OutputDir(args.out) as out:
        save_npz(out.path("weights.npz"), w=res.w)
        out.write_text("model.toml", cfg.to_toml())
        out.write_json("training.json", training)
        out.write_json("summary.json", summary)
        save_activity(pre, out.path("activity.npz"))
        spikes_table(res.spikes, cfg.dt).to_csv(out.path("spikes.csv"), index=False)
        first, last = res.runs[0], res.runs[-1]
        save_npz(out.path("training_traces.npz"), v_first=first.v, g_first=first.g, spikes_first=first.spikes,
                 v_last=last.v, g_last=last.g, spikes_last=last.spikes, labels=res.labels, theta=res.theta)
    status = (f"converged at loop {res.iterations_to_converge}" if res.iterations_to_converge
              else f"did not converge in {res.loops} loops")
    print(f"trained on {args.recording}: {status}; wrote {args.out}", file=sys.stderr)
    return 0
