"""Data shipped with neuromap: model specifications (``models/``), robots (``models/robots/``) and
hardware energy profiles (``energy/``). In a checkout they are the top-level folders; in a wheel they are installed as
``neuromap.data.models`` and ``neuromap.data.energy``. Use :func:`data_file` to find one."""
from __future__ import annotations

from pathlib import Path

from neuromap.errors import UserError

_KINDS = ("models", "energy", "robots")


def data_dir(kind: str) -> Path:
    """Folder holding the shipped files of ``kind`` ('models' or 'energy')."""
    if kind not in _KINDS:
        raise ValueError(f"unknown data kind {kind!r}")
    if kind == "robots":                                  # models/robots/
        return data_dir("models") / "robots"
    installed = Path(__file__).resolve().parent / kind   # wheel: neuromap/data/<kind>/
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / kind     # checkout or editable install


def data_file(kind: str, name: str) -> Path:
    """Path of shipped file ``name`` (with or without ``.toml``) of ``kind``."""
    stem = name[:-5] if name.endswith(".toml") else name
    path = data_dir(kind) / f"{stem}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in data_dir(kind).glob("*.toml")))
        raise UserError(f"no shipped {kind[:-1] if kind != 'energy' else 'energy'} file named {name!r} (known: {known})")
    return path
