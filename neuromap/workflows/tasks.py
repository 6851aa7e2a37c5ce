"""Workflow steps as tasks on ``dask.distributed``: the machinery ``neuromap sweep`` and
``neuromap demo`` share.

:func:`dask_client` gives a client on a new ``LocalCluster`` (single-threaded worker processes that
may start child processes) or on an existing scheduler; :func:`run_cli` runs one ``neuromap``
command in the task's process or, for the Lava backends (:data:`FRESH_PROCESS_BACKENDS`: Lava forks
its own workers, which must not happen inside a Dask worker), as ``python -m neuromap`` in a fresh
process; :func:`staged_dir` makes a task's output folder appear whole or not at all, so a rerun can
tell a finished task by its folder. A command run into a staging folder names the folder's final
path in what it prints and in its error (``run_cli(..., shown_as={stage: final})``): the staging
folder is gone by the time anyone reads the line.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from neuromap.errors import UserError
from neuromap.machine import usable_cores

#: backends run in a fresh process per task (they fork their own workers)
FRESH_PROCESS_BACKENDS = ("lava", "lava-fixed")


def run_cli(argv, *, fresh_process: bool = False, cwd=None, ok=(0,), shown_as: dict | None = None) -> None:
    """Run ``neuromap ARGV`` in this process (its :class:`UserError` propagates with its message)
    or, with ``fresh_process``, as ``python -m neuromap ARGV`` in a new process (its last
    ``error:`` line, or its last stderr line, becomes the exception's message). Exit codes in
    ``ok`` are success (``train --allow-unconverged`` exits 4 with its model written).
    ``shown_as`` ({path: path shown}): the paths to name otherwise in the lines the command prints
    and in its error (a staging folder by the final path it is renamed to)."""
    argv = [str(a) for a in argv]
    show = _renamer(shown_as)
    if fresh_process:
        proc = subprocess.run([sys.executable, "-m", "neuromap", *argv], capture_output=True, text=True, cwd=cwd)
        if proc.returncode and proc.returncode not in ok:
            lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
            errs = [ln for ln in lines if ln.startswith("error: ")]
            msg = errs[-1][len("error: "):] if errs else (lines[-1] if lines else f"exit code {proc.returncode}")
            raise RuntimeError(show(f"neuromap {argv[0]} (exit {proc.returncode}): {msg}"))
        return
    from neuromap.cli import build_parser

    with _printing_as(show if shown_as else None):
        try:
            args = build_parser().parse_args(argv)
            rc = args.func(args)
        except UserError as exc:
            said = show(str(exc))
            if said == str(exc):
                raise
            raise UserError(said) from exc
    if rc and rc not in ok:
        raise RuntimeError(show(f"neuromap {' '.join(argv)} exited with {rc}"))


def _renamer(shown_as: dict | None):
    """A function rewriting the keys of ``shown_as`` (paths, the longest first) into its values."""
    pairs = sorted(((str(k), str(v)) for k, v in (shown_as or {}).items()), key=lambda kv: -len(kv[0]))

    def show(text: str) -> str:
        for old, new in pairs:
            text = text.replace(old, new)
        return text
    return show


class _Renaming:
    """A text stream that writes to ``stream`` with :func:`_renamer`'s rewriting."""

    def __init__(self, stream, show):
        self._stream, self._show = stream, show

    def write(self, text):
        return self._stream.write(self._show(text) if isinstance(text, str) else text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def _printing_as(show):
    """While the block runs, what is printed to stdout and stderr goes through ``show`` (None:
    nothing to rewrite)."""
    if show is None:
        yield
        return
    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Renaming(old[0], show), _Renaming(old[1], show)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = old


@contextlib.contextmanager
def staged_dir(final: Path):
    """Yield a hidden staging folder beside ``final``; rename it to ``final`` when the block ends
    without an exception (``final`` must not exist yet), remove it otherwise."""
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.staging.", dir=final.parent))
    try:
        yield stage
        os.replace(stage, final)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A ``dask.distributed.Client``: on ``scheduler`` (an address) if given, else on a new
    ``LocalCluster`` of ``workers`` single-threaded worker processes (default: one per core).

    The LocalCluster's workers (and the ``python -m neuromap`` processes they start) run under this
    command's memory budget: it is handed to them as ``NEUROMAP_MAX_MEMORY`` (the budget set by
    ``--max-memory`` lives in this process only, :func:`neuromap.memory.set_limit`). The workers of
    an existing scheduler keep their own (their environment's ``NEUROMAP_MAX_MEMORY`` or default)."""
    import dask
    from distributed import Client, LocalCluster

    from neuromap import memory

    if scheduler:
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.run(_prepare_worker)
            yield client
        finally:
            client.close()
        return
    n = workers or usable_cores()
    if n < 1:
        raise UserError("--workers must be >= 1")
    # worker processes that may start child processes (the HDF5 reader's sandbox, Lava's runner)
    with dask.config.set({"distributed.worker.daemon": False, "logging.distributed": "critical"}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               worker_dashboard_address=None,
                               silence_logs=50, env={"NEUROMAP_MAX_MEMORY": str(memory.limit())})
        client = Client(cluster)
        try:
            client.run(_prepare_worker)
            yield client
        finally:
            client.close()
            cluster.close()


def _prepare_worker() -> None:
    """Run on every worker's main thread (``Client.run``) before any task: Brian2 installs a SIGINT
    handler when imported, which Python allows only on the main thread, and tasks run on a
    worker's executor thread."""
    try:
        import brian2  # noqa: F401
    except ImportError:  # the brian2 backend then reports itself missing when used
        pass
