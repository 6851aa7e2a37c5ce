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
command that made it; files merged into an existing folder add their command to its
``"updates"`` instead of replacing it (:func:`_keep_provenance`).
"""
from __future__ import annotations

import contextlib
import contextvars
import json
import os
import secrets
import shutil
import sys
import tempfile
import threading
from pathlib import Path
from typing import Callable, Iterator, Optional

#: Packages whose versions provenance.json records (those installed).
PROVENANCE_PACKAGES = ("numpy", "scipy", "pandas", "numba", "h5py", "pyarrow", "brian2", "lava-nc", "nir",
                       "sanafe", "matplotlib", "aedat", "expelliarmus", "dv-processing")


def existing_ancestor(path: str | os.PathLike) -> Path:
    """The nearest folder at or above ``path`` that exists (``path`` made absolute)."""
    p = Path(path).absolute()
    while not p.is_dir() and p != p.parent:
        p = p.parent
    return p


def make_parents(path: Path) -> list:
    """Make the missing folders above ``path``; return those made, deepest first."""
    made = []
    p = Path(path).absolute().parent
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    for d in reversed(made):
        try:
            os.mkdir(d)
        except FileExistsError:
            made.remove(d)
    return made


def remove_empty(folders) -> None:
    """Remove ``folders`` (deepest first) where they are still empty (another run may use them)."""
    for d in folders:
        try:
            os.rmdir(d)
        except OSError:
            return


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary file path in the same folder; rename over ``path`` on success. The
    folders above ``path`` that did not exist are made, and removed again if the block fails."""
    path = Path(path)
    made = make_parents(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    ok = False
    try:
        yield tmp
        os.replace(tmp, path)
        ok = True
    finally:
        if tmp.exists():
            tmp.unlink()
        if not ok:
            remove_empty(made)


def lock_path(final: str | os.PathLike) -> Path:
    """Where :class:`OutLock` locks ``final``: ``PARENT/.NAME.lock``, or, while ``PARENT`` does not
    exist, in the nearest folder that does, named after the path below it (``/`` as ``%2F``)."""
    final = Path(final).absolute()
    base = existing_ancestor(final.parent)
    rel = final.relative_to(base).as_posix().replace("%", "%25").replace("/", "%2F")
    if len(rel.encode()) > 200:   # (a file name has at most 255 bytes)
        import hashlib

        rel = f"{final.name[:100]}.{hashlib.sha1(rel.encode()).hexdigest()}"
    return base / f".{rel}.lock"


class OutLock:
    """Exclusive lock on an output folder: ``flock`` on :func:`lock_path` (``PARENT/.NAME.lock``;
    released by the kernel if the process dies, so never stale). Re-entrant within one thread (the
    command line and the command's own :class:`OutputDir` take the same lock); another thread or
    process is refused. The lock file is removed on release; no folder is made for it."""

    _held: dict = {}
    _mutex = threading.Lock()

    def __init__(self, final: str | os.PathLike):
        self.final = Path(final).absolute()
        self.path = lock_path(self.final)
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
            while True:
                try:
                    fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
                except FileNotFoundError:   # its folder was removed meanwhile (the empty one of a failed run)
                    self.path = lock_path(self.final)
                    self.key = (str(self.path), threading.get_ident())
                    held = OutLock._held.get(self.key)
                    if held is not None:
                        held[1] += 1
                        return self
                    continue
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


def check_out_path(final: str | os.PathLike) -> None:
    """Refuse (:class:`~neuromap.errors.UserError`) an output folder that is, or lies under, a file."""
    from neuromap.errors import UserError

    final = Path(final)
    if final.exists() and not final.is_dir():
        raise UserError(f"--out {final} exists and is not a directory")
    blocker = next((q for q in final.parents if q.exists() and not q.is_dir()), None)
    if blocker is not None:
        raise UserError(f"--out {final}: {blocker} is a file, not a folder")


class OutputDir:
    """Stage files for ``final`` in a hidden sibling folder; ``commit()`` moves them into place and
    adds ``provenance.json``: the whole folder at once when ``final`` does not exist yet; an existing
    ``final`` is replaced whole where the output is declared with :meth:`replace_whole`, else (the
    older behaviour) its files are renamed into it one by one (see the module docstring).

    Use as a context manager: on an exception nothing is moved and the staging folder is removed.
    The folder's :class:`OutLock` is held from construction to commit/discard.
    """

    def __init__(self, final: str | os.PathLike, *, replace: Optional[Callable[[Path], None]] = None):
        self.final = Path(final)
        check_out_path(self.final)
        base = existing_ancestor(self.final.parent)
        self.replace = replace
        self.lock = OutLock(self.final).acquire()
        try:
            self.stage = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.staging.", dir=base))
        except BaseException:
            self.lock.release()
            raise

    def replace_whole(self, check: Callable[[Path], None]) -> None:
        """Declare this output one with a schema: at the commit ``check(final)`` raises
        :class:`~neuromap.errors.UserError` where an existing ``final`` is no folder this output may
        replace (then nothing is moved), and an existing ``final`` is replaced whole, not merged."""
        self.replace = check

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
            if self.replace is not None and os.path.lexists(self.final):
                self.replace(self.final)
            if not (self.stage / "provenance.json").exists():
                self.write_json("provenance.json", provenance())
            mask = os.umask(0)
            os.umask(mask)
            if not os.path.lexists(self.final):
                os.chmod(self.stage, 0o777 & ~mask)    # mkdtemp made it 0700
                make_parents(self.final)
                os.rename(self.stage, self.final)      # the whole folder appears at once
                return self.final
            if self.replace is not None:
                os.chmod(self.stage, 0o777 & ~mask)
                _replace_dir(self.stage, self.final)   # the old folder is now at self.stage
                return self.final
            _keep_provenance(self.stage, self.final)
            for src in sorted(self.stage.rglob("*")):
                if src.is_file():
                    dst = self.final / src.relative_to(self.stage)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(src, dst)
            return self.final
        finally:
            _remove(self.stage)
            self.lock.release()

    def discard(self) -> None:
        _remove(self.stage)
        self.lock.release()

    def __enter__(self) -> "OutputDir":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def _keep_provenance(stage: Path, final: Path) -> None:
    """Files merged into an existing folder (``energy``, ``validate``, ``report``, ``import``
    writing into a model or run directory, or into the demo's ``reports/``) keep that folder's
    provenance.json, the record of what made it: the staged provenance is appended to its
    ``"updates"`` list with the files it wrote, not written over it, so the last entry naming a
    file is what wrote it (it is dropped where it is the folder's own, as when the demo's steps
    write into its folder). A provenance.json that is not a JSON object is replaced."""
    try:
        old = json.loads((final / "provenance.json").read_text(encoding="utf-8"))
        new = json.loads((stage / "provenance.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(old, dict) or not isinstance(new, dict):
        return
    own = {k: v for k, v in old.items() if k != "updates"}
    updates = old.get("updates") if isinstance(old.get("updates"), list) else []
    if new != own:     # (the same command again moves to the end: the last to write its files)
        entry = {**new, "files": _files_in(stage)}
        updates = [u for u in updates if u != entry] + [entry]
    if updates:
        own["updates"] = updates
    (stage / "provenance.json").write_text(json.dumps(own, indent=2, default=_json_default) + "\n",
                                           encoding="utf-8")


def _files_in(stage: Path) -> list:
    return sorted(str(p.relative_to(stage)) for p in stage.rglob("*")
                  if p.is_file() and p.name != "provenance.json")


def _remove(p: Path) -> None:
    """Remove a folder (or the symbolic link that was renamed there), if anything is there."""
    if p.is_symlink():
        p.unlink()
    elif p.exists():
        shutil.rmtree(p, ignore_errors=True)


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    C library, kernel or file system has no such call."""
    import ctypes
    import errno

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _replace_dir(stage: Path, final: Path) -> None:
    """Put ``stage`` where ``final`` is; leave the old ``final`` at ``stage`` (for removal)."""
    if _exchange(stage, final):
        return
    old = final.parent / f".{final.name}.old.{secrets.token_hex(6)}"
    os.rename(final, old)
    try:
        os.rename(stage, final)
    except BaseException:
        os.rename(old, final)
        raise
    os.rename(old, stage)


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
