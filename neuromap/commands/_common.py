"""Helpers shared by the subcommands: the --roi, --deadline, --andpool and --workers/--scheduler
arguments and progress bars."""
from __future__ import annotations

import sys


def add_roi_arg(p) -> None:
    p.add_argument("--roi", default=None, metavar="auto|X,Y,W,H",
                   help="region of interest on the sensor, square (W = H: the network's input is a square "
                        "image; default: the model's; 'auto' finds the robot)")


def add_deadline_arg(p) -> None:
    p.add_argument("--deadline", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit for the command's Lava runs together (host work not counted): past it "
                        "every Lava worker is stopped, "
                        "nothing is written to --out, one error: line, exit code 3")


def add_andpool_arg(p) -> None:
    p.add_argument("--andpool", default=None, choices=("logic", "neurons", "host"),
                   help="Lava backends: where the 10x10 Andpool runs: 'logic' (default) or 'neurons' as Lava "
                        "processes in the same network (which frames the events itself), 'host' = numpy first")


def add_cluster_args(p, *, tasks: str, folder: str) -> None:
    """``--workers N | --scheduler ADDRESS`` (one or the other): where the Dask ``tasks`` run;
    ``folder``: the option naming the folder a scheduler's workers must see. Check the values with
    :func:`cluster_options`."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help=f"worker processes of the Dask LocalCluster started for {tasks} (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help=f"run {tasks} on an existing Dask scheduler (e.g. tcp://host:8786); its workers must "
                        f"see {folder}")


def cluster_options(args) -> dict:
    """``workers`` and ``scheduler`` of :func:`add_cluster_args`'s arguments; --workers < 1 -> UserError."""
    from neuromap.errors import UserError

    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be >= 1")
    return {"workers": args.workers, "scheduler": args.scheduler}


def progress_bar(total, desc, unit, quiet=False):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=quiet or None, file=sys.stderr, leave=False)
