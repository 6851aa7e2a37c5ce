"""Shared test helper (not a test module): ``neuromap ARGS`` through :func:`neuromap.cli.main` in
this process, answered as ``subprocess.run([python, -m, neuromap, ...], capture_output=True,
text=True)`` would answer it (``returncode``, ``stdout``, ``stderr``). For the tests of exit codes
and messages: a fresh interpreter per command cost its start and neuromap's imports (1.5-3 s on
one core) every time. Tests whose point is the process (signals, memory limits, concurrency,
packaging, ``python -m neuromap`` itself) keep running the real command.

An exception escaping ``main`` (a traceback in a real run) is not turned into an exit code: it
propagates, and the test fails with it, as the ``returncode``/``Traceback`` checks of a real run
would fail. ``SystemExit`` (``--help``, ``--version``) becomes the exit code the interpreter gives."""
from __future__ import annotations

import contextlib
import io
import os
import subprocess


def run_main(*args, cwd=None) -> subprocess.CompletedProcess:
    """``neuromap *args`` (each passed through ``str``) in this process, from ``cwd`` if given."""
    from neuromap.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as exc:
                code = exc.code
                if code is not None and not isinstance(code, int):
                    print(code, file=err)
                    code = 1
                rc = code or 0
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["neuromap", *argv], int(rc or 0), out.getvalue(), err.getvalue())
