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
    from neuromap.report.energy_section import add_energy_section
    from neuromap.report.page import Report

    for r in runs:
        collect(r)  # a directory without counters is a UserError before anything is written
    rep = Report(f"Energy of {runs[0]}", out_dir)
    try:
        rep.text(f"Energy of the run in `{runs[0]}` under every shipped hardware profile (`energy/*.toml`, "
                 f"each number with its source). "
                 + ("Chip static power is shown as its own stage under three power scenarios"
                    + (" and, with --static, always on in the totals and breakdown." if include_static else ".")))
        add_energy_section(rep, runs[0], noise_runs=list(runs) if len(runs) > 1 else None, heading="Energy by stage",
                           include_static=include_static)
        out = rep.write("energy_report")
    except BaseException:
        rep.discard()
        raise
    return out
