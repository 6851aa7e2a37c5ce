"""``neuromap import NET.nir --out MODEL_DIR``: turn a NIR graph (Input, Affine, Linear, Conv2d,
SumPool2d, Flatten, LIF, CubaLIF, IF, LI, CubaLI, Output; feed-forward, recurrence within a layer)
into a model directory that imitate, validate and energy run on numpy, Brian2, Lava and Lava fixed.
The graph's input is one binary image per step: neuromap's Andpooled frame I10 (block --and-block),
unless the graph starts with its own Andpool (SumPool2d + Threshold), which then takes the ROI."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="turn a NIR graph into a model directory", description=__doc__)
    p.add_argument("graph", help="the .nir file (HDF5) to read")
    p.add_argument("--out", required=True, help="model directory to write")
    p.add_argument("--dt", type=float, default=None,
                   help="seconds per step, when the graph's metadata has no 'dt' (neuromap frames are 0.04 s); "
                        "a value other than the graph's own dt is refused")
    p.add_argument("--and-block", type=int, default=None,
                   help="Andpool block in front of the graph's input (default 10; refused when the "
                        "graph has its own Andpool)")
    p.add_argument("--roi", default=None, metavar="auto|X,Y,W,H",
                   help="region of interest of the sensor the input covers (default: the graph's, or auto)")
    p.set_defaults(func=run)


def _roi(text):
    from neuromap.errors import UserError

    if text is None or text == "auto":
        return text
    try:
        v = tuple(int(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 4 or min(v) < 0 or v[2] == 0 or v[3] == 0:
        raise UserError(f"--roi must be auto or X,Y,W,H (non-negative integers), got {text!r}")
    return v


def run(args) -> int:
    import sys

    from neuromap.errors import UserError
    from neuromap.nir.model import import_to_dir

    if args.and_block is not None and args.and_block < 1:
        raise UserError("--and-block must be >= 1")
    if args.dt is not None and not args.dt > 0:
        raise UserError("--dt must be a positive number of seconds")
    info = import_to_dir(args.graph, args.out, dt=args.dt, and_block=args.and_block, roi=_roi(args.roi))
    pops = ", ".join(f"{p['name']} {p['kind']}({p['n']})" for p in info["populations"])
    ap = f"Andpool {info['andpool_block']}x{info['andpool_block']} -> " if info["andpool_block"] else ""
    print(f"import {args.graph}: {ap}{pops}; output {info['output']}; dt {info['dt']} s; wrote {args.out}",
          file=sys.stderr)
    return 0
