"""The energy report of one or more runs (``neuromap report`` and the demo).

One self-contained HTML page and a Markdown page (:class:`neuromap.report.page.Report`) with the
figures (energy per leg movement stacked by component for every profile, energy vs noise level
when several runs are given, the Andpool gate-energy range) and every table as CSV.
"""
from __future__ import annotations


def energy_report_to_dir(runs, out_dir, *, include_static: bool = False):
    """Write ``energy_report.html``/``.md`` for ``runs`` (the first is broken down) into ``out_dir``;
    the folder written."""
    from neuromap.energy.counters import collect
    from neuromap.energy.tables import energy_report_tables
    from neuromap.report import energy_figures as ef
    from neuromap.report.page import Report

    for r in runs:
        collect(r)  # a directory without counters is a UserError before anything is written
    tables = energy_report_tables(*runs, include_static=include_static)
    rep = Report(f"Energy of {runs[0]}", out_dir)
    try:
        rep.text(f"Energy of the run in `{runs[0]}` under every shipped hardware profile (`energy/*.toml`, "
                 f"each number with its source). "
                 + ("Static power is **included**." if include_static else
                    "Dynamic energy only: static power (leakage, clocks, idle chip) is **not** counted."))
        if "claims" in tables:
            rep.table("energy_claims", tables["claims"], "the paper's energy claims judged")
        rep.table("energy_totals", tables["totals"], "totals per profile, per run / frame / movement / gait cycle")
        rep.table("energy_breakdown", tables["breakdown"], "breakdown by component")
        ef.plot_breakdown(runs[0], path=rep.figure_path("energy_breakdown"), include_static=include_static)
        rep.figure("energy_breakdown", "energy per leg movement, stacked by component, per profile")
        if "vs_noise" in tables:
            rep.table("energy_vs_noise", tables["vs_noise"], "energy per leg movement vs background noise")
            ef.plot_energy_vs_noise(list(runs), path=rep.figure_path("energy_vs_noise"),
                                    include_static=include_static)
            rep.figure("energy_vs_noise", "energy per leg movement vs background noise level")
        rep.table("andpool_range", tables["andpool_range"], "the Andpool as 14 nm logic: low / typical / high")
        ef.plot_andpool_range(runs[0], path=rep.figure_path("andpool_range"))
        rep.figure("andpool_range", "Andpool gate-energy range")
        out = rep.write("energy_report")
    except BaseException:
        rep.discard()
        raise
    return out
