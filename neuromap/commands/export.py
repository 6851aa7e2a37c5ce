"""``neuromap export MODEL_DIR --format nir --out NET.nir``: write a trained model as a NIR graph
(Andpool as SumPool2d + Threshold, Flatten, Affine with the trained 8-bit weights, the neurons as
CubaLIF from the Loihi fixed-point mapping; see docs/nir.md)."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="write a trained model as a NIR graph", description=__doc__)
    p.add_argument("model", help="trained model directory (from neuromap train)")
    p.add_argument("--format", default="nir", choices=("nir",), help="output format (only nir)")
    p.add_argument("--out", required=True, help="the .nir file to write (HDF5)")
    p.add_argument("--check", default=None, metavar="REC",
                   help="measure the spike agreement of the graph with the conductance model on this "
                        "recording and write it into the graph's metadata")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys
    from pathlib import Path

    from neuromap.errors import UserError
    from neuromap.nir.export import agreement, export_graph, write_nir

    out = Path(args.out)
    if out.is_dir():
        raise UserError(f"--out {out} is a directory; give a file name such as net.nir")
    check = agreement(args.model, args.check) if args.check else None
    graph = export_graph(args.model, check=check)
    write_nir(graph, out)
    msg = f"wrote {out} ({len(graph.nodes)} nodes)"
    if check:
        msg += (f"; vs the conductance model on {args.check}: {check['same_step']}/{check['conductance_spikes']} "
                f"spikes at the same step, {check['within_1_step']} within 1 step, {check['nir_spikes']} NIR spikes")
    print(f"export: {msg}", file=sys.stderr)
    return 0
