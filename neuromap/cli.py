"""``neuromap`` command line: a thin wrapper; every subcommand lives in ``neuromap.commands``.

Each command module defines ``add_parser(subparsers)`` (which sets ``func``) and does its work in
the library. Bad input anywhere raises :class:`neuromap.errors.UserError`: it is printed as one
``error: ...`` line on stderr and the process exits with code 2, with no traceback. A failure of
the tool itself (:class:`neuromap.errors.ToolError`: a backend crashed or is missing, a Lava run
passed ``--deadline``) prints one ``error: ...`` line per failure and exits with code 3.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from neuromap.errors import ToolError, UserError

#: Subcommands, in the order they are listed by --help (module name in neuromap.commands).
COMMANDS = ("synth", "info", "train", "imitate", "validate", "energy", "report", "demo", "sweep", "animate")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own usage errors: same one-line contract
        raise UserError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="neuromap", description=__doc__.splitlines()[0])
    from neuromap import __version__

    parser.add_argument("--version", action="version", version=f"neuromap {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"neuromap.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"neuromap.commands.{name}":
                continue  # not built yet
            raise
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        rc = args.func(args)
        return int(rc or 0)
    except ToolError as exc:  # a backend failed, a deadline passed: exit 3 (before UserError)
        for line in exc.lines:
            print(f"error: {line}", file=sys.stderr)
        return ToolError.exit_code
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return UserError.exit_code
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
