"""``rapm --help``, ``--version`` and argument errors load no heavy module."""

import json
import os
import subprocess
import sys

import pytest

HEAVY = ("numpy", "numba", "matplotlib", "scipy", "tqdm", "mujoco", "rapm.mechanism")

PROBE = """
import json, sys
from rapm.cli.main import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
heavy = [m for m in {heavy!r} if m in sys.modules]
kernels = [m for m in sys.modules if m.startswith("rapm.") and not m.startswith("rapm.cli")
           and m not in ("rapm.errors", "rapm._interrupts", "rapm._cache")]
commands = sorted(m for m in sys.modules if m.startswith("rapm.cli.cmd_"))
print(json.dumps({{"code": code, "heavy": heavy, "rapm": kernels, "commands": commands}}),
      file=sys.stderr)
"""


def _probe(*argv):
    src = os.path.join(os.path.dirname(__file__), "..", "src")
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    p = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    return json.loads(p.stderr.strip().splitlines()[-1]), p


@pytest.mark.parametrize(
    "argv,code",
    [
        (["--help"], 0),
        (["--version"], 0),
        (["bench", "--help"], 0),
        (["simulate", "--help"], 0),
        (["simulate"], 2),  # missing argument
        (["model", "--bogus"], 2),
        (["nosuchcommand"], 2),
    ],
)
def test_no_heavy_import(argv, code):
    out, p = _probe(*argv)
    assert out["code"] == code, p.stderr
    assert out["heavy"] == [], out
    assert out["rapm"] == [], out
    # only the named subcommand's module is imported (rapm --help: none)
    named = [w for w in argv if not w.startswith("-") and w != "nosuchcommand"]
    assert out["commands"] == [f"rapm.cli.cmd_{w}" for w in named], out


def test_the_help_table_is_what_each_command_registers(capsys):
    """``rapm --help`` lists the commands from ``_light.COMMAND_HELP`` without importing
    them: each module registers exactly that name and help, and the full parser (every
    module imported) prints the same command list."""
    import argparse
    import importlib
    from pathlib import Path

    import rapm.cli
    from rapm.cli._light import COMMAND_HELP
    from rapm.cli.main import COMMANDS, build_parser

    # every command module is in the table, and the table names no missing module
    files = {p.stem[4:] for p in Path(rapm.cli.__file__).parent.glob("cmd_*.py")}
    assert set(COMMANDS) == files

    class Sub:
        def __init__(self):
            self.seen = {}

        def add_parser(self, name, **kw):
            self.seen[name] = kw.get("help")
            return argparse.ArgumentParser(prog=name)

    for module in COMMANDS:
        sub = Sub()
        importlib.import_module(f"rapm.cli.cmd_{module}").register(sub)
        assert sub.seen == {COMMAND_HELP[module][0]: COMMAND_HELP[module][1]}
    assert build_parser().format_help() == build_parser(["--help"]).format_help()


def test_help_constants_are_the_librarys():
    from rapm.cli import _light
    from rapm.model.loading import preset_names
    from rapm.simulation.scenario import PARTS
    from rapm.studies.stability import DEFAULT_R, DEFAULT_TS
    from rapm.studies.sweep import DEFAULT_AFTER

    assert _light.SCENARIO_PARTS == PARTS
    from rapm.cli._figargs import STYLES
    from rapm.plots.style import FIGURE_STYLES

    assert STYLES == FIGURE_STYLES
    assert _light.STABILITY_R == DEFAULT_R
    assert _light.STABILITY_TS == DEFAULT_TS
    assert _light.SWEEP_AFTER == DEFAULT_AFTER
    assert _light.preset_names() == preset_names()


def test_lazy_package_names():
    import rapm

    assert rapm.load_mechanism("shang2009").n == 3
    assert "Mechanism" in dir(rapm)
    with pytest.raises(AttributeError):
        rapm.no_such_name  # noqa: B018


def test_main_announces_compiles_while_a_command_runs(monkeypatch, capsys):
    """``rapm`` installs the compile announcer for the command and restores the previous
    reporter after it (what it prints is tests/test_compile_notice.py's)."""
    from rapm import _cache
    from rapm.cli._progress import CompileAnnouncer
    from rapm.cli.main import main

    calls = []
    real = _cache.set_compile_reporter
    monkeypatch.setattr(_cache, "set_compile_reporter", lambda fn: (calls.append(fn), real(fn)))
    before = _cache.compile_reporter()
    assert main(["model", "--dump", "shang2009"]) == 0
    assert len(calls) == 2 and isinstance(calls[0], CompileAnnouncer) and calls[1] is before
    assert _cache.compile_reporter() is before
