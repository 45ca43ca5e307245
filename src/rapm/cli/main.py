"""Entry point of the ``rapm`` command.

Every subcommand lives in its own module of this package exposing
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Errors a user can cause (:class:`rapm.RapmError`) end with one line on stderr and
exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..errors import RapmError

#: Subcommand modules, in the order ``rapm --help`` lists them.
COMMANDS = (
    "model",
    "reproduce",
    "simulate",
    "stability",
    "sweep",
    "export_mjcf",
    "identify",
    "bench",
    "run",
    "virtual_robot",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rapm",
        description="Model, simulate, identify and control redundantly actuated "
        "planar parallel manipulators.",
    )
    parser.add_argument("--version", action="version", version=f"rapm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"{__package__}.cmd_{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RapmError as exc:
        print(f"rapm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rapm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
