"""The paper's energy claims (Ting et al., Sec. IV) judged against what each profile gives for a run."""
from __future__ import annotations

from neuromap.energy.account import Energy, account
from neuromap.energy.counters import Counters
from neuromap.energy.profile import GROUPS, SNN_PROFILES, Profile, load_profile
from neuromap.energy.units import fmt_j as _fmt_j
from neuromap.errors import UserError

# ---- the paper's claims, judged --------------------------------------------------------------
#: The paper's claims (Sec. IV): name, scope, what is summed, (low, high) in J, and where the range comes
#: from. The tolerance of an "≈" claim is the range the paper's own arithmetic spans (1-3 input spikes x
#: 1.7 nJ; 2-3 nJ per Andpool), up to the figure it rounded to -- not a factor chosen here.
#: What is summed: "snn", "andpool_switching" (the Andpool's dynamic terms, no leakage: the paper's
#: 'Boolean computing'), "snn+andpool_switching", "stages" (every stage of the system, leakage
#: included, no chip static power), "stages+static" (plus chip static power, always-on) and
#: "stages+static-gated" (the chip power-gated between frames); which priced lines each sums, for its value
#: and for the words beside it alike: :func:`claim_lines`.
CLAIMS = (
    ("SNN ≈ 5 nJ per leg movement", "movement", "snn", (1.7e-9, 5.1e-9),
     "'The input fires 1~3 spikes during the movement of a single leg ... around 5nJ': 1-3 x 1.7 nJ = 1.7-5.1 nJ"),
    ("Andpool 2–3 nJ per application", "application", "andpool_switching", (2e-9, 3e-9),
     "'The Boolean computing of the Andpool filter costs approximately 2~3 nJ'"),
    ("≈ 10 nJ per leg movement (SNN + Andpool)", "movement", "snn+andpool_switching", (3.7e-9, 10e-9),
     "'the total computational energy consumption of processing one leg is 10nJ': its own parts give "
     "1.7-5.1 nJ + 2-3 nJ = 3.7-8.1 nJ, rounded up to 10 nJ"),
    ("sub-µJ system per leg movement (every stage, no chip static power)", "movement", "stages", (0.0, 1e-6),
     "'a conservative estimation of the system energy cost is at the sub-µJ level'"),
    ("sub-µJ system per leg movement (with chip static power, always on)", "movement", "stages+static", (0.0, 1e-6),
     "same claim, counting the chip's static power over the movement's duration"),
    ("sub-µJ system per leg movement (chip power-gated between frames)", "movement", "stages+static-gated", (0.0, 1e-6),
     "same claim, the chip's static power only for its busy time per frame"),
)


def factor_text(v: float, lo: float, hi: float) -> tuple[float, str]:
    """(factor, words): how far ``v`` lies outside [lo, hi] (1.0 inside), computed, not rounded by hand."""
    if v > hi:
        f = v / hi if hi > 0 else float("inf")
        return f, f"{f:.3g}x above"
    if v < lo:
        f = lo / v if v > 0 else float("inf")
        return f, f"{f:.3g}x below"
    return 1.0, "within"


def claim_lines(e: Energy, what: str) -> list:
    """The priced lines of ``e`` whose sum is the value of a claim that sums ``what`` (:data:`CLAIMS`):
    the one definition the claim's value (:func:`claim_sum`, :func:`judge_claims`) and the words
    beside it (its largest part, its composition) are both computed from, so that they describe
    the same quantity. The Andpool's switching is its dynamic terms (every Andpool line but the
    leakage ones, priced per second); ``stages+static*`` adds the chip's static line, which replaces
    the SNN's events where the profile's per-event figures already hold static power (TrueNorth's
    all-in 26 pJ: :attr:`neuromap.energy.profile.Static.inside_unit_energies`)."""
    snn = [ln for ln in e.lines if ln.group == "snn"]
    switching = [ln for ln in e.lines if ln.group == "andpool" and not ln.counter.endswith("_seconds")]
    if what == "snn":
        return snn
    if what == "andpool_switching":
        return switching
    if what == "snn+andpool_switching":
        return snn + switching
    if what == "stages":
        return list(e.lines)
    if what.startswith("stages+static"):
        inside = e.profile.static is not None and e.profile.static.inside_unit_energies
        return [ln for ln in e.lines if not (inside and ln.group == "snn")] + ([e.static] if e.static else [])
    raise KeyError(f"unknown claim sum {what!r}")


def claim_sum(e: Energy, what: str) -> tuple[float, float, float]:
    """(typical, low, high) J of :func:`claim_lines` (each at its unit energy's typical / low / high)."""
    ls = claim_lines(e, what)
    return (sum(ln.energy_j for ln in ls), sum(ln.energy_low_j for ln in ls), sum(ln.energy_high_j for ln in ls))


#: The parts of a claim's composition, in the system's order (stages, then the chip's static power).
PARTS = ("ingestion", "Andpool switching", "Andpool leakage", "SNN", "I/O", "chip static")


def _part(ln) -> str:
    """The part of the system (:data:`PARTS`) a priced line belongs to (for a claim's composition)."""
    if ln.group == "andpool":
        return "Andpool leakage" if ln.counter.endswith("_seconds") else "Andpool switching"
    return {"snn": "SNN", "io": "I/O", "static": "chip static"}.get(ln.group, ln.group)


def _reason(lines: list, div: float) -> str:
    """The largest of a claim's ``lines``, as a share of their sum (per ``div``: movement or application)."""
    tot = sum(ln.energy_j for ln in lines)
    if tot <= 0:
        return "no energy in what this claim sums"
    top = max(lines, key=lambda ln: ln.energy_j)
    each = f"{top.unit_j:.3g} W" if top.group == "static" else _fmt_j(top.unit_j)
    return (f"largest part: {top.name} {top.energy_j / tot:.0%} ({top.count / div:.3g} {top.counter} "
            f"x {each} each)")


def _composition(e: Energy, what: str, lines: list, div: float) -> str:
    """What a claim's value is made of, part by part (its own lines: the parts add up to its value)."""
    parts: dict = {}
    for ln in sorted(lines, key=lambda ln: PARTS.index(_part(ln)) if _part(ln) in PARTS else len(PARTS)):
        parts[_part(ln)] = parts.get(_part(ln), 0.0) + ln.energy_j / div
    lg = e.profile.andpool_logic
    by = f" (priced by {lg.profile})" if lg is not None and lg.profile != e.profile.name else ""
    words = " + ".join(f"{k} {_fmt_j(v)}" + (by if k.startswith("Andpool") else "") for k, v in parts.items())
    ids = {id(ln) for ln in lines}
    left = [ln for ln in e.lines if ln.group == "andpool" and id(ln) not in ids]
    if left and any(ln.group == "andpool" for ln in lines):
        words += (f"; not in it: the Andpool's leakage, {_fmt_j(sum(ln.energy_j for ln in left) / div)} (the paper's "
                  "'Boolean computing' is switching)")
    return f"composition: {words}"


def _profile_note(e: Energy, what: str, lines: list, div: float) -> str:
    p = e.profile.name
    c = e.counters
    spm = c.total("input_spikes") / c.movements if c.movements else float("nan")
    fpm = c.n_frames / c.movements if c.movements else float("nan")
    if p == "paper-unit-prices":
        if what == "snn":
            return (f"reproduces the paper's arithmetic ({spm:.3g} input spikes x 1.7 nJ), but no Loihi figure is "
                    "1.7 nJ per spike: Davies et al. 2018 Table 2 gives 1.7 pJ for a within-tile spike")
        if what != "andpool_switching":
            return (f"{c.total('andpool_applications') / c.movements:.3g} Andpool applications per movement "
                    f"(this run: one per {c.dt * 1e3:g} ms frame, {fpm:.3g} frames per movement; the paper's "
                    f"arithmetic: one); {_composition(e, what, lines, div)}")
        return "the paper's literal figure"
    if what == "snn" and e.lines:
        nu = sum(l.energy_j for l in lines if l.counter.startswith("neuron_updates"))
        sp = sum(l.energy_j for l in lines if not l.counter.startswith("neuron_updates"))
        if nu > sp:
            return (f"neuron updates every step ({c.n_neurons} neurons x {fpm:.3g} frames per movement) outweigh the "
                    f"{spm:.3g} input spikes per movement ({_fmt_j(nu / c.movements)} vs {_fmt_j(sp / c.movements)})")
        return f"{spm:.3g} input spikes per movement; per-spike costs dominate"
    if what == "andpool_switching" and e.profile.andpool_logic is not None:
        return ("14 nm logic switches only where pixels are lit: femtojoules per node, so picojoules per frame; "
                "the paper's 2-3 nJ needs every one of 3600x100x6 transistors to switch at ~1 fJ")
    if what.startswith("stages+static") and lines and max(lines, key=lambda ln: ln.energy_j).group == "static":
        return "static power over the movement's duration outweighs every dynamic term"
    if what.startswith("stages") or what == "snn+andpool_switching":
        return f"{_composition(e, what, lines, div)}, against the paper's ≈5 nJ of input spikes + 2-3 nJ of Andpool"
    return ""


def _applications(e: Energy) -> float:
    c = e.counters
    per_app = any(ln.counter == "andpool_applications" for ln in e.lines if ln.group == "andpool")
    return float(c.total("andpool_applications") if per_app else c.n_frames)


def judge_claims(run_dir, profiles=SNN_PROFILES + ("cmos14nm",), *, counters: Counters | None = None,
                 scenarios=("this-run", "paper-activity")):
    """The paper's energy claims beside what each profile gives, under each activity scenario (a DataFrame).

    Columns: claim, scenario, scope, claimed_low_j, claimed_high_j, claim_source, profile, value_j,
    value_low_j, value_high_j, factor (how far the typical value lies outside the claimed range, 1
    inside), verdict, reason. A claim *holds* when the typical value lies in the claimed range, *holds
    within the band only* when only the profile's [low, high] band overlaps it, *does not hold* when the
    band lies entirely outside (the verdict says by which computed factor).
    """
    import pandas as pd

    from neuromap.energy.counters import collect
    from neuromap.energy.scenarios import scenario_energy

    c = counters if counters is not None else collect(run_dir)
    if not c.movements:
        raise UserError(f"{c.run_dir}: summary.json has no ground-truth 'movements' count: the claims are per leg movement")
    rows = []
    for p in profiles:
        prof = p if isinstance(p, Profile) else load_profile(p)
        for scen in scenarios:
            # the claims of one profile and scenario price the same activity: each (static, power) choice
            # and band end is accounted once, not once per claim
            memo = {}

            def priced(key, f, *args, _memo=memo):
                if key not in _memo:
                    _memo[key] = f(*args)
                return _memo[key]

            for claim, scope, what, (lo, hi), src in CLAIMS:
                if what != "andpool_switching" and not prof.has_snn:
                    continue
                if what == "andpool_switching" and prof.andpool_logic is not None and prof.andpool_logic.profile != prof.name:
                    continue  # the Andpool of another profile (judged on that profile's row)
                if what.startswith("stages") and set(prof.groups) != set(GROUPS):
                    continue  # a system claim needs every stage priced (paper-unit-prices prices two)
                if what.startswith("stages+static") and prof.static is None:
                    continue
                if what == "stages+static-gated" and prof.timing is None:
                    continue
                power = "gated" if what.endswith("gated") else "always-on"
                st = what.startswith("stages+static")
                e, bands = priced(("bands", st, power),
                                  lambda: scenario_energy(c, prof, scen, include_static=st, power=power))
                inside = what.startswith("stages+static") and prof.static.inside_unit_energies
                lines = claim_lines(e, what)            # what the value sums: its words are made of these too
                v = sum(ln.energy_j for ln in lines)
                if inside:
                    # the all-in per-event figure holds static power at a busy benchmark's activity only: for
                    # this network the chip's power over the time replaces the SNN's events
                    ln = e.static
                    _, vl, vh = (t - sn + x for t, sn, x in zip(bands["total"], bands["snn"],
                                                                (ln.energy_j, ln.energy_low_j, ln.energy_high_j)))
                elif what.startswith("stages"):
                    _, vl, vh = bands["total"]
                else:
                    _, vl, vh = claim_sum(e, what)
                    _, vl2, _ = claim_sum(priced(("end", "low", power), scenario_energy_low, c, prof, scen, "low", power), what)
                    _, _, vh2 = claim_sum(priced(("end", "high", power), scenario_energy_low, c, prof, scen, "high", power),
                                          what)
                    vl, vh = min(vl, vl2), max(vh, vh2)
                div = float(c.movements) if scope == "movement" else _applications(e)
                if what == "andpool_switching" and v == 0 and vh == 0:
                    continue
                v, vl, vh = v / div, vl / div, vh / div
                lo_, hi_ = lo * (1 - 1e-9), hi * (1 + 1e-9)      # floating-point sums at a bound
                f, words = factor_text(v, lo_, hi_)
                if vh < lo_:
                    verdict = f"does not hold (typical {words}; {_fmt_j(vh)} at most)"
                elif vl > hi_:
                    verdict = f"does not hold (typical {words}; the band's low end {vl / hi:.3g}x above)"
                else:
                    verdict = "holds" if lo_ <= v <= hi_ else f"holds within the band only (typical {words})"
                note = _profile_note(e, what, lines, div)
                reason = "; ".join(x for x in (_reason(lines, div), note) if x)
                if inside:
                    reason = (f"chip power {prof.static.power.typical:g} W over the movement replaces the SNN's all-in "
                              f"events (their 26 pJ holds static power at a busy benchmark's activity); " + reason)
                elif what.startswith("stages+static"):
                    reason = f"static {_fmt_j(e.static_j[0] / div)} of {_fmt_j(v)}; " + reason
                rows.append({"claim": claim, "scenario": scen, "scope": scope, "claimed_low_j": lo, "claimed_high_j": hi,
                             "claim_source": src, "profile": prof.name, "value_j": v, "value_low_j": vl,
                             "value_high_j": vh, "factor": f, "verdict": verdict, "reason": reason})
    return pd.DataFrame(rows)


def scenario_energy_low(c, prof, scen, which, power):
    """The Energy of ``prof`` on the ``which`` (low / high) activity of scenario ``scen``."""
    from neuromap.energy.scenarios import scenario_counters

    return account(scenario_counters(c, scen, which), prof, include_static=False, power=power)
