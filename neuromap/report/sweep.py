"""The report page of a sweep (``neuromap sweep``): its results table, per-cell and per-parameter
plots, and the failed cells with their errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from neuromap.report.figures import LEG_COLORS, plt
from neuromap.report.page import Report


def write_page(out: Path, spec: Spec, df, *, elapsed_s: float, n_workers: int, skipped: int) -> Path:
    """The sweep's report page: the table, and hit rate / false spikes / energy per cell and per
    varied parameter."""
    import pandas as pd

    rep = Report(f"neuromap sweep: {spec.name}", out)
    n_ok = int((df["status"] == "ok").sum())
    rep.text(f"""{len(df)} cells from `{Path(spec.source).name}` ({n_ok} finished, {len(df) - n_ok} failed or
missing); this pass computed {len(df) - skipped} and found {skipped} finished before, in {elapsed_s:.1f} s on
{n_workers} Dask worker(s). Each cell: synthetic training recording (seed, noise, pose), training with
`--roi auto` and the cell's model parameters, imitation of the re-cut test gait on the cell's backend, energy
under the cell's profile. Run directories: `cells/<cell>/`.""")
    rep.heading("Results")
    cols = [c for c in ("cell", "seed", "noise_hz", "pose", "gait", "backend", "profile", *[f"model.{k}" for k in
            spec.model_keys], "status", "converged_at_loop", "hit_pct", "false_pct", "latency_median_s",
            "energy_per_movement_j", "wall_s", "error") if c in df.columns]
    shown = df[cols].rename(columns={"noise_hz": "noise (Hz/px)", "hit_pct": "hit %", "false_pct": "false spikes %",
                                     "latency_median_s": "latency median (s)", "converged_at_loop": "converged at loop",
                                     "energy_per_movement_j": "energy per movement (J)", "wall_s": "wall (s)"})
    rep.table("results", shown, "one row per cell (all columns: results.csv / results.parquet)")
    ok = df[df["status"] == "ok"]
    if len(ok):
        rep.heading("Plots")
        plot_cells(ok, rep.figure_path("sweep_cells"))
        rep.figure("sweep_cells", "hit rate, false-spike rate and energy per leg movement of every finished cell")
        varied = [k for k in ("noise_hz", "seed", *[f"model.{m}" for m in spec.model_keys])
                  if k in ok.columns and ok[k].nunique() > 1 and pd.api.types.is_numeric_dtype(ok[k])]
        if varied:
            plot_params(ok, varied, rep.figure_path("sweep_params"))
            rep.figure("sweep_params", "mean over the other parameters of hit rate and energy per leg movement, "
                                       "against each varied numeric parameter (one line per gait)")
    bad = df[df["status"] != "ok"]
    if len(bad):
        rep.heading("Failed cells")
        rep.table("failed", bad[["cell", "status", "error"]], "cells that did not finish, with their error")
    return rep.write("report") / "report.html"


def plot_cells(ok: pd.DataFrame, path) -> None:
    """Hit %, false-spike % and energy per leg movement of every finished cell (bars)."""
    x = np.arange(len(ok))
    fig, axes = plt.subplots(3, 1, figsize=(max(6.0, 0.45 * len(ok) + 2), 6.5), sharex=True)
    gaits = list(dict.fromkeys(ok["gait"]))
    colors = [LEG_COLORS[gaits.index(g) % len(LEG_COLORS)] for g in ok["gait"]]
    scale, unit = _joule_unit(ok["energy_per_movement_j"])
    for ax, col, label in zip(axes, ("hit_pct", "false_pct", "energy_per_movement_j"),
                              ("hit %", "false spikes %", f"energy per movement ({unit})")):
        vals = ok[col].astype(float).to_numpy() * (scale if col.startswith("energy") else 1)
        ax.bar(x, vals, color=colors)
        ax.set_ylabel(label, fontsize=8)
    axes[0].set_ylim(0, 105)
    axes[1].set_ylim(0, max(5.0, 1.1 * float(np.nanmax(ok["false_pct"].astype(float)))))
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(ok["cell"], rotation=70, ha="right", fontsize=6)
    handles = [plt.Rectangle((0, 0), 1, 1, color=LEG_COLORS[i % len(LEG_COLORS)]) for i in range(len(gaits))]
    axes[0].legend(handles, gaits, fontsize=7, ncol=len(gaits), loc="lower right")
    _save(fig, path)


def plot_params(ok: pd.DataFrame, varied: list, path) -> None:
    """Mean hit % and energy per movement against each varied numeric parameter, one line per gait."""
    scale, unit = _joule_unit(ok["energy_per_movement_j"])
    fig, axes = plt.subplots(2, len(varied), figsize=(4.2 * len(varied), 5.2), squeeze=False)
    for j, k in enumerate(varied):
        for i, (gait, grp) in enumerate(ok.groupby("gait", sort=False)):
            m = grp.groupby(k)[["hit_pct", "energy_per_movement_j"]].mean()
            axes[0, j].plot(m.index, m["hit_pct"], "o-", color=LEG_COLORS[i % len(LEG_COLORS)], label=gait)
            axes[1, j].plot(m.index, m["energy_per_movement_j"] * scale, "o-", color=LEG_COLORS[i % len(LEG_COLORS)])
        axes[0, j].set_ylim(0, 105)
        axes[0, j].set_ylabel("hit %")
        axes[1, j].set_ylabel(f"energy per movement ({unit})")
        axes[1, j].set_xlabel(k)
    axes[0, 0].legend(fontsize=7)
    _save(fig, path)


def _save(fig, path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _joule_unit(values) -> tuple:
    """(scale, unit) that puts the largest of ``values`` (J) between 1 and 1000."""
    top = float(np.nanmax(np.abs(values.astype(float)))) if len(values) else 0.0
    for scale, unit in ((1e12, "pJ"), (1e9, "nJ"), (1e6, "µJ"), (1e3, "mJ")):
        if top * scale < 1000:
            return scale, unit
    return 1.0, "J"
