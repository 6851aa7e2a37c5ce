"""``neuromap demo [--out DIR]``: the whole story on the built-in synthetic recordings."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="render, train, imitate, cross-validate, account energy, write the report",
                       description=__doc__)
    p.add_argument("--out", default="reports", help="report folder (default: reports)")
    p.add_argument("--work", default="build/demo", help="folder for recordings and run directories")
    p.add_argument("--quick", action="store_true", help="default condition only (no noise/pose sweep)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="Dask worker processes of the LocalCluster the steps run on (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the steps on an existing Dask scheduler (its workers must see --work)")
    p.set_defaults(func=run)


def run(args) -> int:
    from neuromap.errors import UserError
    from neuromap.workflows.demo import run as run_demo

    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be >= 1")
    run_demo(args.out, args.work, quick=args.quick, workers=args.workers, scheduler=args.scheduler)
    return 0
