"""``energy.md``: one run's energy under one profile, as Markdown readable without the paper."""
from __future__ import annotations

from neuromap.energy.units import fmt_j as _fmt_j


def energy_markdown(energies: dict, sanafe=None) -> str:
    """``energy.md``: the phases of one run under one profile, readable without the paper."""
    first = next(iter(energies.values()))
    p = first.profile
    out = [f"# Energy of `{first.counters.run_dir}` — profile `{p.name}`", "", f"{p.title}. {p.description}".strip(), ""]
    if first.include_static and p.static is None:
        out += ["Static power was asked for, but this profile gives none: static_j = 0 (dynamic energy only).", ""]
    elif first.include_static:
        out += ["**INCLUDES STATIC POWER** (an order-of-magnitude chip figure: see its source below).", ""]
    else:
        out += ["Dynamic energy only: static power (leakage, clocks, idle chip) is **not** counted.", ""]
    for phase, e in energies.items():
        c = e.counters
        out += [f"## {phase} phase", "",
                f"{c.n_frames} frames of {c.dt * 1e3:g} ms ({c.duration_s:g} s), {c.total('events')} DVS events in the ROI, "
                f"{c.total('input_spikes')} input spikes (lit I10 pixels), {c.total('output_spikes')} output spikes, "
                f"{c.movements if c.movements is not None else 'unknown'} leg movements"
                + (f", {c.loops} passes over the training recording" if c.phase == "train" else "") + ".", "",
                "| scope | total | SNN | Andpool |" + (" static |" if e.include_static else ""),
                "|---|---|---|---|" + ("---|" if e.include_static else "")]
        for scope in ("run", "frame", "movement", "gait_cycle"):
            s = e.summary(scope)
            if s is None:
                continue
            cells = [f"{_fmt_j(s[k + '_j'])} ({_fmt_j(s[k + '_j_low'])}–{_fmt_j(s[k + '_j_high'])})"
                     for k in ("total", "snn", "andpool") + (("static",) if e.include_static else ())]
            out.append(f"| per {scope.replace('_', ' ')} | " + " | ".join(cells) + " |")
        out += ["", "| component | group | count | energy each | energy | low–high | source |", "|---|---|---|---|---|---|---|"]
        for l in e.lines + ([e.static] if e.include_static and e.static else []):
            cnt = f"{l.count:.6g}" if l.count_low == l.count_high else f"{l.count:.6g} ({l.count_low:.6g}–{l.count_high:.6g})"
            out.append(f"| {l.name} | {l.group} | {cnt} {l.counter} | {_fmt_j(l.unit_j)} | {_fmt_j(l.energy_j)} | "
                       f"{_fmt_j(l.energy_low_j)}–{_fmt_j(l.energy_high_j)} | {l.source} |")
        out += [""] + [f"- {n}" for n in e.notes] + [""]
    m = p.mapping
    out += ["## Mapping", "", f"SNN on {m.snn_cores} core(s); each input spike crosses {m.hops_ew} east-west and "
            f"{m.hops_ns} north-south tile hops ({m.source}).", ""]
    if sanafe is not None:
        out += ["## SANA-FE cross-check", "", sanafe.markdown(), ""]
    out += ["Equations: `neuromap.energy.account` and `neuromap.energy.counters` docstrings.", ""]
    return "\n".join(out)


