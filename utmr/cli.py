"""The ``utmr`` command line: one sub-command per module in :mod:`utmr.commands`.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. A :class:`~utmr.errors.UtmrError`, or an ``OSError`` from the file
system (named with its path), becomes a short message on standard error and exit status 1.
``utmr`` with no command opens the workbench on the built-in phantom.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import utmr.commands

from utmr import __version__
from utmr.errors import UtmrError

# Display order in ``utmr --help``; any other module in utmr/commands is listed after these.
ORDER = ("gui", "demo", "header", "convert", "detect", "bench", "compare", "label")


def command_names() -> list[str]:
    found = {info.name for info in pkgutil.iter_modules(utmr.commands.__path__)}
    return [n for n in ORDER if n in found] + sorted(found.difference(ORDER))


def _load(name: str):
    return importlib.import_module(f"utmr.commands.{name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="utmr",
        description="Workbench for MR-guided guidewire tracking. With no command, opens the "
        "workbench on the built-in synthetic phantom.",
    )
    parser.add_argument("--version", action="version", version=f"utmr {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name in command_names():
        module = _load(name)
        command_parser = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command_parser)
        command_parser.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["gui"])
    try:
        return int(args._run(args) or 0)
    except UtmrError as error:
        print(f"utmr {args.command}: error: {error}", file=sys.stderr)
        return 1
    except OSError as error:  # the file system refused: name the path, no traceback
        path = error.filename2 or error.filename  # a rename's target, else the file at fault
        where = f"{path}: " if path else ""
        print(f"utmr {args.command}: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"utmr {args.command}: interrupted; nothing half-written was left behind", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
