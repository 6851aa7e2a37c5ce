"""Atomic outputs: every file neuromap writes appears whole or not at all.

``atomic_path(path)`` yields a temporary path beside ``path`` and renames it into place only
if the block finishes; ``OutputDir`` stages a whole set of files and moves them into ``--out``
together at commit, so a failed command leaves ``--out`` exactly as it was.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary file path in the same folder; rename over ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class OutputDir:
    """Stage files for ``final`` in a hidden sibling folder; ``commit()`` renames each into place.

    Use as a context manager: on an exception nothing is moved and the staging folder is removed.
    """

    def __init__(self, final: str | os.PathLike):
        self.final = Path(final)
        if self.final.exists() and not self.final.is_dir():
            from neuromap.errors import UserError

            raise UserError(f"--out {self.final} exists and is not a directory")
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.stage = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.staging.", dir=self.final.parent))

    def path(self, name: str) -> Path:
        p = self.stage / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def write_text(self, name: str, text: str) -> Path:
        p = self.path(name)
        p.write_text(text, encoding="utf-8")
        return p

    def write_json(self, name: str, obj) -> Path:
        return self.write_text(name, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")

    def commit(self) -> Path:
        self.final.mkdir(parents=True, exist_ok=True)
        for src in sorted(self.stage.rglob("*")):
            if src.is_file():
                dst = self.final / src.relative_to(self.stage)
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, dst)
        shutil.rmtree(self.stage, ignore_errors=True)
        return self.final

    def discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)

    def __enter__(self) -> "OutputDir":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def save_npz(path: str | os.PathLike, **arrays) -> None:
    """Compressed ``.npz`` at ``path`` (a staging path from :class:`OutputDir` or :func:`atomic_path`)."""
    import numpy as np

    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
