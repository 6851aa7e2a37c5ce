r"""Energy accounting: hardware profiles (``energy/*.toml``) applied to a run's activity counters.

Model
-----
A profile is a list of *components*; each prices one counter of :mod:`neuromap.energy.counters` (or a
quantity derived from them with the profile's mapping / logic parameters) at a fixed energy per
count. For a run with per-frame counts :math:`c_i[k]` and energies :math:`e_i`:

.. math::

    E = \sum_i e_i \sum_k c_i[k] \;+\; [\text{static on}]\; P_{static}\, T\,\Delta t

with every value given as typical / low / high, and
:math:`E_{low} = \sum_i e_{i,low}\, c_{i,low}`, :math:`E_{high} = \sum_i e_{i,high}\, c_{i,high}`
(all terms are non-negative and monotone, so these bound E). Groups: ``snn`` (routing the input
spikes to the SNN's core, synaptic operations, neuron updates, output spikes, synaptic updates in
training), ``andpool``, and ``static`` (its own line, off unless asked for, labelled when on).

Derived counts (the profile's ``[mapping]``: ``snn_cores`` cores hold the n neurons; an input
spike crosses ``hops_ew`` east-west and ``hops_ns`` north-south tile hops to reach them):

.. math::

    \text{input\_messages} = \text{snn\_cores}\cdot L_{10}, \quad
    \text{input\_hops\_ew} = \text{hops\_ew}\cdot\text{input\_messages}, \quad
    \text{input\_hops\_ns} = \text{hops\_ns}\cdot\text{input\_messages}

Andpool as logic (``[andpool_logic]``, profile ``cmos14nm``; b*b inputs per block, g = gates per
AND (b*b - 1 for a tree of two-input gates), t = transistors per gate, C = switched capacitance per
transistor, V = supply, a = ``partial_block_activity``): per frame,

.. math::

    \text{toggles}_{in} = 2 L_0, \qquad
    \text{toggles}_{gate} = 2\,\big(g\,L_{10} + a\,(L_0 - b^2 L_{10})\big)

(every gate of a fully lit block outputs 1, and in partly lit blocks at most one gate per lit pixel
does; x2: the frame is loaded and cleared), priced at
:math:`e_{in} = \tfrac12 (2C) V^2` (an input drives two transistor gates) and
:math:`e_{gate} = \tfrac12 (tC) V^2` (all t nodes of a gate switch when its output does).
Low/high take (a, C, V) at their low/high ends. The paper's own reading is kept beside it in
:func:`andpool_range_table`.

Profiles name the Andpool they use: ``andpool = "cmos14nm"`` merges that profile's logic model,
``"none"`` uses only the profile's own components (the ``paper`` profile prices one Andpool
application per frame at its literal 2-3 nJ).

Scopes: per run, per frame (run / frames), per leg movement (run / ground-truth movements) and per
gait cycle (run / (movements / n), each leg moving once per cycle).

Public API
----------
``load_profile(name_or_path) -> Profile`` (validated; ``Profile.with_mapping(hops_ew=, hops_ns=)``),
``account(counters, profile, include_static=None) -> Energy`` (``.snn``, ``.andpool``, ``.static_j``,
``.total``: (typical, low, high) J; ``.summary(scope)``, ``.components_table()``, ``.frames_table()``,
``.to_dict()``), ``write_energy(run_dir, profile, out_dir, ...)`` (what ``neuromap energy`` does),
``judge_claims(run_dir)``, ``profile_totals_table``, ``breakdown_table``, ``andpool_range_table``,
``energy_vs_noise_table``, ``energy_report_tables(*run_dirs)`` (DataFrames for the report), and the
figures ``plot_breakdown``, ``plot_energy_vs_noise``, ``plot_andpool_range`` (each takes ``path=``).
Counters: :func:`neuromap.energy.counters.collect`. SANA-FE: :func:`neuromap.energy.sanafe.sanafe_check`.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.energy.counters import FRAME_COUNTERS, RUN_COUNTERS, Counters
from neuromap.errors import UserError

#: Shipped profiles, in report order.
SHIPPED = ("paper", "loihi1", "loihi1-sanafe", "truenorth", "spinnaker2", "cmos14nm")
#: Profiles with an SNN (cmos14nm prices the Andpool only).
SNN_PROFILES = ("paper", "loihi1", "loihi1-sanafe", "truenorth", "spinnaker2")

DERIVED_COUNTERS = ("input_messages", "input_hops_ew", "input_hops_ns", "andpool_gate_toggles")
KNOWN_COUNTERS = FRAME_COUNTERS + RUN_COUNTERS + DERIVED_COUNTERS
GROUPS = ("snn", "andpool")

_TOP_KEYS = {"name", "title", "description", "andpool", "mapping", "components", "static", "andpool_logic"}
_COMPONENT_KEYS = {"group", "counter", "typical", "low", "high", "source", "note", "unit"}
_VALUE_KEYS = {"typical", "low", "high", "source", "unit"}
_MAPPING_KEYS = {"snn_cores", "hops_ew", "hops_ns", "source"}
_STATIC_KEYS = {"include", "typical", "low", "high", "source", "unit"}
_LOGIC_KEYS = {"gates_per_and", "transistors_per_gate", "source", "c_transistor", "vdd", "partial_block_activity"}


# ---- profile objects -------------------------------------------------------------------------
@dataclass(frozen=True)
class Value:
    """A number with its range and source."""

    typical: float
    low: float
    high: float
    source: str
    unit: str = "J"

    def pick(self, which: str) -> float:
        return {"typical": self.typical, "low": self.low, "high": self.high}[which]


@dataclass(frozen=True)
class Component:
    name: str
    group: str          # "snn" | "andpool"
    counter: str        # a name in KNOWN_COUNTERS
    energy: Value       # joules per count
    note: str = ""


@dataclass(frozen=True)
class Mapping:
    snn_cores: int = 1
    hops_ew: int = 0
    hops_ns: int = 0
    source: str = ""


@dataclass(frozen=True)
class AndpoolLogic:
    """The Andpool as CMOS logic (see the module docstring for the equations)."""

    gates_per_and: int | None       # None: block_inputs - 1 (a tree of two-input gates)
    transistors_per_gate: float
    c_transistor: Value             # F per transistor
    vdd: Value                      # V
    partial_block_activity: Value   # 0..1
    source: str = ""
    profile: str = ""               # where it came from

    def node_energy(self, which: str = "typical") -> float:
        """½ C V² of one transistor node, J."""
        return 0.5 * self.c_transistor.pick(which) * self.vdd.pick(which) ** 2

    def input_toggle_energy(self, which: str = "typical") -> float:
        return 2.0 * self.node_energy(which)

    def gate_toggle_energy(self, which: str = "typical") -> float:
        return self.transistors_per_gate * self.node_energy(which)

    def gates(self, block_inputs: int) -> int:
        return self.gates_per_and if self.gates_per_and is not None else block_inputs - 1

    def gate_toggles(self, i0: np.ndarray, i10: np.ndarray, block_inputs: int, which: str = "typical") -> np.ndarray:
        a = self.partial_block_activity.pick(which)
        return 2.0 * (self.gates(block_inputs) * i10 + a * (i0 - block_inputs * i10))


@dataclass(frozen=True)
class Static:
    power: Value        # W
    include: bool = False


@dataclass(frozen=True)
class Profile:
    name: str
    title: str
    description: str
    path: str
    mapping: Mapping
    components: tuple
    andpool_logic: AndpoolLogic | None = None
    static: Static | None = None
    andpool: str = "none"

    @property
    def has_snn(self) -> bool:
        return any(c.group == "snn" for c in self.components)

    def with_mapping(self, **kw) -> "Profile":
        import dataclasses

        kw = {k: v for k, v in kw.items() if v is not None}
        for k, v in kw.items():
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "snn_cores" else 0):
                raise UserError(f"--{k.replace('_', '-')} must be an integer >= {1 if k == 'snn_cores' else 0}, got {v!r}")
        return dataclasses.replace(self, mapping=dataclasses.replace(self.mapping, **kw))


# ---- loading and validation ------------------------------------------------------------------
class _Checker:
    def __init__(self, path: str):
        self.path = path

    def fail(self, key: str, msg: str):
        raise UserError(f"{self.path}: {key}: {msg}" if key else f"{self.path}: {msg}")

    def keys(self, d: dict, allowed: set, where: str):
        unknown = sorted(set(d) - allowed)
        if unknown:
            self.fail(f"{where}.{unknown[0]}" if where else unknown[0], "unknown key")

    def table(self, d: dict, key: str, where: str, required: bool = True) -> dict | None:
        full = f"{where}.{key}" if where else key
        if key not in d:
            if required:
                self.fail(full, "missing")
            return None
        v = d[key]
        if not isinstance(v, dict):
            self.fail(full, f"must be a table, got {type(v).__name__}")
        return v

    def string(self, d: dict, key: str, where: str, required: bool = True, default: str = "") -> str:
        full = f"{where}.{key}" if where else key
        if key not in d:
            if required:
                self.fail(full, "missing")
            return default
        v = d[key]
        if not isinstance(v, str):
            self.fail(full, f"must be a string, got {type(v).__name__}")
        if required and not v.strip():
            self.fail(full, "must not be empty")
        return v

    def number(self, d: dict, key: str, where: str, required: bool = True, default=None, integer: bool = False,
               minimum: float = 0.0) -> float | None:
        full = f"{where}.{key}" if where else key
        if key not in d:
            if required:
                self.fail(full, "missing")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(full, f"must be a number, got {type(v).__name__} {v!r}")
        if not math.isfinite(v):
            self.fail(full, f"must be finite, got {v!r}")
        if integer and float(v) != int(v):
            self.fail(full, f"must be an integer, got {v!r}")
        if v < minimum:
            self.fail(full, f"must be >= {minimum:g}, got {v!r}" if minimum else f"must not be negative, got {v!r}")
        return int(v) if integer else float(v)

    def value(self, d: dict, where: str, unit: str, keys: set = _VALUE_KEYS, upper: float | None = None) -> Value:
        self.keys(d, keys, where)
        typ = self.number(d, "typical", where)
        low = self.number(d, "low", where, required=False, default=typ)
        high = self.number(d, "high", where, required=False, default=typ)
        if not low <= typ <= high:
            self.fail(where, f"needs low <= typical <= high, got {low!r}, {typ!r}, {high!r}")
        if upper is not None and high > upper:
            self.fail(f"{where}.high", f"must be <= {upper:g}, got {high!r}")
        src = self.string(d, "source", where)
        u = self.string(d, "unit", where, required=False, default=unit)
        if u != unit:
            self.fail(f"{where}.unit", f"must be {unit!r}, got {u!r}")
        return Value(typ, low, high, src, unit)


def _resolve_path(name_or_path: str | os.PathLike) -> Path:
    from neuromap.data import data_file

    s = str(name_or_path)
    p = Path(s)
    if p.is_file() or s.endswith(".toml") or os.sep in s or "/" in s:
        if not p.is_file():
            raise UserError(f"{p}: no such energy profile file")
        return p
    return data_file("energy", s)


def load_profile(name_or_path: str | os.PathLike, *, _merge: bool = True) -> Profile:
    """Load and validate a profile: a shipped name (``loihi1``...) or a path to a TOML file.

    Any missing or negative value, unknown key or wrong type raises :class:`UserError` naming the
    file and the key.
    """
    from neuromap.toml_io import load_toml

    path = _resolve_path(name_or_path)
    d = load_toml(path)
    ck = _Checker(str(path))
    ck.keys(d, _TOP_KEYS, "")
    name = ck.string(d, "name", "")
    title = ck.string(d, "title", "", required=False, default=name)
    desc = ck.string(d, "description", "", required=False)
    andpool = ck.string(d, "andpool", "", required=False, default="none")

    m = ck.table(d, "mapping", "", required=False) or {}
    ck.keys(m, _MAPPING_KEYS, "mapping")
    mapping = Mapping(snn_cores=ck.number(m, "snn_cores", "mapping", required=False, default=1, integer=True, minimum=1),
                      hops_ew=ck.number(m, "hops_ew", "mapping", required=False, default=0, integer=True),
                      hops_ns=ck.number(m, "hops_ns", "mapping", required=False, default=0, integer=True),
                      source=ck.string(m, "source", "mapping", required=False))

    comps = []
    ct = ck.table(d, "components", "", required=False) or {}
    for cname, c in ct.items():
        where = f"components.{cname}"
        if not isinstance(c, dict):
            ck.fail(where, f"must be a table, got {type(c).__name__}")
        ck.keys(c, _COMPONENT_KEYS, where)
        group = ck.string(c, "group", where)
        if group not in GROUPS:
            ck.fail(f"{where}.group", f"must be one of {', '.join(GROUPS)}, got {group!r}")
        counter = ck.string(c, "counter", where)
        if counter not in KNOWN_COUNTERS:
            ck.fail(f"{where}.counter", f"unknown counter {counter!r} (known: {', '.join(KNOWN_COUNTERS)})")
        val = ck.value({k: v for k, v in c.items() if k in _VALUE_KEYS}, where, "J")
        comps.append(Component(cname, group, counter, val, ck.string(c, "note", where, required=False)))

    logic = None
    lt = ck.table(d, "andpool_logic", "", required=False)
    if lt is not None:
        ck.keys(lt, _LOGIC_KEYS, "andpool_logic")
        gpa = ck.number(lt, "gates_per_and", "andpool_logic", required=False, default=None, integer=True, minimum=1)
        tpg = ck.number(lt, "transistors_per_gate", "andpool_logic", minimum=1)
        vals = {}
        for k, unit, upper in (("c_transistor", "F", None), ("vdd", "V", None), ("partial_block_activity", "1", 1.0)):
            vals[k] = ck.value(ck.table(lt, k, "andpool_logic"), f"andpool_logic.{k}", unit, upper=upper)
        logic = AndpoolLogic(gpa, tpg, vals["c_transistor"], vals["vdd"], vals["partial_block_activity"],
                             ck.string(lt, "source", "andpool_logic", required=False), profile=name)

    static = None
    stt = ck.table(d, "static", "", required=False)
    if stt is not None:
        ck.keys(stt, _STATIC_KEYS, "static")
        inc = stt.get("include", False)
        if not isinstance(inc, bool):
            ck.fail("static.include", f"must be true or false, got {inc!r}")
        static = Static(ck.value({k: v for k, v in stt.items() if k != "include"}, "static", "W"), inc)

    if andpool not in ("none",) and _merge:
        if logic is not None:
            ck.fail("andpool", "a profile with its own [andpool_logic] must not name another Andpool profile")
        ref = andpool
        if not Path(ref).is_absolute() and (ref.endswith(".toml") or "/" in ref):
            ref = str(Path(path).parent / ref)
        other = load_profile(ref, _merge=False)
        if other.andpool_logic is None and not any(c.group == "andpool" for c in other.components):
            ck.fail("andpool", f"profile {andpool!r} has no Andpool model")
        logic = other.andpool_logic
        comps += [c for c in other.components if c.group == "andpool"]
    if not comps and logic is None:
        ck.fail("components", "missing (a profile needs at least one component or an [andpool_logic] table)")
    return Profile(name, title, desc, str(path), mapping, tuple(comps), logic, static, andpool)


def shipped_profiles() -> list[Profile]:
    return [load_profile(n) for n in SHIPPED]


# ---- accounting ----------------------------------------------------------------------------
@dataclass
class Line:
    """One priced component of one phase: count x energy per count, typical / low / high."""

    name: str
    group: str
    counter: str
    count: float
    count_low: float
    count_high: float
    unit_j: float
    unit_low_j: float
    unit_high_j: float
    source: str
    per_frame: np.ndarray | None = None   # (T,) J, typical; None for run-level counters

    @property
    def energy_j(self) -> float:
        return self.count * self.unit_j

    @property
    def energy_low_j(self) -> float:
        return self.count_low * self.unit_low_j

    @property
    def energy_high_j(self) -> float:
        return self.count_high * self.unit_high_j

    def to_dict(self) -> dict:
        return {"group": self.group, "counter": self.counter, "count": self.count, "count_low": self.count_low,
                "count_high": self.count_high, "unit_j": self.unit_j, "unit_low_j": self.unit_low_j,
                "unit_high_j": self.unit_high_j, "energy_j": self.energy_j, "energy_j_low": self.energy_low_j,
                "energy_j_high": self.energy_high_j, "source": self.source}


def derived_counts(c: Counters, profile: Profile) -> dict:
    """Per-frame (typical, low, high) arrays of every counter a profile may price."""
    out = {}
    for k, arr in c.per_frame.items():
        a = arr.astype(np.float64)
        out[k] = (a, a, a)
    m = profile.mapping
    msgs = m.snn_cores * c.per_frame["input_spikes"].astype(np.float64)
    out["input_messages"] = (msgs, msgs, msgs)
    out["input_hops_ew"] = (m.hops_ew * msgs,) * 3
    out["input_hops_ns"] = (m.hops_ns * msgs,) * 3
    if profile.andpool_logic is not None:
        lg = profile.andpool_logic
        i0 = c.per_frame["i0_lit"].astype(np.float64)
        i10 = c.per_frame["input_spikes"].astype(np.float64)
        out["andpool_gate_toggles"] = tuple(lg.gate_toggles(i0, i10, c.block_inputs, w) for w in ("typical", "low", "high"))
    return out


def _logic_components(lg: AndpoolLogic) -> list[Component]:
    def val(f, what):
        return Value(f("typical"), f("low"), f("high"),
                     f"{what} = 1/2 x C x V^2 with C = {lg.c_transistor.typical:.3g} F per transistor "
                     f"({lg.c_transistor.low:.3g}-{lg.c_transistor.high:.3g}), V = {lg.vdd.typical:g} V "
                     f"({lg.vdd.low:g}-{lg.vdd.high:g}) [profile {lg.profile}: {lg.c_transistor.source}; {lg.vdd.source}]")

    return [Component("andpool_input_toggle", "andpool", "andpool_input_toggles",
                      val(lg.input_toggle_energy, "2 transistor gates per AND input")),
            Component("andpool_gate_toggle", "andpool", "andpool_gate_toggles",
                      val(lg.gate_toggle_energy, f"{lg.transistors_per_gate:g} transistor nodes per two-input gate"))]


def scope_divisors(c: Counters) -> dict:
    """Divide a run's energy by these to get it per run, frame, leg movement, gait cycle (None: unknown)."""
    return {"run": 1.0, "frame": float(c.n_frames) if c.n_frames else None,
            "movement": float(c.movements) if c.movements else None,
            "gait_cycle": float(c.gait_cycles) if c.gait_cycles else None}


@dataclass
class Energy:
    """The priced activity of one phase of one run under one profile."""

    profile: Profile
    counters: Counters
    lines: list
    include_static: bool
    static: Line | None = None
    notes: list = field(default_factory=list)

    # -- sums --
    def group(self, g: str) -> tuple[float, float, float]:
        ls = [l for l in self.lines if l.group == g]
        return (sum(l.energy_j for l in ls), sum(l.energy_low_j for l in ls), sum(l.energy_high_j for l in ls))

    @property
    def snn(self):
        return self.group("snn")

    @property
    def andpool(self):
        return self.group("andpool")

    @property
    def static_j(self):
        if not (self.include_static and self.static is not None):
            return (0.0, 0.0, 0.0)
        s = self.static
        return (s.energy_j, s.energy_low_j, s.energy_high_j)

    @property
    def total(self):
        return tuple(a + b + s for a, b, s in zip(self.snn, self.andpool, self.static_j))

    def scope_divisors(self) -> dict:
        return scope_divisors(self.counters)

    def summary(self, scope: str = "run") -> dict:
        """``{total_j, total_j_low, total_j_high, snn_j..., andpool_j..., [static_j...]}`` for a scope."""
        div = self.scope_divisors()[scope]
        if div is None:
            return None
        d = {}
        items = [("total", self.total), ("snn", self.snn), ("andpool", self.andpool)]
        if self.include_static:
            items.append(("static", self.static_j))
        for k, (t, lo, hi) in items:
            d[f"{k}_j"], d[f"{k}_j_low"], d[f"{k}_j_high"] = t / div, lo / div, hi / div
        return d

    def components_table(self):
        import pandas as pd

        rows = []
        lines = list(self.lines) + ([self.static] if self.include_static and self.static is not None else [])
        for l in lines:
            r = {"profile": self.profile.name, "phase": self.counters.phase, "component": l.name, **l.to_dict()}
            for scope, div in self.scope_divisors().items():
                if scope != "run":
                    r[f"per_{scope}_j"] = l.energy_j / div if div else None
            rows.append(r)
        return pd.DataFrame(rows)

    def frames_table(self):
        """Per-frame energy (typical) by group and the counters behind it."""
        import pandas as pd

        c = self.counters
        d = {"frame": np.arange(c.n_frames), "time_s": np.round(np.arange(c.n_frames) * c.dt, 6)}
        for k in ("events", "i0_lit", "input_spikes", "output_spikes", "neuron_updates_active"):
            d[k] = c.per_frame[k]
        for g in GROUPS:
            arrs = [l.per_frame for l in self.lines if l.group == g and l.per_frame is not None]
            d[f"{g}_j"] = np.sum(arrs, axis=0) if arrs else np.zeros(c.n_frames)
        if self.include_static and self.static is not None:
            d["static_j"] = self.static.per_frame
        d["total_j"] = sum(d[f"{g}_j"] for g in GROUPS) + (d["static_j"] if "static_j" in d else 0)
        return pd.DataFrame(d)

    def to_dict(self) -> dict:
        c = self.counters
        d = {"profile": self.profile.name, "profile_title": self.profile.title, "profile_file": self.profile.path,
             "run_dir": str(c.run_dir), "phase": c.phase, "includes_static": bool(self.include_static)}
        d.update(self.summary("run"))
        d["components"] = {l.name: l.to_dict() for l in self.lines}
        if self.include_static and self.static is not None:
            d["components"]["static"] = self.static.to_dict()
        for scope in ("frame", "movement", "gait_cycle"):
            d[f"per_{scope}"] = self.summary(scope)
        d["mapping"] = {"snn_cores": self.profile.mapping.snn_cores, "hops_ew": self.profile.mapping.hops_ew,
                        "hops_ns": self.profile.mapping.hops_ns, "source": self.profile.mapping.source}
        d["counters"] = c.to_dict()
        d["notes"] = list(self.notes)
        return d


def account(counters: Counters, profile: Profile | str, *, include_static: bool | None = None) -> Energy:
    """Price ``counters`` with ``profile`` (see the module docstring for the equations)."""
    if not isinstance(profile, Profile):
        profile = load_profile(profile)
    c = counters
    counts = derived_counts(c, profile)
    comps = list(profile.components)
    if profile.andpool_logic is not None:
        comps += _logic_components(profile.andpool_logic)
    lines = []
    for comp in comps:
        if comp.counter in counts:
            typ, lo, hi = counts[comp.counter]
            n, nl, nh = float(typ.sum()), float(lo.sum()), float(hi.sum())
            pf = typ * comp.energy.typical
        elif comp.counter in c.run_level:
            n = nl = nh = float(c.run_level[comp.counter])
            pf = None
        else:
            raise UserError(f"{profile.path}: components.{comp.name}.counter: {comp.counter!r} needs the Andpool logic "
                            "model ([andpool_logic] or andpool = \"cmos14nm\")")
        lines.append(Line(comp.name, comp.group, comp.counter, n, nl, nh, comp.energy.typical, comp.energy.low,
                          comp.energy.high, comp.energy.source, pf))
    inc = (profile.static.include if profile.static is not None else False) if include_static is None else bool(include_static)
    static = None
    notes = []
    if profile.static is not None:
        p = profile.static.power
        secs = c.duration_s
        static = Line("static", "static", "seconds", secs, secs, secs, p.typical, p.low, p.high,
                      f"static power (W) x run time: {p.source}", np.full(c.n_frames, p.typical * c.dt))
    elif inc:
        notes.append(f"profile {profile.name} gives no static power: static_j = 0")
    if not inc:
        notes.append("dynamic energy only: static (leakage, clock, idle) power is not counted (use --static)")
    elif profile.static is not None:
        notes.append("INCLUDES STATIC POWER (order-of-magnitude chip figure, see its source)")
    if c.phase == "train" and any(l.counter == "synapse_updates" for l in lines):
        notes.append("training: synapse updates are a run-level count (weight_updates x inputs), not in the per-frame table")
    if c.movements is None:
        notes.append("no ground-truth movement count in summary.json: no per-movement or per-gait-cycle figures")
    return Energy(profile, c, lines, inc, static, notes)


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


def _fmt_j(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if x == 0:
        return "0 J"
    a = abs(x)
    for unit, f in (("J", 1), ("mJ", 1e-3), ("µJ", 1e-6), ("nJ", 1e-9), ("pJ", 1e-12), ("fJ", 1e-15)):
        if a >= f or unit == "fJ":
            return f"{x / f:.3g} {unit}"
    return f"{x:.3g} J"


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


# ---- report tables and figures -----------------------------------------------------------------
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
    blocks, bi = 3600, 100
    c = None
    if counters is not None or run_dir is not None:
        c = counters if counters is not None else collect(run_dir)
        blocks, bi = c.n_blocks, c.block_inputs
    g = lg.gates(bi)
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
         "energy_per_frame_high_j": 3600 * 100 * 6 * 1e-15, "source": "DESIGN.md sec. 3: the only reading that reaches 2-3 nJ"},
    ]
    full = {w: 2 * blocks * g * lg.gate_toggle_energy(w) + 2 * blocks * bi * lg.input_toggle_energy(w)
            for w in ("typical", "low", "high")}
    rows.append({"scenario": f"{prof.name}: every gate and input toggles every frame (upper bound)",
                 "label": f"{prof.name}: every gate toggles", "gates": blocks * g,
                 "transistors": int(blocks * g * lg.transistors_per_gate), "c_transistor_f": lg.c_transistor.typical,
                 "vdd_v": lg.vdd.typical, "activity": 1.0, "energy_per_frame_j": full["typical"],
                 "energy_per_frame_low_j": full["low"], "energy_per_frame_high_j": full["high"],
                 "source": f"{lg.c_transistor.source}; {lg.vdd.source}"})
    if c is not None:
        e = account(c, prof)
        T = max(c.n_frames, 1)
        a_typ = e.andpool[0] / T / full["typical"] if full["typical"] else 0.0
        rows.append({"scenario": f"{prof.name} on this run's activity (mean per frame)",
                     "label": f"{prof.name}: this run's activity", "gates": blocks * g,
                     "transistors": int(blocks * g * lg.transistors_per_gate), "c_transistor_f": lg.c_transistor.typical,
                     "vdd_v": lg.vdd.typical, "activity": a_typ, "energy_per_frame_j": e.andpool[0] / T,
                     "energy_per_frame_low_j": e.andpool[1] / T, "energy_per_frame_high_j": e.andpool[2] / T,
                     "source": f"{c.total('i0_lit') / T:.4g} lit I0 and {c.total('input_spikes') / T:.4g} lit I10 pixels per frame; "
                               f"partial_block_activity {lg.partial_block_activity.low:g}-{lg.partial_block_activity.high:g}"})
    return pd.DataFrame(rows)


def energy_report_tables(*run_dirs, profiles=SHIPPED, include_static: bool = False, noise_levels=None) -> dict:
    """Every table the report shows, for the first run dir (and, given several, energy vs noise).

    Returns ``{"totals", "breakdown", "claims", "andpool_range"[, "vs_noise"]}`` of DataFrames.
    """
    from neuromap.energy.counters import collect

    if not run_dirs:
        raise UserError("energy_report_tables needs at least one run directory")
    c = collect(run_dirs[0])
    out = {"totals": profile_totals_table(None, profiles, include_static=include_static, counters=c),
           "breakdown": breakdown_table(None, profiles, include_static=include_static, counters=c),
           "andpool_range": andpool_range_table(None, counters=c)}
    if c.movements:
        out["claims"] = judge_claims(None, [p for p in profiles], counters=c)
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
    """Energy per leg movement for several runs that differ in DVS noise (one row per run x profile)."""
    import pandas as pd

    from neuromap.energy.counters import collect

    run_dirs = list(run_dirs)
    if noise_levels is None:
        noise_levels = [noise_level(r) for r in run_dirs]
    if len(noise_levels) != len(run_dirs):
        raise UserError("energy vs noise: one noise level per run directory")
    rows = []
    for r, nz in zip(run_dirs, noise_levels):
        if nz is None:
            raise UserError(f"{r}: no noise level recorded (summary.json 'noise_hz' or the recording's truth params)")
        c = collect(r)
        for p in profiles:
            e = account(c, p, include_static=include_static)
            s = e.summary("movement") or e.summary("frame")
            rows.append({"run_dir": str(r), "noise_hz": nz, "profile": e.profile.name,
                         "scope": "movement" if c.movements else "frame", "events": c.total("events"),
                         "input_spikes": c.total("input_spikes"), "output_spikes": c.total("output_spikes"),
                         **{k: v for k, v in s.items()}})
    return pd.DataFrame(rows).sort_values(["profile", "noise_hz"], ignore_index=True)


def plot_breakdown(run_dir, path=None, profiles=SHIPPED, *, scope: str = "movement", include_static: bool = False,
                   counters: Counters | None = None):
    """Figure: energy per ``scope`` for each profile, stacked by component (log-scale totals on the left,
    shares on the right). Saves to ``path`` when given; returns the Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from neuromap.energy.counters import collect

    c = counters if counters is not None else collect(run_dir)
    if not scope_divisors(c).get(scope):
        scope = "frame"
    es = [account(c, p, include_static=include_static) for p in profiles]
    comps = []
    for e in es:
        for l in e.lines + ([e.static] if e.include_static and e.static else []):
            if l.name not in comps:
                comps.append(l.name)
    cmap = plt.get_cmap("tab20")
    colors = {n: cmap(i % 20) for i, n in enumerate(comps)}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 0.6 * len(es) + 2.2), sharey=True)
    names = [e.profile.name for e in es]
    y = np.arange(len(es))
    for i, e in enumerate(es):
        div = e.scope_divisors()[scope]
        t, lo, hi = (v / div for v in e.total)
        ax1.barh(i, t, color="0.55")
        ax1.errorbar(t, i, xerr=[[t - lo], [hi - t]], fmt="none", ecolor="k", capsize=3)
        ax1.text(max(t, hi) * 1.2, i, _fmt_j(t), va="center", fontsize=8)
        left = 0.0
        lines = e.lines + ([e.static] if e.include_static and e.static else [])
        tot = sum(l.energy_j for l in lines) or 1.0
        for l in lines:
            share = l.energy_j / tot
            if share > 0:
                ax2.barh(i, share, left=left, color=colors[l.name], label=l.name)
                left += share
    ax1.set_xscale("log")
    ax1.set_xlim(right=ax1.get_xlim()[1] * 8)
    ax1.set_yticks(y, names)
    ax1.invert_yaxis()
    ax1.set_xlabel(f"energy per {scope.replace('_', ' ')} (J, typical; bars: low-high)")
    ax2.set_xlabel("share by component")
    ax2.set_xlim(0, 1)
    h, lab = ax2.get_legend_handles_labels()
    uniq = dict(zip(lab, h))
    ax2.legend(uniq.values(), uniq.keys(), fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.suptitle(f"Energy by profile ({c.phase} phase, {'with' if include_static else 'without'} static power)")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
    return fig


def plot_energy_vs_noise(run_dirs, path=None, noise_levels=None, profiles=SNN_PROFILES, *, include_static: bool = False):
    """Figure: energy per leg movement (total, typical with low-high band) vs noise level, one line per
    profile. Saves to ``path`` when given; returns the Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    df = energy_vs_noise_table(run_dirs, noise_levels, profiles, include_static=include_static)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for p, g in df.groupby("profile", sort=False):
        ax.plot(g["noise_hz"], g["total_j"], marker="o", label=p)
        ax.fill_between(g["noise_hz"], g["total_j_low"], g["total_j_high"], alpha=0.15)
    ax.set_yscale("log")
    ax.set_xlabel("DVS noise (events per pixel per second)")
    ax.set_ylabel(f"energy per {df['scope'].iloc[0]} (J)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
    return fig


def plot_andpool_range(run_dir=None, path=None, *, counters: Counters | None = None):
    """Figure: the Andpool energy per frame under each assumption of :func:`andpool_range_table`."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    df = andpool_range_table(run_dir, counters=counters)
    fig, ax = plt.subplots(figsize=(9, 0.7 * len(df) + 1.5))
    y = np.arange(len(df))
    t = df["energy_per_frame_j"].to_numpy(float)
    lo = df["energy_per_frame_low_j"].to_numpy(float)
    hi = df["energy_per_frame_high_j"].to_numpy(float)
    ax.barh(y, t, color="tab:orange")
    ax.errorbar(t, y, xerr=[t - lo, hi - t], fmt="none", ecolor="k", capsize=3)
    for i, v in enumerate(t):
        ax.text(max(v, hi[i]) * 1.2, i, _fmt_j(v), va="center", fontsize=8)
    ax.axvspan(2e-9, 3e-9, color="tab:red", alpha=0.15, label="paper's claim: 2-3 nJ")
    ax.set_xscale("log")
    ax.set_xlim(right=ax.get_xlim()[1] * 8)
    ax.set_yticks(y, list(df["label"]), fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("Andpool energy per 40 ms frame (J)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
    return fig


# ---- writing a run's energy files ------------------------------------------------------------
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


def write_energy(run_dir, profile, out_dir, *, include_static: bool | None = None, hops_ew=None, hops_ns=None,
                 sanafe_check: bool = False) -> dict:
    """Account ``run_dir`` (and, for a test run, the training phase of its model) and write
    ``energy.json``, ``energy.csv`` (components x scopes), ``energy_frames.csv`` and ``energy.md``
    atomically into ``out_dir``. Returns the energy.json dict."""
    import pandas as pd

    from neuromap.energy.counters import collect, training_dir_of
    from neuromap.rundir import OutputDir

    prof = load_profile(profile) if not isinstance(profile, Profile) else profile
    prof = prof.with_mapping(hops_ew=hops_ew, hops_ns=hops_ns)
    c = collect(run_dir)
    energies = {c.phase: account(c, prof, include_static=include_static)}
    tdir = training_dir_of(c)
    train_note = None
    if tdir is not None:
        try:
            energies["train"] = account(collect(tdir), prof, include_static=include_static)
        except UserError as exc:   # the test run's own energy does not depend on it
            train_note = f"training phase ({tdir}) not accounted: {exc}"
            energies[c.phase].notes.append(train_note)
    check = None
    if sanafe_check:
        from neuromap.energy.sanafe import sanafe_check as _check

        ref = prof if prof.name == "loihi1-sanafe" else load_profile("loihi1-sanafe").with_mapping(
            hops_ew=prof.mapping.hops_ew, hops_ns=prof.mapping.hops_ns)
        check = _check(run_dir, ref)
    main = energies[c.phase]
    doc = main.to_dict()
    doc["phases"] = {ph: (e.to_dict() if ph != c.phase else "this document") for ph, e in energies.items()}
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
        out.write_text("energy.md", energy_markdown(energies, check))
        if check is not None:
            out.write_json("sanafe_check.json", check.to_dict())
    return doc
