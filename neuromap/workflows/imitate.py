"""Test phase: run a trained model on a recording, score it, drive the student, write a run dir.

Run directory (DESIGN.md Sec. 5): ``spikes.csv`` (step,time_s,neuron), ``input_spikes.npz``
(``s``: bool (T, N) I10 frames fed to the SNN), ``summary.json``, ``activity.npz`` (per-frame
counts for the energy accounting), ``student.csv`` (joint trajectories), ``student_cycles.csv``
and ``gait.png`` (expert above student).
"""
from __future__ import annotations


from neuromap.task.metrics import LATENCY_S, score
from neuromap.rundir import OutputDir, save_npz, spikes_table
from neuromap.preprocess import load_trained, preprocess_path, save_activity
from neuromap.frames.roi import roi_from_arg
from neuromap.snn import get_backend
from neuromap.task.student import simulate, write_csv
from neuromap.events.truth import load_truth


def imitate_to_dir(recording, model_dir, out_dir, *, backend: str = "numpy", roi=None,
                   deadline_s: float | None = None) -> dict:
    """Run the trained model in ``model_dir`` on ``recording`` and write the run directory
    ``out_dir``; ``deadline_s`` bounds its Lava runs (nothing is written when it passes)."""
    from neuromap.lava_net.runner import command_deadline

    with command_deadline(deadline_s):
        return _imitate(recording, model_dir, out_dir, backend=backend, roi=roi)


def _imitate(recording, model_dir, out_dir, *, backend: str, roi) -> dict:
    cfg, w = load_trained(model_dir)
    be = get_backend(backend)
    truth = load_truth(recording)
    pre = preprocess_path(recording, cfg, roi_from_arg(roi, recording, cfg.and_block))
    if pre.flat.shape[1] != w.shape[1]:
        from neuromap.errors import UserError

        raise UserError(f"region of interest {pre.roi} gives {pre.flat.shape[1]} inputs; the model has {w.shape[1]}")
    run = be.run(pre.flat, w, cfg)
    student = simulate(run.spikes, cfg.dt, cycle_s=cfg.cpg_cycle, hip_amp=cfg.hip_amplitude,
                       lift_amp=cfg.lift_amplitude)
    summary = {
        "backend": backend, "phase": "test", "recording": str(recording), "model": str(model_dir),
        "dt": cfg.dt, "n_frames": pre.n_frames, "n_events": pre.n_events,
        "n_events_roi": int(pre.events_per_frame.sum()), "roi": list(pre.roi), "and_block": cfg.and_block,
        "n_neurons": cfg.n_neurons, "n_inputs": cfg.n_inputs,
        "input_spikes": int(pre.flat.sum()), "output_spikes": int(run.spikes.sum()),
        "output_spikes_per_neuron": run.spikes.sum(axis=0).astype(int).tolist(),
        "movements": int(len(truth.movements)) if truth is not None else None,
        "gait": truth.params.get("gait") if truth is not None else None,
        "student_cycles": len(student.cycles), "student_dropped_spikes": student.dropped,
        "latency_allowance_s": LATENCY_S,
    }
    summary["gait_name"] = summary.pop("gait")
    if truth is not None:
        summary["gait"] = score(run.spikes, truth.movements, cfg.dt).to_dict()
    if hasattr(be, "describe_mapping"):
        summary["mapping"] = be.describe_mapping(cfg, w)
    with OutputDir(out_dir) as out:
        spikes_table(run.spikes, cfg.dt).to_csv(out.path("spikes.csv"), index=False)
        save_npz(out.path("input_spikes.npz"), s=pre.flat)
        save_npz(out.path("traces.npz"), v=run.v, g=run.g)
        save_activity(pre, out.path("activity.npz"))
        write_csv(student, out.path("student.csv"))
        import pandas as pd

        pd.DataFrame(student.cycles, columns=["leg", "start_s", "end_s"]).to_csv(out.path("student_cycles.csv"),
                                                                                index=False)
        from neuromap.report.figures import gait_diagram

        gait_diagram(truth.movements if truth is not None else None, student, pre.n_frames * cfg.dt,
                     out.path("gait.png"), title=f"{summary['gait_name'] or recording} [{backend}]")
        out.write_json("summary.json", summary)
    return summary
