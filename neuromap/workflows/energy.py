"""What ``neuromap energy`` does: account a run (and its model's training phase) under one
profile, optionally cross-check with SANA-FE, and write the energy files atomically."""
from __future__ import annotations

from neuromap.energy.account import account
from neuromap.energy.markdown import energy_markdown
from neuromap.energy.profile import Profile, load_profile
from neuromap.errors import UserError


def write_energy(run_dir, profile, out_dir, *, include_static: bool | None = None, hops_ew=None, hops_ns=None,
                 sanafe_check: bool | None = None, scenario: str = "this-run", power: str = "always-on",
                 stages=None) -> dict:
    """Account ``run_dir`` (and, for a test run, the training phase of its model) and write
    ``energy.json``, ``energy.csv`` (components x scopes), ``energy_frames.csv`` and ``energy.md``
    atomically into ``out_dir``. Returns the energy.json dict.

    ``sanafe_check``: also simulate the mapped network on SANA-FE (:mod:`neuromap.energy.sanafe`)
    and write ``sanafe_check.json``; None (default) does so for profile ``loihi1-sanafe`` on a test
    run (a run without input spikes or model is then accounted with a note), True insists on it.
    ``scenario``: activity (:data:`neuromap.energy.scenarios.SCENARIOS`); ``power``: static-power scenario
    (:data:`neuromap.energy.account.POWER_MODES`); ``stages``: stages the profile must price (a
    :class:`UserError` names the missing one)."""
    import pandas as pd

    from neuromap.energy.counters import collect, training_dir_of
    from neuromap.atomic import OutputDir

    prof = load_profile(profile) if not isinstance(profile, Profile) else profile
    prof = prof.with_mapping(hops_ew=hops_ew, hops_ns=hops_ns)
    from neuromap.energy.account import POWER_MODES, check_stages
    from neuromap.energy.metrics import neurobench_metrics, timing_metrics
    from neuromap.energy.scenarios import check_scenario, scenario_counters

    check_scenario(scenario)
    if power not in POWER_MODES:
        raise UserError(f"unknown power scenario {power!r} (known: {', '.join(POWER_MODES)})")
    if stages:
        check_stages(prof, stages)
    c = collect(run_dir)
    energies = {c.phase: account(scenario_counters(c, scenario), prof, include_static=include_static, power=power)}
    tdir = training_dir_of(c)
    train_note = None
    if tdir is not None:
        try:
            energies["train"] = account(collect(tdir), prof, include_static=include_static, power=power)
        except UserError as exc:   # the test run's own energy does not depend on it
            train_note = f"training phase ({tdir}) not accounted: {exc}"
            energies[c.phase].notes.append(train_note)
    check = None
    auto = sanafe_check is None
    if auto:
        sanafe_check = prof.name == "loihi1-sanafe" and c.phase == "test"
    if sanafe_check:
        from neuromap.energy.sanafe import sanafe_check as _check

        ref = prof if prof.name == "loihi1-sanafe" else load_profile("loihi1-sanafe").with_mapping(
            hops_ew=prof.mapping.hops_ew, hops_ns=prof.mapping.hops_ns)
        try:
            check = _check(run_dir, ref)
        except UserError as exc:
            if not auto:
                raise
            energies[c.phase].notes.append(f"no SANA-FE simulation: {exc}")
    main = energies[c.phase]
    doc = main.to_dict()
    doc["phases"] = {ph: (e.to_dict() if ph != c.phase else "this document") for ph, e in energies.items()}
    doc["scenario"], doc["power"] = scenario, power
    doc["stages_priced"] = list(prof.groups)
    mt = {**neurobench_metrics(c), **{k: v for k, v in timing_metrics(main).items() if k != "profile"}}
    doc["neurobench"] = mt
    if check is not None:
        doc["sanafe_check"] = check.to_dict()
    rows = []
    for ph, e in energies.items():
        ct = e.components_table()
        for scope in ("run", "frame", "movement", "gait_cycle"):
            s = e.summary(scope)
            if s is None:
                continue
            div = e.scope_divisors()[scope]
            for _, r in ct.iterrows():
                rows.append({"phase": ph, "scope": scope, "group": r["group"], "component": r["component"],
                             "count": r["count"] / div, "unit_j": r["unit_j"], "energy_j": r["energy_j"] / div,
                             "energy_j_low": r["energy_j_low"] / div, "energy_j_high": r["energy_j_high"] / div,
                             "source": r["source"]})
            for k in ("total", "snn", "andpool") + (("static",) if e.include_static else ()):
                rows.append({"phase": ph, "scope": scope, "group": k, "component": f"{k} (sum)", "count": None,
                             "unit_j": None, "energy_j": s[f"{k}_j"], "energy_j_low": s[f"{k}_j_low"],
                             "energy_j_high": s[f"{k}_j_high"], "source": ""})
    with OutputDir(out_dir) as out:
        out.write_json("energy.json", doc)
        pd.DataFrame(rows).to_csv(out.path("energy.csv"), index=False)
        main.frames_table().to_csv(out.path("energy_frames.csv"), index=False)
        out.write_text("energy.md", energy_markdown(energies, check, scenario=scenario, power=power, metrics=mt))
        if check is not None:
            out.write_json("sanafe_check.json", check.to_dict())
    return doc
