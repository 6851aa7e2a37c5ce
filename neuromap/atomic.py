"""Atomic outputs: every file neuromap writes appears whole or not at all.

``atomic_path(path)`` yields a temporary path beside ``path`` and renames it into place only
if the block finishes; ``OutputDir`` stages a whole set of files and moves them into ``--out``
together at commit, so a failed command leaves ``--out`` exactly as it was.

Concurrency: temporary names are unique (``mkstemp``/``mkdtemp``); ``--out`` is guarded by
:class:`OutLock`, an exclusive ``flock`` on ``.NAME.lock`` beside it, held from the start of the
command (the command line takes it) to the commit: a second run given the same ``--out`` at the
same time stops at once with an error naming the first, and the first ends with one complete
result. A folder that does not exist yet is renamed into place whole. Every committed folder gets
``provenance.json`` (:func:`provenance`): the neuromap version, the package versions and the
command that made it.
"""
from __future__ import annotations

import contextlib
import contextvars
import json
import os
import shutil
import sys
import tempfile
import threading
from pathlib import Path
from typing import Iterator, Optional

#: Packages whose versions provenance.json records (those installed).
PROVENANCE_PACKAGES = ("numpy", "scipy", "pandas", "numba", "h5py", "pyarrow", "brian2", "lava-nc", "nir",
                       "sanafe", "matplotlib", "aedat", "expelliarmus", "evt3", "dv-processing")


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


class OutLock:
    """Exclusive lock on an output folder: ``flock`` on ``PARENT/.NAME.lock`` (released by the
    kernel if the process dies, so never stale). Re-entrant within one thread (the command line
    and the command's own :class:`OutputDir` take the same lock); another thread or process is
    refused. The lock file is removed on release."""

    _held: dict = {}
    _mutex = threading.Lock()

    def __init__(self, final: str | os.PathLike):
        self.final = Path(final).absolute()
        self.path = self.final.parent / f".{self.final.name}.lock"
        self.key = (str(self.path), threading.get_ident())
        self.fd: Optional[int] = None

    def acquire(self) -> "OutLock":
        import fcntl

        from neuromap.errors import UserError

        with OutLock._mutex:
            held = OutLock._held.get(self.key)
            if held is not None:
                held[1] += 1
                return self
            self.path.parent.mkdir(parents=True, exist_ok=True)
            while True:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    try:
                        who = os.read(fd, 64).decode("ascii", "replace").strip() or "?"
                    finally:
                        os.close(fd)
                    raise UserError(f"--out {self.final} is being written by another neuromap run (pid {who}); "
                                    f"wait for it or choose another --out") from None
                try:   # the file may have been unlinked by its last holder between open and flock
                    same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    break
                os.close(fd)
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
            OutLock._held[self.key] = [fd, 1]
            self.fd = fd
        return self

    def release(self) -> None:
        with OutLock._mutex:
            held = OutLock._held.get(self.key)
            if held is None:
                return
            held[1] -= 1
            if held[1] > 0:
                return
            del OutLock._held[self.key]
            try:
                os.unlink(self.path)
            except OSError:
                pass
            os.close(held[0])

    def __enter__(self) -> "OutLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


#: The command line being run (set by :func:`neuromap.cli.main`); provenance falls back to sys.argv.
COMMAND: contextvars.ContextVar = contextvars.ContextVar("neuromap_command", default=None)


def provenance(command: Optional[list] = None) -> dict:
    """What made an output folder: neuromap's version, Python's, the versions of the installed
    :data:`PROVENANCE_PACKAGES` and the command line (``sys.argv`` unless given). No time stamp,
    so that the same command on the same inputs gives the same bytes."""
    from importlib import metadata

    from neuromap import __version__

    pkgs = {}
    for name in PROVENANCE_PACKAGES:
        try:
            pkgs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    if command is None:
        command = COMMAND.get()
    argv = list(sys.argv) if command is None else [str(a) for a in command]
    if argv and argv[0].endswith(("__main__.py", "/neuromap")):
        argv[0] = "neuromap"
    return {"neuromap": __version__, "python": sys.version.split()[0], "packages": pkgs, "command": argv}


class OutputDir:
    """Stage files for ``final`` in a hidden sibling folder; ``commit()`` renames each into place
    (the whole folder at once when ``final`` does not exist yet) and adds ``provenance.json``.

    Use as a context manager: on an exception nothing is moved and the staging folder is removed.
    The folder's :class:`OutLock` is held from construction to commit/discard.
    """

    def __init__(self, final: str | os.PathLike):
        self.final = Path(final)
        if self.final.exists() and not self.final.is_dir():
            from neuromap.errors import UserError

            raise UserError(f"--out {self.final} exists and is not a directory")
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.lock = OutLock(self.final).acquire()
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
        try:
            if not (self.stage / "provenance.json").exists():
                self.write_json("provenance.json", provenance())
            if not self.final.exists():
                mask = os.umask(0)
                os.umask(mask)
                os.chmod(self.stage, 0o777 & ~mask)    # mkdtemp made it 0700
                os.rename(self.stage, self.final)      # the whole folder appears at once
                return self.final
            for src in sorted(self.stage.rglob("*")):
                if src.is_file():
                    dst = self.final / src.relative_to(self.stage)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(src, dst)
            shutil.rmtree(self.stage, ignore_errors=True)
            return self.final
        finally:
            self.lock.release()

    def discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)
        self.lock.release()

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
