"""The pass/fail rule of a cross-validation: do the backends that are meant to agree agree?

A cross-validation whose numbers can only read as agreement is no check (a silent reference against
a backend that fired 12 spikes once read "100 % within +-1 step" and ``neuromap validate`` exited
0), so :func:`judge` gives every compared pair a target from the arithmetic the registry declares
for its backends (:data:`neuromap.snn.backend.REGISTRY`) and says whether the pair meets it:

* both ``"float"`` (numpy, brian2, lava): **identical** spike steps. These backends claim to
  restate the numpy reference exactly (the conformance suite holds them to it), so one moved spike
  refutes the claim;
* either ``"fixed"`` (lava-fixed, the Loihi 1 fixed-point mapping): **within1**, at least
  :data:`~neuromap.loihi.accuracy.TARGET_WITHIN1` (95 %) of the reference's spikes paired
  one-to-one within +-1 step and at most :data:`~neuromap.loihi.accuracy.TARGET_EXTRA` (5 %) of
  its count unpaired spikes of the other (issue 11's fixed-point target, the one the population
  fidelity benchmark asks of lava-fixed). Counted on both sides (:func:`meets_within1`): spikes in
  one run and none in the other fail it, both silent meet it.

For a network imported from NIR every population is judged, not only the output (hidden ones
against the first backend, :mod:`neuromap.crossval.layers`), and a done Loihi check (lava-fixed
against brian2-loihi, :mod:`neuromap.crossval.loihi_check`) must be identical step by step.
``neuromap validate`` (:mod:`neuromap.workflows.validate`) fails with exit code 3, one ``error:``
line per failed check (:func:`error_lines`), when any check fails.
"""
from __future__ import annotations

from neuromap.loihi.accuracy import TARGET_EXTRA, TARGET_WITHIN1

#: what each target asks, in words (the reports and the error lines quote it)
TARGETS = {
    "identical": "identical spike steps (float backends restate the numpy reference exactly)",
    "within1": f">= {TARGET_WITHIN1:.0%} of the reference's spikes within ±1 step and <= {TARGET_EXTRA:.0%} "
               f"extra (fixed point)",
    "bit-identical": "u, v and spikes identical at every step (the same integer parameters)",
}


def target(a: str, b: str) -> str:
    """The target of the pair of registered backends ``a`` and ``b`` (see the module docstring)."""
    from neuromap.snn.backend import REGISTRY

    return "within1" if "fixed" in (REGISTRY[a].arithmetic, REGISTRY[b].arithmetic) else "identical"


def meets_within1(matched: int, na: int, nb: int) -> bool:
    """Whether ``matched`` one-to-one pairs (+-1 step) of a run of ``na`` spikes (the reference) and
    one of ``nb`` meet the fixed-point target: a's unpaired spikes at most 1 - TARGET_WITHIN1 of
    na, b's at most TARGET_EXTRA of na. In counts, so that a silent reference is no division by
    zero and no free pass: with na = 0 any spike of b fails it."""
    return matched >= TARGET_WITHIN1 * na and nb - matched <= TARGET_EXTRA * na


def _check(population, a, b, tgt, identical, matched, na, nb) -> dict:
    ok = bool(identical) if tgt == "identical" else meets_within1(matched, na, nb)
    why = "identical spike steps" if identical else (
        f"{a} {na} spikes, {b} {nb}: {matched} paired within ±1 step, {na - matched} of {a}'s and "
        f"{nb - matched} of {b}'s without a partner")
    return {"population": population, "a": a, "b": b, "target": tgt, "meets": ok, "why": why}


def judge(result: dict) -> dict:
    """The verdict on a cross-validation ``result`` (:func:`neuromap.crossval.compare.compare`'s,
    with ``network`` and ``loihi_check`` where present; backends named as in the registry):
    ``{"agree": bool, "checks": [...], "targets": TARGETS}``, one check per pair of the output
    population (``population`` None), per hidden population and backend against the first, and
    for a done Loihi check."""
    checks = []
    for p in result["pairs"]:
        t = p["totals"]
        checks.append(_check(None, p["a"], p["b"], target(p["a"], p["b"]), p["identical_spikes"],
                             p["within"]["pm1"]["matched"], t["a_spikes"], t["b_spikes"]))
    net = result.get("network")
    if net:
        ref = net["reference"]
        for name, lay in net["populations"].items():
            if name == net["output"]:   # judged by the pairs above (every pair, not only against ref)
                continue
            for b, nb in lay["spikes"].items():
                if b != ref:
                    checks.append(_check(name, ref, b, target(ref, b), lay[f"identical_to_{ref}"][b],
                                         lay[f"within_1_step_of_{ref}"][b]["matched"], lay["spikes"][ref], nb))
    lc = result.get("loihi_check") or {}
    if lc.get("done"):
        checks.append({"population": None, "a": "lava-fixed", "b": "brian2-loihi", "target": "bit-identical",
                       "meets": bool(lc["identical"]),
                       "why": "identical" if lc["identical"] else
                       f"steps differ: u {lc['u']['n_differ']}, v {lc['v']['n_differ']}, "
                       f"spikes {lc['spikes']['n_differ']}"})
    return {"agree": all(c["meets"] for c in checks), "checks": checks, "targets": dict(TARGETS)}


def check_of(verdict: dict | None, a: str, b: str, population: str | None = None) -> dict | None:
    """The check of ``a`` against ``b`` (``population`` None: the output pair) in ``verdict``."""
    for c in (verdict or {}).get("checks", []):
        if (c["a"], c["b"], c["population"]) == (a, b, population):
            return c
    return None


def error_lines(verdict: dict) -> list[str]:
    """One line per failed check, for ``neuromap validate``'s ``error:`` lines."""
    return [f"validate: backends {c['a']} and {c['b']} disagree"
            + (f" in population {c['population']!r}" if c["population"] else "")
            + f": {c['why']}; their target: {TARGETS[c['target']]}"
            for c in verdict["checks"] if not c["meets"]]
