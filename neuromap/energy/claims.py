"""The paper's energy claims (Ting et al., Sec. IV) judged against what each profile gives for a run."""
from __future__ import annotations

from neuromap.energy.account import Energy, account
from neuromap.energy.counters import Counters
from neuromap.energy.profile import SNN_PROFILES, Profile, load_profile
from neuromap.energy.units import fmt_j as _fmt_j
from neuromap.errors import UserError

# ---- the paper's claims, judged --------------------------------------------------------------
#: The paper's claims (Sec. IV): name, scope, group, (low, high) in J and how the range was set.
CLAIMS = (
    ("SNN ≈ 5 nJ per leg movement", "movement", "snn", (5e-9 / 1.5, 5e-9 * 1.5),
     "'The input fires 1~3 spikes during the movement of a single leg ... around 5nJ' (≈: within x1.5)"),
    ("Andpool 2–3 nJ per application (one 600x600 frame)", "frame", "andpool", (2e-9, 3e-9),
     "'The Boolean computing of the Andpool filter costs approximately 2~3 nJ'"),
    ("≈ 10 nJ per leg movement (SNN + Andpool)", "movement", "total", (10e-9 / 1.5, 10e-9 * 1.5),
     "'the total computational energy consumption of processing one leg is 10nJ' (≈: within x1.5)"),
    ("sub-µJ system per leg movement (dynamic)", "movement", "total", (0.0, 1e-6),
     "'a conservative estimation of the system energy cost is at the sub-µJ level'"),
    ("sub-µJ system per leg movement (with static power)", "movement", "total+static", (0.0, 1e-6),
     "same claim, counting the chip's static power over the movement's duration"),
)



def _reason(e: Energy, group: str, scope_div: float) -> str:
    lines = [l for l in e.lines if group == "total" or l.group == group]
    tot = sum(l.energy_j for l in lines)
    if tot <= 0:
        return "no energy in this group"
    top = max(lines, key=lambda l: l.energy_j)
    return (f"largest part: {top.name} {top.energy_j / tot:.0%} ({top.count / scope_div:.3g} {top.counter} "
            f"x {_fmt_j(top.unit_j)} each)")


def _profile_note(e: Energy, claim_group: str, scope: str) -> str:
    p = e.profile.name
    c = e.counters
    spm = c.total("input_spikes") / c.movements if c.movements else float("nan")
    fpm = c.n_frames / c.movements if c.movements else float("nan")
    if p == "paper":
        if claim_group == "snn":
            return (f"reproduces the paper's arithmetic ({spm:.3g} input spikes x 1.7 nJ), but no Loihi figure is "
                    "1.7 nJ per spike: Davies et al. 2018 Table 2 gives 1.7 pJ for a within-tile spike")
        if claim_group in ("total", "total+static"):
            return (f"the paper's 2-3 nJ Andpool runs on every 40 ms frame ({fpm:.3g} frames per movement); its "
                    "≈10 nJ per leg holds only if the Andpool ran once per leg movement")
        return "the paper's literal figure"
    if claim_group == "snn" and e.lines:
        nu = sum(l.energy_j for l in e.lines if l.counter.startswith("neuron_updates"))
        sp = sum(l.energy_j for l in e.lines if l.group == "snn" and not l.counter.startswith("neuron_updates"))
        if nu > sp:
            return (f"neuron updates every step ({c.n_neurons} neurons x {fpm:.3g} frames per movement) outweigh the "
                    f"{spm:.3g} input spikes per movement ({_fmt_j(nu / c.movements)} vs {_fmt_j(sp / c.movements)})")
        return f"{spm:.3g} input spikes per movement; per-spike costs dominate"
    if claim_group == "andpool" and e.profile.andpool_logic is not None:
        return ("14 nm logic switches only where pixels are lit: femtojoules per node, so picojoules per frame; "
                "the paper's 2-3 nJ needs every one of 3600x100x6 transistors to switch at ~1 fJ")
    if claim_group == "total+static":
        return "static power over the movement's duration dominates every dynamic term"
    if claim_group == "total" and c.movements:
        ap = f"Andpool {_fmt_j(e.andpool[0] / c.movements)}"
        if e.profile.andpool_logic is not None and e.profile.andpool_logic.profile != p:
            ap += f" (priced by {e.profile.andpool_logic.profile})"
        return (f"composition: SNN {_fmt_j(e.snn[0] / c.movements)} + {ap}, against the paper's "
                "≈5 nJ of input spikes + 2-3 nJ of Andpool")
    return ""


def judge_claims(run_dir, profiles=SNN_PROFILES + ("cmos14nm",), *, counters: Counters | None = None):
    """The paper's energy claims beside what each profile gives for the same run (a DataFrame).

    Columns: claim, scope, claimed_low_j, claimed_high_j, claim_source, profile, value_j, value_low_j,
    value_high_j, ratio (value / claim midpoint), verdict, reason. A claim *holds* when the profile's
    [low, high] overlaps the claimed range, *does not hold* when it lies entirely outside.
    """
    import pandas as pd

    from neuromap.energy.counters import collect

    c = counters if counters is not None else collect(run_dir)
    if not c.movements:
        raise UserError(f"{c.run_dir}: summary.json has no ground-truth 'movements' count: the claims are per leg movement")
    rows = []
    for p in profiles:
        prof = p if isinstance(p, Profile) else load_profile(p)
        e_dyn = account(c, prof, include_static=False)
        e_st = account(c, prof, include_static=True)
        for claim, scope, group, (lo, hi), src in CLAIMS:
            if group != "andpool" and not prof.has_snn:
                continue
            if group == "andpool" and (e_dyn.andpool[2] == 0 or (prof.andpool_logic is not None
                                                                  and prof.andpool_logic.profile != prof.name)):
                continue  # no Andpool, or the Andpool of another profile (judged on that profile's row)
            if group == "total+static" and prof.static is None:
                continue
            e = e_st if group == "total+static" else e_dyn
            div = e.scope_divisors()[scope]
            key = {"snn": "snn", "andpool": "andpool", "total": "total", "total+static": "total"}[group]
            s = e.summary(scope)
            v, vl, vh = s[f"{key}_j"], s[f"{key}_j_low"], s[f"{key}_j_high"]
            if vh < lo:
                verdict = f"does not hold ({_fmt_j(vh)} at most, below the claim)"
            elif vl > hi:
                verdict = f"does not hold ({vl / hi:.3g}x above the claim at least)"
            else:
                verdict = "holds" if lo <= v <= hi else "holds within the range only"
            note = _profile_note(e, group, scope)
            reason = "; ".join(x for x in (_reason(e, "total" if group.startswith("total") else group, div), note) if x)
            if group == "total+static":
                reason = f"static {_fmt_j(e.static_j[0] / div)} of {_fmt_j(v)}; " + reason
            mid = (lo + hi) / 2 if lo > 0 else hi
            rows.append({"claim": claim, "scope": scope, "claimed_low_j": lo, "claimed_high_j": hi, "claim_source": src,
                         "profile": prof.name, "value_j": v, "value_low_j": vl, "value_high_j": vh,
                         "ratio": v / mid if mid else float("nan"), "verdict": verdict, "reason": reason})
    return pd.DataFrame(rows)


