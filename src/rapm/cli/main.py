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
    "tune",
    "compare",
    "export_mjcf",
    "identify",
    "calibrate",
    "bench",
    "plot",
    "animate",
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


#: Printed on stderr before a command runs with an empty kernel cache (measured cold
#: start of a paper run on the benchmark machine: BENCHMARKS.md, "Start-up").
COMPILE_NOTICE = (
    "rapm: compiling numeric kernels (first run only, ~{} s of CPU, longer on a busy machine; "
    "cached afterwards)"
)
COLD_START_S = "25"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .._cache import cache_is_cold

    if cache_is_cold():
        print(COMPILE_NOTICE.format(COLD_START_S), file=sys.stderr, flush=True)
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
