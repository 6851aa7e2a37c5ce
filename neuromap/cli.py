"""``neuromap`` command line: a thin wrapper; every subcommand lives in ``neuromap.commands``.

Each command module defines ``add_parser(subparsers)`` (which sets ``func``) and does its work in
the library. Bad input anywhere raises :class:`neuromap.errors.UserError`: it is printed as one
``error: ...`` line on stderr and the process exits with code 2, with no traceback. A failure of
the tool itself (:class:`neuromap.errors.ToolError`: a backend crashed or is missing, a Lava run
passed ``--deadline``) prints one ``error: ...`` line per failure and exits with code 3, as does a
library that cannot be loaded for lack of memory (an ImportError or OSError from the loader under a
low ``ulimit -v``, or a MemoryError during an import; any other ImportError is a broken install and
keeps its traceback). Running out of memory on the data (any other MemoryError) is exit 2 (the
input needs more than the limits allow). The
memory budget (``--max-memory``) holds for the one command and is restored after it. Warnings
are ``warning: ...`` lines. Ctrl-C (SIGINT) and SIGTERM both stop the command cleanly (staging
folders removed, ``--out`` untouched): exit 130 and 143.

Options every command has: ``--max-memory SIZE`` (the memory budget, :mod:`neuromap.memory`);
commands that read a recording also take ``--sensor WxH`` (override the file's sensor size) and
``--t0 zero|first`` (frames from t = 0, the default, or from the first event). A command with
``--out`` holds that folder's lock (:class:`neuromap.atomic.OutLock`) while it runs.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import warnings

from neuromap.errors import ToolError, UserError

#: Subcommands, in the order they are listed by --help (module name in neuromap.commands).
COMMANDS = ("synth", "info", "train", "imitate", "validate", "energy", "report", "demo", "sweep", "animate",
            "export", "import")
#: Command -> module in neuromap.commands, where the command name is a Python keyword.
MODULES = {"import": "import_"}
#: Commands that read event recordings (they take --sensor and --t0). Not synth: it renders with its
#: robot's sensor from t = 0, or re-cuts a recording as it is (and refuses both options, saying so).
READERS = ("info", "train", "imitate", "validate")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own usage errors: same one-line contract
        raise UserError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="neuromap", description=__doc__.splitlines()[0])
    from neuromap import __version__

    parser.add_argument("--version", action="version", version=f"neuromap {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        modname = f"neuromap.commands.{MODULES.get(name, name)}"
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # not built yet
            raise
        mod.add_parser(sub)
    for name, p in sub.choices.items():
        p.add_argument("--max-memory", default=None, metavar="SIZE",
                       help="memory budget for data-sized arrays, e.g. 4G (default: $NEUROMAP_MAX_MEMORY or "
                            "half the physical memory, at most 8G)")
        if name in READERS:
            p.add_argument("--sensor", default=None, metavar="WxH",
                           help="sensor size, overriding the file's (default: the file's, else the camera it "
                                "names, else the smallest known sensor holding the events, with a warning)")
            p.add_argument("--t0", default="zero", choices=("zero", "first"),
                           help="time origin of the frames: t = 0 (default) or the first event")
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated()


@contextlib.contextmanager
def _command_context(args, argv):
    """Memory budget, read options, warnings as one line, SIGTERM as Ctrl-C, the --out lock."""
    from neuromap import memory
    from neuromap.events.io import read_options
    from neuromap.atomic import COMMAND, OutLock

    budget = None if args.max_memory is None else memory.parse_size(args.max_memory)
    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if text not in seen:
            seen.add(text)
            print(f"warning: {text}", file=sys.stderr)

    old_term = None
    try:
        old_term = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:   # not the main thread: leave signals alone
        pass
    lock = OutLock(args.out) if isinstance(getattr(args, "out", None), str) else None
    token = COMMAND.set(["neuromap"] + [str(a) for a in (sys.argv[1:] if argv is None else argv)])
    try:
        with memory.limited(budget), warnings.catch_warnings(), \
                read_options(getattr(args, "sensor", None), getattr(args, "t0", "zero") or "zero"):
            warnings.showwarning = show
            if lock is not None:
                lock.acquire()
            yield
    finally:
        if lock is not None:
            lock.release()
        COMMAND.reset(token)
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


#: What the dynamic loader and the OS say when a library cannot be mapped for lack of memory.
_NO_MEMORY_MARKS = ("failed to map segment", "cannot allocate memory", "out of memory")


def _no_memory_cause(exc: BaseException) -> str | None:
    """The line saying why, where ``exc`` (an ImportError or OSError) or an exception it was
    raised from or during is a lack of memory (a MemoryError, errno ENOMEM, or the loader's "failed
    to map segment from shared object" under an address-space limit); else None."""
    import errno

    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        # the line that says it (numpy, for one, wraps the loader's message in a page of advice)
        said = [ln.strip() for ln in str(exc).splitlines() if any(m in ln.lower() for m in _NO_MEMORY_MARKS)]
        if said:
            return said[0][:300]
        if isinstance(exc, MemoryError) or (isinstance(exc, OSError) and exc.errno == errno.ENOMEM):
            return " ".join(str(exc).split())[:300] or type(exc).__name__
        exc = exc.__cause__ or exc.__context__
    return None


def _address_space_limit() -> str:
    """' (address space: N)' where the process has an RLIMIT_AS, else ''."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError):  # pragma: no cover - non-POSIX
        return ""
    if soft == resource.RLIM_INFINITY:
        return ""
    return f" (address space {soft / 2 ** 20:.0f} MiB)"


def _while_importing(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a module was being imported: a module's body (``<module>``)
    is running on its traceback below main() (Python drops the import system's own frames)."""
    tb = exc.__traceback__
    while tb is not None:
        code = tb.tb_frame.f_code
        if code.co_name == "<module>" or code.co_filename.startswith("<frozen importlib"):
            return True
        tb = tb.tb_next
    return False


def _libraries_do_not_fit(cause: str) -> int:
    print(f"error: out of memory loading neuromap's libraries ({cause}): the process's memory limits"
          f"{_address_space_limit()} leave too little for them; raise the limit (ulimit -v)", file=sys.stderr)
    return ToolError.exit_code


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        with _command_context(args, argv):
            rc = args.func(args)
        return int(rc or 0)
    except ToolError as exc:  # a backend failed, a deadline passed: exit 3 (before UserError)
        for line in exc.lines:
            print(f"error: {line}", file=sys.stderr)
        return ToolError.exit_code
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return UserError.exit_code
    except MemoryError as exc:
        if _while_importing(exc):
            return _libraries_do_not_fit(type(exc).__name__)
        print("error: out of memory: the input needs more memory than this machine (or its limits) allow; "
              "a smaller --max-memory makes neuromap refuse such input before it allocates", file=sys.stderr)
        return UserError.exit_code
    except (ImportError, OSError) as exc:
        cause = _no_memory_cause(exc)
        if cause is None:
            raise   # a broken install or a bug: keep the traceback
        return _libraries_do_not_fit(cause)
    except _Terminated:
        print("error: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
