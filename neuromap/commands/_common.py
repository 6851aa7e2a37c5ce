"""Helpers shared by the subcommands: the --roi and --deadline arguments and progress bars."""
from __future__ import annotations

import sys


def add_roi_arg(p) -> None:
    p.add_argument("--roi", default=None, metavar="auto|X,Y,W,H",
                   help="region of interest on the sensor (default: the model's; 'auto' finds the robot)")


def add_deadline_arg(p) -> None:
    p.add_argument("--deadline", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit for the command's Lava runs together (host work not counted): past it "
                        "every Lava worker is stopped, "
                        "nothing is written to --out, one error: line, exit code 3")


def add_andpool_arg(p) -> None:
    p.add_argument("--andpool", default=None, choices=("logic", "neurons", "host"),
                   help="Lava backends: where the 10x10 Andpool runs: 'logic' (default) or 'neurons' as Lava "
                        "processes in the same network (which frames the events itself), 'host' = numpy first")


def progress_bar(total, desc, unit, quiet=False):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=quiet or None, file=sys.stderr, leave=False)
