"""Energy figures (headless matplotlib): per-profile breakdown, energy vs noise, Andpool range.

Each function takes ``path=`` (saves a PNG there and closes the figure) and returns the Figure.
"""
from __future__ import annotations

import numpy as np

from neuromap.energy.account import account, scope_divisors
from neuromap.energy.counters import Counters
from neuromap.energy.profile import SHIPPED, SNN_PROFILES
from neuromap.energy.tables import andpool_range_table, energy_vs_noise_table
from neuromap.energy.units import fmt_j as _fmt_j


def _finish(fig, path):
    """Lay ``fig`` out; with a ``path``, save it there (120 dpi, tight box) and close it. Returns it."""
    fig.tight_layout()
    if path is not None:
        import matplotlib.pyplot as plt

        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
    return fig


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
    return _finish(fig, path)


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
    return _finish(fig, path)


def plot_andpool_range(run_dir=None, path=None, *, counters: Counters | None = None):
    """Figure: the Andpool energy per frame under each assumption of :func:`andpool_range_table`."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from neuromap.energy.counters import collect

    c = counters if counters is not None else collect(run_dir) if run_dir is not None else None
    df = andpool_range_table(counters=c)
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
    ax.set_xlabel("Andpool energy per " + (f"{c.dt * 1e3:g} ms frame" if c is not None else "frame") + " (J)")
    ax.legend(fontsize=8, loc="lower right")
    return _finish(fig, path)




_STAGE_COLORS = {"ingestion": "tab:blue", "andpool": "tab:orange", "snn": "tab:green", "io": "tab:purple",
                 "static": "0.6"}


def plot_stages(stages, path=None, *, power: str = "always_on"):
    """Figure: energy per leg movement by stage for every profile, both activity scenarios side by side
    (log scale; whiskers: each stage's low-high band). ``stages``: :func:`neuromap.energy.tables.stages_table`."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from neuromap.energy.profile import GROUPS

    scen = list(dict.fromkeys(stages["scenario"]))
    fig, axes = plt.subplots(1, len(scen), figsize=(6.5 * len(scen), 0.55 * stages["profile"].nunique() + 2.5),
                             sharey=True, sharex=True, squeeze=False)
    keys = list(GROUPS) + ["static"]
    for ax, sc in zip(axes[0], scen):
        sub = stages[stages.scenario == sc].reset_index(drop=True)
        h = 0.8 / len(keys)
        for i, r in sub.iterrows():
            for j, g in enumerate(keys):
                col = f"static_{power}" if g == "static" else g
                t, lo, hi = r[f"{col}_j"], r[f"{col}_j_low"], r[f"{col}_j_high"]
                if not (t > 0):
                    continue
                y = i - 0.4 + (j + 0.5) * h
                ax.barh(y, t, height=h, color=_STAGE_COLORS[g], label=g if i == 0 or g not in
                        ax.get_legend_handles_labels()[1] else None,
                        hatch="//" if g == "static" and r.get("static_inside_unit_energies") else None)
                ax.plot([lo, hi], [y, y], color="k", lw=0.8)
        ax.set_yticks(range(len(sub)), list(sub.profile))
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_title(f"scenario: {sc}", fontsize=9)
        ax.set_xlabel(f"energy per leg movement (J; static: {power.replace('_', '-')})")
        ax.grid(True, axis="x", which="both", alpha=0.3)
    h, lab = axes[0][0].get_legend_handles_labels()
    uniq = dict(zip(lab, h))
    axes[0][-1].legend(uniq.values(), uniq.keys(), fontsize=7, loc="lower right")
    return _finish(fig, path)


def plot_baselines(stages, baselines, path=None, *, scenario: str = "this-run"):
    """Figure: energy per leg movement of every neuromorphic profile (all stages; hollow: plus chip static
    power always on; x: power-gated) beside the MCU, single-board computer and GPU baselines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    sub = stages[stages.scenario == scenario]
    names, t, lo, hi, st, gated = [], [], [], [], [], []
    for _, r in sub.iterrows():
        if np.isnan(r["ingestion_j"]) or np.isnan(r["snn_j"]):
            continue                      # a profile that does not price every stage
        names.append(r["profile"])
        t.append(r["stages_total_j"])
        lo.append(r["stages_total_j_low"])
        hi.append(r["stages_total_j_high"])
        inside = bool(r.get("static_inside_unit_energies"))
        st.append(np.nan if inside else r["stages_total_j"] + r["static_always_on_j"])
        gated.append(np.nan if inside else r["stages_total_gated_j"] + r["static_gated_j"])
    nb = len(names)
    for _, r in baselines.iterrows():
        names.append(f"baseline: {r['baseline']}")
        t.append(r["energy_per_movement_j"])
        lo.append(r["energy_per_movement_low_j"])
        hi.append(r["energy_per_movement_high_j"])
        st.append(np.nan)
        gated.append(np.nan)
    t, lo, hi = (np.asarray(x, float) for x in (t, lo, hi))
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(names) + 1.8))
    colors = ["tab:green"] * nb + ["tab:red"] * (len(names) - nb)
    ax.barh(y, t, color=colors)
    ax.errorbar(t, y, xerr=[t - lo, hi - t], fmt="none", ecolor="k", capsize=3)
    ax.plot(st, y, "o", mfc="none", mec="k", label="+ chip static power, always on")
    ax.plot(gated, y, "x", color="k", label="power-gated between frames (Andpool logic and chip)")
    for i, v in enumerate(t):
        ax.text(hi[i] * 1.3, i, _fmt_j(v), va="center", fontsize=7)
    ax.axvline(1e-6, color="tab:red", ls="--", lw=0.8, label="paper: sub-µJ per leg movement")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel(f"energy per leg movement (J), scenario {scenario}; bars: every stage, whiskers: low-high")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(True, axis="x", which="both", alpha=0.3)
    return _finish(fig, path)


def plot_sensitivity(grid, path=None):
    """Figure: energy per leg movement vs input spikes per movement, one line per lit-pixel scale and
    profile (typical prices). ``grid``: :func:`neuromap.energy.scenarios.sensitivity_grid` rows."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    profs = list(dict.fromkeys(grid["profile"]))
    fig, axes = plt.subplots(1, len(profs), figsize=(6 * len(profs), 4), squeeze=False)
    for ax, p in zip(axes[0], profs):
        g = grid[grid.profile == p]
        for sc, s in g.groupby("i0_scale"):
            s = s.sort_values("spikes_per_movement")
            ax.plot(s.spikes_per_movement, s.total_j_per_movement, marker="o",
                    label=f"{s.lit_pixels_per_frame.iloc[0]:.0f} lit I0 px/frame (total)")
            ax.plot(s.spikes_per_movement, s.snn_j_per_movement, ls=":", color=ax.lines[-1].get_color())
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{p}: total (solid) and SNN stage (dotted)", fontsize=9)
        ax.set_xlabel("input spikes per leg movement")
        ax.set_ylabel("energy per leg movement (J)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return _finish(fig, path)
