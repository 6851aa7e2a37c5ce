"""Energy tables of one or more runs under several profiles (pandas DataFrames for reports)."""
from __future__ import annotations

from pathlib import Path

from neuromap.energy.account import account
from neuromap.energy.claims import judge_claims
from neuromap.energy.counters import Counters
from neuromap.energy.profile import SHIPPED, SNN_PROFILES, Profile, load_profile
from neuromap.errors import UserError


def breakdown_table(run_dir, profiles=SHIPPED, *, include_static: bool = False, counters: Counters | None = None):
    """Per-profile, per-component energy of one run (a DataFrame; see :meth:`Energy.components_table`)."""
    import pandas as pd

    from neuromap.energy.counters import collect

    c = counters if counters is not None else collect(run_dir)
    return pd.concat([account(c, p, include_static=include_static).components_table() for p in profiles],
                     ignore_index=True)


def profile_totals_table(run_dir, profiles=SHIPPED, *, include_static: bool = False, counters: Counters | None = None):
    """One row per profile: total/snn/andpool (and static) energy per run, frame, movement, gait cycle."""
    import pandas as pd

    from neuromap.energy.counters import collect

    c = counters if counters is not None else collect(run_dir)
    rows = []
    for p in profiles:
        e = account(c, p, include_static=include_static)
        r = {"profile": e.profile.name, "title": e.profile.title, "phase": c.phase, "includes_static": e.include_static}
        for scope in ("run", "frame", "movement", "gait_cycle"):
            s = e.summary(scope) or {}
            for k, v in s.items():
                r[f"{k}_per_{scope}" if scope != "run" else k] = v
        rows.append(r)
    return pd.DataFrame(rows)


def andpool_range_table(run_dir=None, profile="cmos14nm", *, counters: Counters | None = None):
    """How the Andpool's energy per frame depends on what is assumed (a DataFrame).

    Rows: the paper's literal reading (3600 AND gates x 6 transistors x ~1 fJ), the reading that
    reaches its 2-3 nJ (3600 x 100 x 6 x ~1 fJ), the logic model with every gate and input toggling
    every frame (activity 1), and -- given a run -- the logic model on that run's activity.
    """
    import pandas as pd

    from neuromap.energy.counters import collect

    prof = profile if isinstance(profile, Profile) else load_profile(profile)
    lg = prof.andpool_logic
    if lg is None:
        raise UserError(f"{prof.path}: profile has no [andpool_logic]")
    blocks, bi, k = 3600, 100, None
    c = None
    if counters is not None or run_dir is not None:
        c = counters if counters is not None else collect(run_dir)
        blocks, bi, k = c.n_blocks, c.block_inputs, c.andpool_k
    g = lg.gates(bi, k)          # the AND tree, or the k-of-b*b circuit of the run's Andpool
    rows = [
        {"scenario": "paper, literal: 3600 AND gates x 6 transistors, each switching ~1 fJ",
         "label": "paper: 3600 gates x 6 T x 1 fJ", "gates": 3600,
         "transistors": 3600 * 6, "c_transistor_f": None, "vdd_v": None, "activity": 1.0,
         "energy_per_frame_j": 3600 * 6 * 1e-15, "energy_per_frame_low_j": 3600 * 6 * 1e-15,
         "energy_per_frame_high_j": 3600 * 6 * 1e-15, "source": "paper Sec. IV ('3600 AND gates that consist of six transistors each', 'fJ-level')"},
        {"scenario": "paper's 2-3 nJ: 3600 blocks x 100 inputs x 6 transistors x ~1 fJ, all switching",
         "label": "paper's 2-3 nJ: 3600 x 100 x 6 T x 1 fJ", "gates": 3600 * 100,
         "transistors": 3600 * 100 * 6, "c_transistor_f": None, "vdd_v": None, "activity": 1.0,
         "energy_per_frame_j": 3600 * 100 * 6 * 1e-15, "energy_per_frame_low_j": 3600 * 100 * 6 * 1e-15,
         "energy_per_frame_high_j": 3600 * 100 * 6 * 1e-15, "source": "docs/design.md sec. 3: the only reading that reaches 2-3 nJ"},
    ]
    full = {w: 2 * blocks * g * lg.gate_toggle_energy(w) + 2 * blocks * bi * lg.input_toggle_energy(w)
            for w in ("typical", "low", "high")}
    form = "" if lg.is_and(bi, k) else f" (k-of-n threshold, k = {k} of {bi})"
    rows.append({"scenario": f"{prof.name}{form}: every gate and input toggles every frame (upper bound)",
                 "label": f"{prof.name}: every gate toggles", "gates": blocks * g,
                 "transistors": int(blocks * g * lg.transistors_per_gate), "c_transistor_f": lg.c_transistor.typical,
                 "vdd_v": lg.vdd.typical, "activity": 1.0, "energy_per_frame_j": full["typical"],
                 "energy_per_frame_low_j": full["low"], "energy_per_frame_high_j": full["high"],
                 "source": f"{lg.c_transistor.source}; {lg.vdd.source}"})
    if c is not None:
        from neuromap.energy.claims import claim_sum

        e = account(c, prof)
        sw = claim_sum(e, "andpool_switching")
        T = max(c.n_frames, 1)
        a_typ = sw[0] / T / full["typical"] if full["typical"] else 0.0
        rows.append({"scenario": f"{prof.name} on this run's activity (mean per frame)",
                     "label": f"{prof.name}: this run's activity", "gates": blocks * g,
                     "transistors": int(blocks * g * lg.transistors_per_gate), "c_transistor_f": lg.c_transistor.typical,
                     "vdd_v": lg.vdd.typical, "activity": a_typ, "energy_per_frame_j": sw[0] / T,
                     "energy_per_frame_low_j": sw[1] / T, "energy_per_frame_high_j": sw[2] / T,
                     "source": f"{c.total('i0_lit') / T:.4g} lit I0 and {c.total('input_spikes') / T:.4g} lit I10 pixels per frame; "
                               f"partial_block_activity {lg.partial_block_activity.low:g}-{lg.partial_block_activity.high:g}"})
    return pd.DataFrame(rows)


def energy_report_tables(*run_dirs, profiles=SHIPPED, include_static: bool = False, noise_levels=None) -> dict:
    """Every table the report shows, for the first run dir (and, given several, energy vs noise).

    Returns ``{"totals", "breakdown", "andpool_range", "neurobench", "baselines"[, "claims", "stages",
    "sensitivity"][, "vs_noise"]}`` of DataFrames.
    """
    from neuromap.energy.baselines import baseline_table
    from neuromap.energy.metrics import metrics_table
    from neuromap.energy.scenarios import sensitivity_grid

    import pandas as pd

    from neuromap.energy.counters import collect

    if not run_dirs:
        raise UserError("energy_report_tables needs at least one run directory")
    c = collect(run_dirs[0])
    out = {"totals": profile_totals_table(None, profiles, include_static=include_static, counters=c),
           "breakdown": breakdown_table(None, profiles, include_static=include_static, counters=c),
           "andpool_range": andpool_range_table(None, counters=c)}
    snn = [p for p in profiles if (p if isinstance(p, Profile) else load_profile(p)).has_snn]
    out["neurobench"] = metrics_table(c, snn)
    out["baselines"] = baseline_table(c)
    if c.movements:
        out["claims"] = judge_claims(None, [p for p in profiles], counters=c)
        out["stages"] = stages_table(c, profiles)
        out["sensitivity"] = pd.concat([sensitivity_grid(c, p) for p in ("loihi1", "truenorth")], ignore_index=True)
    if len(run_dirs) > 1:
        out["vs_noise"] = energy_vs_noise_table(run_dirs, noise_levels, profiles=profiles)
    return out


def noise_level(run_dir) -> float | None:
    """The noise level (Hz per pixel) a run's recording was made with, if recorded anywhere."""
    import json

    s = json.loads((Path(run_dir) / "summary.json").read_text())
    for k in ("noise_hz", "noise"):
        if isinstance(s.get(k), (int, float)):
            return float(s[k])
    rec = s.get("recording")
    if isinstance(rec, str):
        from neuromap.events.truth import truth_path

        tp = truth_path(rec)
        if tp.is_file():
            params = json.loads(tp.read_text()).get("params", {})
            for k in ("noise_hz", "noise"):
                if isinstance(params.get(k), (int, float)):
                    return float(params[k])
    return None


def energy_vs_noise_table(run_dirs, noise_levels=None, profiles=SNN_PROFILES, *, include_static: bool = False):
    """Energy per leg movement for several runs that differ in DVS noise (one row per run x profile).
    ``run``: each run directory relative to the folder that holds them all, so that the table (and
    the report it goes into) does not depend on where the runs were made."""
    import os

    import pandas as pd

    from neuromap.energy.counters import collect

    run_dirs = list(run_dirs)
    if noise_levels is None:
        noise_levels = [noise_level(r) for r in run_dirs]
    if len(noise_levels) != len(run_dirs):
        raise UserError("energy vs noise: one noise level per run directory")
    absolute = [os.path.abspath(r) for r in run_dirs]
    base = os.path.commonpath(absolute) if len(absolute) > 1 else os.path.dirname(absolute[0]) if absolute else ""
    if len(absolute) > 1 and base in absolute:
        base = os.path.dirname(base)
    rows = []
    for r, a, nz in zip(run_dirs, absolute, noise_levels):
        if nz is None:
            raise UserError(f"{r}: no noise level recorded (summary.json 'noise_hz' or the recording's truth params)")
        c = collect(r)
        for p in profiles:
            e = account(c, p, include_static=include_static)
            s = e.summary("movement") or e.summary("frame")
            rows.append({"run": Path(os.path.relpath(a, base)).as_posix(), "noise_hz": nz, "profile": e.profile.name,
                         "scope": "movement" if c.movements else "frame", "events": c.total("events"),
                         "input_spikes": c.total("input_spikes"), "output_spikes": c.total("output_spikes"),
                         **{k: v for k, v in s.items()}})
    return pd.DataFrame(rows).sort_values(["profile", "noise_hz"], ignore_index=True)




def stages_table(c: Counters, profiles=SNN_PROFILES, scenarios=("this-run", "paper-activity")):
    """Energy per leg movement by stage (ingestion, Andpool, SNN, I/O) and chip static power under three
    power scenarios, for every profile and activity scenario, with low / high bands (a DataFrame; a stage
    a profile does not price is NaN, a static scenario it cannot price too)."""
    import math

    import pandas as pd

    from neuromap.energy.derived import network_mapping
    from neuromap.energy.profile import GROUPS
    from neuromap.energy.scenarios import scenario_energy

    if not c.movements:
        raise UserError(f"{c.run_dir}: the stage table is per leg movement: the run has no movement count")
    M = float(c.movements)
    rows = []
    for p in profiles:
        prof = p if isinstance(p, Profile) else load_profile(p)
        for scen in scenarios:
            e, b = scenario_energy(c, prof, scen)
            cm = network_mapping(c, prof)     # this run's network on the chip, as the energy prices it
            r = {"profile": prof.name, "scenario": scen, "cores": cm.cores, "fits": cm.fits}
            for g in GROUPS:
                t, lo, hi = b[g] if g in prof.groups else (math.nan,) * 3
                r[f"{g}_j"], r[f"{g}_j_low"], r[f"{g}_j_high"] = t / M, lo / M, hi / M
            r["stages_total_j"], r["stages_total_j_low"], r["stages_total_j_high"] = (x / M for x in b["total"])
            try:   # power-gated between frames: the Andpool logic leaks only for its busy time (the bitmap all frame)
                _, bg = scenario_energy(c, prof, scen, power="gated")
                g = bg["total"]
            except UserError:
                g = (math.nan,) * 3
            r["stages_total_gated_j"], r["stages_total_gated_j_low"], r["stages_total_gated_j_high"] = (x / M for x in g)
            for power in ("always-on", "cores", "gated"):
                try:
                    _, bs = scenario_energy(c, prof, scen, include_static=True, power=power)
                    st = bs["static"]
                    inside = prof.static is not None and prof.static.inside_unit_energies
                    if inside:
                        from neuromap.energy.account import static_line

                        ln = static_line(c, prof, power)
                        st = (ln.energy_j, ln.energy_low_j, ln.energy_high_j)
                except UserError:
                    st = (math.nan,) * 3
                    inside = False
                if prof.static is None:
                    st = (math.nan,) * 3
                key = f"static_{power.replace('-', '_')}"
                r[f"{key}_j"], r[f"{key}_j_low"], r[f"{key}_j_high"] = (x / M for x in st)
            r["static_inside_unit_energies"] = bool(prof.static is not None and prof.static.inside_unit_energies)
            rows.append(r)
    return pd.DataFrame(rows)
