"""``neuromap validate REC --model MODEL_DIR --out DIR``: run every backend on the same input
frames and compare them pairwise (``crossval.json`` + ``crossval.md``/``.html`` report). Exit 3,
writing nothing, when a backend is missing or fails, or when backends meant to agree do not
(the targets are neuromap.crossval.verdict's: float backends identical spike steps, lava-fixed
nearly all spikes within ±1 step)."""
from __future__ import annotations

from neuromap.commands._common import add_andpool_arg, add_deadline_arg, add_roi_arg


def add_parser(sub) -> None:
    from neuromap.snn import BACKENDS

    p = sub.add_parser("validate", help="cross-validate the backends on one recording", description=__doc__)
    p.add_argument("recording")
    p.add_argument("--model", required=True, help="trained model directory (from neuromap train)")
    p.add_argument("--out", required=True, help="folder for crossval.json and the report")
    p.add_argument("--backends", default=",".join(BACKENDS), metavar="LIST",
                   help=f"comma-separated backends, the first is the reference (default {','.join(BACKENDS)})")
    p.add_argument("--brian2-target", default=None, choices=("numpy", "cython", "cpp_standalone"),
                   help="Brian2 code generation target (default numpy, or $NEUROMAP_BRIAN2_TARGET)")
    p.add_argument("--no-loihi-check", action="store_true",
                   help="skip re-running the lava-fixed integer parameters on brian2-loihi")
    add_roi_arg(p)
    add_deadline_arg(p)
    add_andpool_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Exit 0 only when every backend ran and those meant to agree do (the workflow logs the
    comparison's lines itself, so they are shown also when the verdict fails: exit 3)."""
    import sys

    from neuromap.workflows.validate import validate_to_dir

    def log(msg):
        print(f"validate: {msg}", file=sys.stderr, flush=True)

    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    result = validate_to_dir(args.recording, args.model, args.out, backends=backends, roi=args.roi,
                             brian2_target=args.brian2_target, loihi=not args.no_loihi_check, log=log,
                             deadline_s=args.deadline, andpool=args.andpool)
    log(f"wrote {args.out}/crossval.json and crossval.md")
    return 0
