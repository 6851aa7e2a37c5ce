"""Ground truth of a recording: which expert leg moved when.

Stored beside the recording as ``<stem>.truth.json``::

    {"movements": [{"leg": 1, "start_us": 0, "end_us": 1200000}, ...],
     "pose": {...}, "params": {...}}

Legs are numbered 1..6 (see :mod:`neuromap.events.synth.hexapod` for the convention). A movement is
one CPG cycle of one leg, from the first to the last instant its joints move.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuromap.errors import UserError
from neuromap.atomic import atomic_path

MOVEMENT_DTYPE = np.dtype([("leg", np.int8), ("start_us", np.int64), ("end_us", np.int64)])


@dataclass
class GroundTruth:
    movements: np.ndarray  # MOVEMENT_DTYPE, sorted by start_us
    pose: dict = field(default_factory=dict)   # robot placement on the sensor (centre, rotation, ...)
    params: dict = field(default_factory=dict)  # how the recording was made

    def __post_init__(self) -> None:
        m = np.asarray(self.movements, dtype=MOVEMENT_DTYPE)
        self.movements = m[np.argsort(m["start_us"], kind="stable")]

    @classmethod
    def from_rows(cls, rows, **kw) -> "GroundTruth":
        return cls(np.array([tuple(r) for r in rows], dtype=MOVEMENT_DTYPE), **kw)

    def to_json(self) -> dict:
        return {"movements": [{"leg": int(r["leg"]), "start_us": int(r["start_us"]), "end_us": int(r["end_us"])}
                              for r in self.movements],
                "pose": self.pose, "params": self.params}


def truth_path(recording_path: str | os.PathLike) -> Path:
    p = Path(recording_path)
    name = p.name
    for ext in (".npz", ".csv", ".aedat4", ".h5", ".hdf5", ".dat", ".raw"):
        if name.lower().endswith(ext):
            name = name[: -len(ext)]
            break
    return p.with_name(name + ".truth.json")


def save_truth(truth: GroundTruth, recording_path: str | os.PathLike) -> Path:
    path = truth_path(recording_path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(truth.to_json(), indent=1) + "\n")
    return path


def load_truth(recording_path: str | os.PathLike, *, required: bool = False) -> GroundTruth | None:
    path = truth_path(recording_path)
    if not path.exists():
        if required:
            raise UserError(f"{recording_path}: no ground truth file {path.name} beside it")
        return None
    try:
        d = json.loads(path.read_text())
        rows = [(int(m["leg"]), int(m["start_us"]), int(m["end_us"])) for m in d["movements"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{path}: malformed ground truth ({exc})") from None
    if any(not 1 <= r[0] <= 6 or r[2] < r[1] for r in rows):
        raise UserError(f"{path}: ground truth has a leg outside 1..6 or a movement ending before it starts")
    return GroundTruth.from_rows(rows, pose=d.get("pose", {}), params=d.get("params", {}))
