"""``neuromap train REC --out MODEL_DIR``: learn the leg associations from a training recording."""
from __future__ import annotations


from neuromap.commands._common import add_andpool_arg, add_deadline_arg, add_roi_arg, progress_bar
from neuromap.snn import BACKENDS


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the SNN on a one-leg-at-a-time recording",
                       description=__doc__)
    p.add_argument("recording")
    p.add_argument("--out", required=True, help="model directory to write (weights.npz, model.toml, training.json)")
    add_roi_arg(p)
    add_deadline_arg(p)
    add_andpool_arg(p)
    p.add_argument("--backend", default="numpy", choices=BACKENDS)
    p.add_argument("--config", default="hexapod_gait", help="model spec: shipped name or TOML path")
    p.add_argument("--max-loops", type=int, default=None, help="cap on passes (default: the model's max_loops)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from neuromap.config import load_model
    from neuromap.errors import UserError
    from neuromap.workflows.train import train_to_dir

    if args.max_loops is not None and args.max_loops < 1:
        raise UserError("--max-loops must be >= 1")
    loops = args.max_loops or load_model(args.config).max_loops
    with progress_bar(loops, "training", "loop", args.quiet) as bar:
        def tick(sc):
            bar.update(1)
            bar.set_postfix(hit=f"{sc.hits}/{sc.movements}", false=sc.false_spikes)

        res = train_to_dir(args.recording, args.out, roi=args.roi, backend=args.backend, config=args.config,
                           max_loops=args.max_loops, progress=tick, deadline_s=args.deadline,
                           andpool=args.andpool)
    status = (f"converged at loop {res.iterations_to_converge}" if res.iterations_to_converge
              else f"did not converge in {res.loops} loops")
    print(f"trained on {args.recording}: {status}; wrote {args.out}", file=sys.stderr)
    return 0
