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

    from neuromap.energy.counters import collect
    from neuromap.energy.tables import energy_report_tables
    from neuromap.report import energy_figures as ef
    from neuromap.report.page import Report

    for r in args.runs:
        collect(r)  # a directory without counters is a UserError before anything is written
    tables = energy_report_tables(*args.runs, include_static=args.static)
    rep = Report(f"Energy of {args.runs[0]}", args.out)
    try:
        rep.text(f"Energy of the run in `{args.runs[0]}` under every shipped hardware profile (`energy/*.toml`, "
                 f"each number with its source). "
                 + ("Static power is **included**." if args.static else
                    "Dynamic energy only: static power (leakage, clocks, idle chip) is **not** counted."))
        if "claims" in tables:
            rep.table("energy_claims", tables["claims"], "the paper's energy claims judged")
        rep.table("energy_totals", tables["totals"], "totals per profile, per run / frame / movement / gait cycle")
        rep.table("energy_breakdown", tables["breakdown"], "breakdown by component")
        ef.plot_breakdown(args.runs[0], path=rep.figure_path("energy_breakdown"), include_static=args.static)
        rep.figure("energy_breakdown", "energy per leg movement, stacked by component, per profile")
        if "vs_noise" in tables:
            rep.table("energy_vs_noise", tables["vs_noise"], "energy per leg movement vs background noise")
            ef.plot_energy_vs_noise(list(args.runs), path=rep.figure_path("energy_vs_noise"),
                                    include_static=args.static)
            rep.figure("energy_vs_noise", "energy per leg movement vs background noise level")
        rep.table("andpool_range", tables["andpool_range"], "the Andpool as 14 nm logic: low / typical / high")
        ef.plot_andpool_range(args.runs[0], path=rep.figure_path("andpool_range"))
        rep.figure("andpool_range", "Andpool gate-energy range")
        out = rep.write("energy_report")
    except BaseException:
        rep.discard()
        raise
    print(f"report: wrote {out}/energy_report.html and energy_report.md", file=sys.stderr)
    return 0
