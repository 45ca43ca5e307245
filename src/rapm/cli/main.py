"""Entry point of the ``rapm`` command.

Every subcommand lives in its own module of this package exposing
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Exit statuses (docs/guarantees.md): 0 success, 1 a run that diverged, 2 an error the
user can cause (:class:`rapm.RapmError`: one line on stderr naming the field, the
value and what is allowed, never a traceback; argparse's own errors too), 130 SIGINT,
143 SIGTERM (one line, nothing half-written: see :mod:`rapm._interrupts`).

Imports inside functions, in the CLI: the command table is lazy (``rapm --help`` and
an argument error import no command module, no numpy, numba or plot module:
tests/test_cli_startup.py), so each ``cmd_*`` module imports the library inside its
``run`` (and what only ``--help`` does not need inside ``register``); that is the one
reason for them there and it is not repeated at each import.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import re
import sys
import warnings

from .. import __version__, _cache, _interrupts
from ..errors import ParameterError, RapmError
from ._light import COMMAND_HELP, command_parser
from ._progress import CompileAnnouncer

#: Subcommand modules, in the order ``rapm --help`` lists them.
COMMANDS = tuple(COMMAND_HELP)


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors as one line (and exit status 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n")


def _chosen(argv: list[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is one), or None."""
    names = {COMMAND_HELP[m][0] for m in COMMANDS}
    for word in argv:
        if word == "--":
            return None
        if word in names:
            return word
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``rapm`` parser. Only the subcommand that ``argv`` names (default: every one)
    gets its own arguments, by importing its module; the others are listed by name and
    help alone (``rapm --help`` imports no subcommand module)."""
    parser = _Parser(
        prog="rapm",
        description="Model, simulate, identify and control redundantly actuated "
        "planar parallel manipulators.",
    )
    parser.add_argument("--version", action="version", version=f"rapm {__version__}")
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        metavar="S",
        help="refuse a command whose estimated time exceeds S seconds (default 3600, "
        "or $RAPM_MAX_SECONDS)",
    )
    parser.add_argument(
        "--max-memory",
        type=float,
        default=None,
        metavar="GB",
        help="refuse a command whose estimated memory exceeds GB GiB (default 4, "
        "or $RAPM_MAX_MEMORY_GB)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    chosen = _chosen(argv) if argv is not None else None
    for module in COMMANDS:
        if argv is None or COMMAND_HELP[module][0] == chosen:
            importlib.import_module(f"{__package__}.cmd_{module}").register(sub)
        else:
            command_parser(sub, module)
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _limits_env(args) -> dict:
    """The environment changes that ``--max-seconds``/``--max-memory`` ask for."""
    env = {}
    for opt, name, value in (
        ("--max-seconds", "RAPM_MAX_SECONDS", args.max_seconds),
        ("--max-memory", "RAPM_MAX_MEMORY_GB", args.max_memory),
    ):
        if value is None:
            continue
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(opt, value, "must be a finite number > 0")
        env[name] = repr(value)
    return env


def main(argv: list[str] | None = None) -> int:
    with _interrupts.handling() as h:
        try:
            argv = sys.argv[1:] if argv is None else list(argv)
            parser = build_parser(argv)
            args = parser.parse_args(argv)  # --help, --version, usage errors: SystemExit
            h.label = f"rapm {args.command}"
            # what numba compiles (a cold cache only) is said on stderr as it happens
            reporter = _cache.compile_reporter()
            _cache.set_compile_reporter(CompileAnnouncer())
            saved = {k: os.environ.get(k) for k in ("RAPM_MAX_SECONDS", "RAPM_MAX_MEMORY_GB")}
            try:
                os.environ.update(_limits_env(args))
                try:
                    with _numeric_warnings(h.label), _figure_style(args):
                        code = int(args.func(args) or 0)
                except SystemExit as exc:  # a user's law or module exited: not a result
                    if _interrupts.received is not None:
                        return _interrupted(h.label)
                    print(
                        f"{h.label}: error: SystemExit({exc.code!r}) raised while the command "
                        "ran (by a user's law or module?): a law must raise an exception, "
                        "not exit; nothing was written",
                        file=sys.stderr,
                    )
                    return 2
                except Exception as exc:
                    line = _compile_error(exc)
                    if line is None or _interrupts.received is not None:
                        raise
                    print(f"{h.label}: error: {line}", file=sys.stderr)
                    return 2
                if _interrupts.received is not None:  # a signal a C callback swallowed
                    return _interrupted(h.label)
                return code
            finally:
                _cache.set_compile_reporter(reporter)
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
        except RapmError as exc:
            if _interrupts.received is not None:
                return _interrupted(h.label)
            print(f"{h.label}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except BaseException:
            if _interrupts.received is not None:
                return _interrupted(h.label)
            raise


def _figure_style(args):
    """The ``--style`` the command's figures are saved in (default: screen)."""
    style = getattr(args, "style", None)
    if style in (None, "screen"):
        return contextlib.nullcontext()
    from ..plots.style import figure_style  # here: `rapm --help` imports no plots module

    return figure_style(style)


def _compile_error(exc: BaseException) -> str | None:
    """One line for numba's refusal to compile a kernel (a user's law with a typing
    error: numba's report runs to 80 lines), or None for any other exception."""
    if not type(exc).__module__.startswith("numba"):
        return None
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    reason = next(
        (ln for ln in lines if not ln.startswith(("Failed in", "During:", "File ", "<"))),
        type(exc).__name__,
    )
    sig = next((ln[3:].strip() for ln in lines if ln.startswith(">>>")), "")
    where = ""  # the last place numba names outside numba and rapm: the user's kernel
    for m in re.finditer(r'File "([^"]+)", line (\d+)', str(exc)):
        if "site-packages" not in m[1] and "/rapm/" not in m[1]:
            where = f"at {os.path.basename(m[1])}:{m[2]}"
    what = f"{reason}" + (f" {sig}" if sig and sig not in reason else "")
    at = f" ({where})" if where else ""
    return (
        f"a compiled kernel does not compile: {what}{at}; numba {type(exc).__name__} (run "
        "with NUMBA_DISABLE_JIT=1 to debug the kernel as Python)"
    )


class _numeric_warnings:
    """NumPy's floating-point warnings (``overflow encountered in multiply``: a law or a
    plant diverging) said once, in one line at the end, instead of one per sample."""

    def __init__(self, label: str):
        self.label = label

    def __enter__(self):
        self._catch = warnings.catch_warnings(record=True)
        self.seen = self._catch.__enter__()
        warnings.simplefilter("default")
        return self

    def __exit__(self, *exc):
        seen = list(self.seen)
        self._catch.__exit__(*exc)
        numeric = [
            w
            for w in seen
            if issubclass(w.category, RuntimeWarning) and "encountered in" in str(w.message)
        ]
        for w in seen:  # everything else as Python would have shown it
            if w not in numeric:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        if numeric and exc[0] is None:  # a refusal's one line says enough
            first = numeric[0]
            where = f"{os.path.basename(first.filename)}:{first.lineno}"
            kinds = {str(w.message) for w in numeric}
            more = f" (and {len(kinds) - 1} other kind(s))" if len(kinds) > 1 else ""
            print(
                f"{self.label}: warning: numeric warnings from NumPy: {first.message} at "
                f"{where}{more}; a run diverging says so in its verdict",
                file=sys.stderr,
            )
        return False


def _interrupted(label: str) -> int:
    """One line for the signal received; in the ``rapm`` process, end it now."""
    signum = _interrupts.received
    print(f"{label}: interrupted ({_interrupts._name(signum)})", file=sys.stderr)
    code = _interrupts.exit_status(signum)
    if _interrupts.is_cli_process():  # pragma: no cover - subprocess tests
        # everything staged is already discarded: end now, without waiting for worker
        # threads to finish their runs or for the interpreter's shutdown to run
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
