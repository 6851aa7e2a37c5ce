"""Synthetic DVS recordings of the expert hexapod, filmed from above on a CeleX-5 (1280x800).

Public API::

    rec, truth = synthesize(gait="train", loops=1, seed=0, noise_hz=0.1, centre=None, rotation=0.0, ...)
    rec2, truth2 = recut(rec, truth, "tripod", loops=2)       # the paper's cut / reorder / OR
    save(rec, truth, "train.npz")                             # recording + train.truth.json beside it
    plot_preview(rec, truth, "preview.png")                   # event frames, Andpool, events per frame

Modules: :mod:`~neuromap.synth.hexapod` (geometry, leg numbering, placement, kinematics),
:mod:`~neuromap.synth.gaits` (schedules), :mod:`~neuromap.synth.render` (intensity),
:mod:`~neuromap.synth.dvs` (pixel model and noise), :mod:`~neuromap.synth.engine` (the recording),
:mod:`~neuromap.synth.edit` (cut, reorder, superimpose), :mod:`~neuromap.synth.stats` (lit-block
statistics), :mod:`~neuromap.synth.preview` (the figure).
"""
from __future__ import annotations

from neuromap.events.synth.dvs import DVSParams
from neuromap.events.synth.edit import add_noise, cut, recut, superimpose
from neuromap.events.synth.engine import synthesize
from neuromap.events.synth.gaits import GAIT_NAMES, parse_gait, schedule
from neuromap.events.synth.hexapod import LEG_NAMES, TRIPODS, HexapodGeometry
from neuromap.events.synth.stats import block_stats, robot_roi

__all__ = ["synthesize", "recut", "add_noise", "cut", "superimpose", "save", "plot_preview", "block_stats", "robot_roi",
           "DVSParams", "HexapodGeometry", "parse_gait", "schedule", "GAIT_NAMES", "LEG_NAMES", "TRIPODS"]


def save(recording, truth, path):
    """Write ``recording`` (format by extension, :func:`neuromap.events.io.write_recording`) and its
    ground truth sidecar ``<stem>.truth.json``; returns (recording path, truth path)."""
    from neuromap.events.io import write_recording
    from neuromap.events.truth import save_truth

    p = write_recording(recording, path)
    return p, save_truth(truth, p)


def plot_preview(recording, truth, path, **kw):
    """See :func:`neuromap.events.synth.preview.plot_preview` (imports matplotlib lazily)."""
    from neuromap.events.synth.preview import plot_preview as _plot

    return _plot(recording, truth, path, **kw)
