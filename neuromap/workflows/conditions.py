"""The demo's and the sweep's recordings: the conditions (noise level, robot pose) and, for each,
the training recording and the paper's re-cut test recordings (:func:`make_recordings`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

TEST_GAITS = ("tripod", "wave", "ripple")
#: repetitions of each test gait's sequence: 12 movements each, 8-12 s of video (at 5 Hz noise a
#: second of 1280x800 video is ~5 M events, so the test videos are kept short)
TEST_LOOPS = {"tripod": 2, "wave": 1, "ripple": 2}


@dataclass(frozen=True)
class Condition:
    name: str
    noise_hz: float = 0.1
    centre: tuple | None = None
    rotation_deg: float = 0.0
    seed: int = 1


CONDITIONS = (
    Condition("default (0.1 Hz noise, centred)"),
    Condition("1 Hz noise", noise_hz=1.0, seed=2),
    Condition("5 Hz noise", noise_hz=5.0, seed=3),
    Condition("pose A: left, rotated +30 deg", centre=(420, 380), rotation_deg=30.0, seed=4),
    Condition("pose B: right, rotated -60 deg", centre=(880, 420), rotation_deg=-60.0, seed=5),
    Condition("pose C: centre, rotated 135 deg", centre=(640, 400), rotation_deg=135.0, seed=6),
)


def _write_rec(rec, truth, path: Path) -> Path:
    from neuromap.events.io import write_recording
    from neuromap.events.truth import save_truth

    write_recording(rec, path)
    save_truth(truth, path)
    return path


def make_recordings(cond: Condition, work: Path) -> dict:
    """Training recording + the paper's re-cut test recordings for ``cond``.

    The test videos are re-cuts (the paper's method) of the *noise-free* rendering of the same
    training video (same seed: same robot, pixels and signal events), with the condition's
    background noise added once: re-cutting the noisy video would add up the pieces' noise where
    legs move together (3x the rate during a tripod step), so the noise level would not mean what
    the table says. Recordings are written as uncompressed HDF5 (fast to write and stream).
    """
    from neuromap.events.synth import add_noise, recut, synthesize

    d = work / "recordings" / slug(cond.name)
    d.mkdir(parents=True, exist_ok=True)
    kw = dict(loops=1, seed=cond.seed, centre=cond.centre, rotation=np.deg2rad(cond.rotation_deg))
    train_rec, train_truth = synthesize("train", noise_hz=cond.noise_hz, **kw)
    paths = {"train": _write_rec(train_rec, train_truth, d / "train.h5")}
    del train_rec
    clean_rec, clean_truth = synthesize("train", noise_hz=0.0, hot_pixels=False, **kw)
    for i, gait in enumerate(TEST_GAITS):
        rec, truth = recut(clean_rec, clean_truth, gait, loops=TEST_LOOPS[gait])
        rec = add_noise(rec, cond.noise_hz, seed=1000 * cond.seed + i)
        truth.params["noise_hz"] = cond.noise_hz
        paths[gait] = _write_rec(rec, truth, d / f"{gait}_recut.h5")
    return paths


def slug(s: str) -> str:
    """A folder name for a condition."""
    import re

    return re.sub(r"[^a-z0-9]+", "_", s.lower()).strip("_")
