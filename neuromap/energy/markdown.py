"""``energy.md``: one run's energy under one profile, as Markdown readable without the paper."""
from __future__ import annotations

from neuromap.energy.profile import GROUPS
from neuromap.energy.units import fmt_j as _fmt_j


def _spikes(c) -> str:
    """The run's spikes in words: the output population's (to the robot) and, in a network with hidden
    populations, every neuron's (routed on the chip)."""
    if "robot_spikes" not in c.per_frame:
        return f"{c.total('output_spikes')} output spikes"
    hidden = c.total("output_spikes") - c.total("robot_spikes")
    return (f"{c.total('robot_spikes')} output spikes (the output population's {c.n_output_neurons} neurons: "
            f"what goes to the robot) and {hidden} spikes of the other {c.n_neurons - c.n_output_neurons} neurons "
            f"({c.total('output_spikes')} spikes routed on the chip)")


def energy_markdown(energies: dict, sanafe=None, *, scenario: str = "this-run", power: str = "always-on",
                    metrics: dict | None = None) -> str:
    """``energy.md``: the phases of one run under one profile, readable without the paper."""
    first = next(iter(energies.values()))
    p = first.profile
    if first.mapping is None:   # an Energy built by hand
        from neuromap.energy.derived import network_mapping

        first.mapping = network_mapping(first.counters, p)
    out = [f"# Energy of `{first.counters.run_dir}` — profile `{p.name}`", "", f"{p.title}. {p.description}".strip(), ""]
    if first.include_static and p.static is None:
        out += ["Static power was asked for, but this profile gives none: static_j = 0 (dynamic energy only).", ""]
    elif first.include_static:
        out += ["**INCLUDES STATIC POWER** (a whole-chip idle figure: see its source and range below).", ""]
    else:
        out += ["Chip static power is **not** counted (`--static` adds it); the leakage of the Andpool logic and the "
                "bitmap is, in their stages, where this profile prices them.", ""]
    out += [f"Activity scenario: **{scenario}**; power scenario: **{power}**. Stages this profile prices: "
            f"{', '.join(p.groups)}; not priced: {', '.join(g for g in GROUPS if g not in p.groups) or 'none'}.", ""]
    for phase, e in energies.items():
        c = e.counters
        out += [f"## {phase} phase", "",
                f"{c.n_frames} frames of {c.dt * 1e3:g} ms ({c.duration_s:g} s), {c.total('events')} DVS events in the ROI, "
                f"{c.total('input_spikes')} input spikes (lit I10 pixels), {_spikes(c)}, "
                f"{c.movements if c.movements is not None else 'unknown'} leg movements"
                + (f", {c.loops} passes over the training recording" if c.phase == "train" else "") + ".", "",
                f"Andpool: {e.andpool_form}.", "",
                "| scope | total | " + " | ".join(GROUPS) + " |" + (" static |" if e.include_static else ""),
                "|---|---|" + "---|" * len(GROUPS) + ("---|" if e.include_static else "")]
        for scope in ("run", "frame", "movement", "gait_cycle"):
            s = e.summary(scope)
            if s is None:
                continue
            cells = [f"{_fmt_j(s[k + '_j'])} ({_fmt_j(s[k + '_j_low'])}–{_fmt_j(s[k + '_j_high'])})"
                     for k in ("total",) + GROUPS + (("static",) if e.include_static else ())]
            out.append(f"| per {scope.replace('_', ' ')} | " + " | ".join(cells) + " |")
        out += ["", "| component | group | count | energy each | energy | low–high | source |", "|---|---|---|---|---|---|---|"]
        for l in e.lines + ([e.static] if e.include_static and e.static else []):
            cnt = f"{l.count:.6g}" if l.count_low == l.count_high else f"{l.count:.6g} ({l.count_low:.6g}–{l.count_high:.6g})"
            out.append(f"| {l.name} | {l.group} | {cnt} {l.counter} | {_fmt_j(l.unit_j)} | {_fmt_j(l.energy_j)} | "
                       f"{_fmt_j(l.energy_low_j)}–{_fmt_j(l.energy_high_j)} | {l.source} |")
        out += [""] + [f"- {n}" for n in e.notes] + [""]
    m, cm = p.mapping, first.mapping
    out += ["## Mapping", "", f"The network takes {cm.cores} core(s): {cm.fit_text()} ({cm.how}). "
            f"Each input spike reaches {cm.input_fanout} core(s) and crosses {cm.hops_ew} east-west and "
            f"{cm.hops_ns} north-south tile hops to each ({m.source})"
            + (f"; the chip's own timestep is {m.timestep_s * 1e3:g} ms" if m.timestep_s else "") + ".", ""]
    if metrics:
        out += ["## NeuroBench metrics and timing", "", "| metric | value |", "|---|---|"]
        out += [f"| {k} | {v:.6g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in metrics.items()]
        out += [""]
    if sanafe is not None:
        out += ["## SANA-FE cross-check", "", sanafe.markdown(), ""]
    out += ["Equations: `neuromap.energy.account` and `neuromap.energy.counters` docstrings.", ""]
    return "\n".join(out)


