"""``neuromap report RUN_DIR [RUN_DIR ...] --out DIR``: the energy report of one or more runs.

One self-contained HTML page and a Markdown page with the figures (energy per leg movement
stacked by component for every profile, energy vs noise level when several runs are given, the
Andpool gate-energy range) and every table as CSV. The first run is the one broken down; the
others (e.g. the same gait at other noise levels) only enter the energy-vs-noise comparison.
"""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="energy report (HTML + Markdown + CSV) of imitate runs",
                       description=__doc__)
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories from neuromap imitate")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--static", action="store_true", help="count static power too (off by default)")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from neuromap.workflows.report import energy_report_to_dir

    out = energy_report_to_dir(args.runs, args.out, include_static=args.static)
    print(f"report: wrote {out}/energy_report.html and energy_report.md", file=sys.stderr)
    return 0
