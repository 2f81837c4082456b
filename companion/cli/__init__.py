"""The ``panelsweep`` command line.

Each command group lives in its own module of this package and exposes
``register(subparsers) -> None``; the parser it adds sets ``func`` (``args -> int``) through
``set_defaults``. Modules keep their top-level imports light (argparse only) so that ``--help``
is fast; heavy imports go inside the command function.

Any :class:`mission.errors.PanelsweepError` and every bad argument ends as one line on stderr and
exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mission.errors import PanelsweepError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

# order = order in --help
COMMAND_MODULES = ("arm", "workspace", "plan", "rig", "sim", "fly", "report", "hw")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The ``panelsweep`` parser with every command group of COMMAND_MODULES registered."""
    parser = _Parser(
        prog="panelsweep",
        description="Companion software of a solar-panel-cleaning aerial manipulator.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        # a missing command module is a broken install: fail loudly, never drop the command
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except PanelsweepError as exc:
        lines = str(exc).splitlines() or [type(exc).__name__]
        for line in lines:
            sys.stderr.write(f"panelsweep: error: {line}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("panelsweep: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
