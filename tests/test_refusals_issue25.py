"""Issue #25: every new command refuses bad input cleanly, and every summary tells the truth.

End-to-end through ``rapm.cli.main.main`` with the harness of the bad-input corpus
(tests/test_bad_input_corpus.py): exit status 2, one line ``rapm CMD: error: ...``
naming the field, no traceback, nothing written; the work of every command replaced by a
failure so that a refusal provably comes before it.
"""

from __future__ import annotations

import importlib
import os
import shutil
from pathlib import Path

import pytest

from rapm.cli.main import main
from test_bad_input_corpus import EXAMPLE, _no_work, refused
from test_bad_input_corpus import scratch as _corpus_scratch

ROOT = Path(__file__).resolve().parents[1]

#: The work of the commands issue 25 bounds, where it is defined.
MORE_WORK = [
    ("rapm.studies.tune", "run_tuning"),
    ("rapm.studies.faults", "calibrate"),
    ("rapm.calibration.study", "calibrate_machine"),
    ("rapm.calibration.pipeline", "calibrate_log"),
    ("rapm.plots.animation", "animate"),
]

scratch_base = _corpus_scratch


@pytest.fixture
def scratch(scratch_base, monkeypatch):
    for module, name in MORE_WORK:
        monkeypatch.setattr(importlib.import_module(module), name, _no_work)
    return scratch_base


# ============================================================ bounded work (item 2)
HUGE = "1000000000"

TUNE = ["tune", EXAMPLE, "--params", "R", "--out", "o"]
BOUNDED = [
    ([*TUNE, "--seeds", HUGE], "--trials x --seeds"),
    ([*TUNE, "--trials", HUGE], "--trials x --seeds"),
    ([*TUNE, "--heldout", HUGE], "--trials x --seeds"),
    (["faults", "--seeds", HUGE, "--out", "o"], "--seeds"),
    (["faults", "--seeds", "100000", "--out", "o"], "--seeds"),
    (["calibrate", "--plant", "rigid", "--seeds", HUGE, "--out", "o"], "--seeds"),
    (["calibrate", "--plant", "rigid", "--periods", HUGE, "--out", "o"], "--periods"),
    (
        ["calibrate", "--plant", "rigid", "--close-loop", "--seeds", "100000", "--out", "o"],
        "--seeds",
    ),
]


@pytest.mark.parametrize(
    "argv,field", BOUNDED, ids=[" ".join(map(str, c[0]))[:48] for c in BOUNDED]
)
def test_work_of_every_command_is_bounded(scratch, capsys, argv, field):
    line = refused(capsys, argv, field, scratch)
    assert "estimated" in line and "RAPM_MAX" in line, line


def test_sweep_retries_are_bounded(scratch, capsys):
    refused(capsys, ["sweep", EXAMPLE, "--retries", HUGE, "--out", "o"], "--retries", scratch)
    refused(capsys, ["sweep", EXAMPLE, "--retries", "11", "--out", "o"], "--retries", scratch)


@pytest.fixture(scope="module")
def results_folder(tmp_path_factory):
    """A small result set of `rapm simulate` (0.1 s of the paper's experiment)."""
    d = tmp_path_factory.mktemp("res")
    text = EXAMPLE.read_text().replace("duration = 1.4", "duration = 0.3")
    exp = d / "short.toml"
    exp.write_text(text)
    assert main(["simulate", str(exp), "--out", str(d / "sim")]) == 0
    return d / "sim"


@pytest.fixture
def results(results_folder, scratch):
    """A copy of the result set inside the scratch folder (so `nothing written` covers it)."""
    d = scratch / "in" / "sim"
    shutil.copytree(results_folder, d)
    return d


ANIMATE_WORK = [
    (["--frames", HUGE], "--frames"),
    (["--fps", "1e6"], "--fps"),
    (["--speed", "1e-9"], "--fps / --speed"),
    (["--frames", "100", "--dpi", "1e5"], "--dpi"),
]


@pytest.mark.parametrize("extra,field", ANIMATE_WORK)
def test_animate_frames_are_bounded(scratch, capsys, results, extra, field):
    line = refused(capsys, ["animate", results, *extra, "--out", "a.gif"], field, scratch)
    assert "estimated" in line


@pytest.mark.parametrize(
    "extra,field",
    [(["--fps", "nan"], "--fps"), (["--dpi", "-1"], "--dpi"), (["--frames", "1"], "--frames")],
)
def test_animate_numbers(scratch, capsys, results, extra, field):
    refused(capsys, ["animate", results, *extra, "--out", "a.gif"], field, scratch)


# ================================================ readers and writers of result folders (6)
def _truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _empty(p: Path) -> None:
    p.write_bytes(b"")


def _garble(p: Path) -> None:
    data = bytearray(p.read_bytes())
    for k in range(100, len(data) - 200, 97):  # members' bytes, not the zip directory
        data[k] ^= 0xFF
    p.write_bytes(bytes(data))


def _unlisted(p: Path) -> None:
    """A damaged file, and the manifest removed: the reader's own check must hold."""
    _truncate(p)
    (p.parent / "MANIFEST.json").unlink()


def _garbled_unlisted(p: Path) -> None:
    _garble(p)
    (p.parent / "MANIFEST.json").unlink()


DAMAGE = {
    "truncated": _truncate,
    "empty": _empty,
    "garbled": _garble,
    "no-manifest": _unlisted,
    "garbled-no-manifest": _garbled_unlisted,
}


@pytest.mark.parametrize("how", sorted(DAMAGE))
@pytest.mark.parametrize("command", ["animate", "plot"])
def test_a_damaged_results_npz_is_refused(scratch, capsys, results, command, how):
    DAMAGE[how](results / "results.npz")
    argv = [command, results, "--out", "a.gif" if command == "animate" else "figs"]
    line = refused(capsys, argv, "results.npz", scratch)
    if "no-manifest" not in how:  # the manifest catches it first
        assert "MANIFEST.json" in line


def test_plot_refuses_a_results_npz_that_no_longer_matches_its_manifest(
    scratch, capsys, results, results_folder
):
    # a valid results.npz of another run, copied over this one: readable, but not this set
    from rapm.results.load import load_runs

    runs, settings = load_runs(results)
    from rapm.results.output import write_npz

    write_npz(results / "results.npz", {"apd": runs[next(iter(runs))]}, settings)
    line = refused(capsys, ["plot", results, "--out", "figs"], "does not match", scratch)
    assert "MANIFEST.json" in line
    refused(capsys, ["animate", results, "--out", "a.gif"], "does not match", scratch)


def test_plot_into_the_folder_itself_twice(results, capsys):
    """Redrawing into DIR changes its figures, not its data: a second plot still reads it."""
    for _ in range(2):
        assert main(["plot", str(results), "--format", "png", "--dpi", "30"]) == 0, (
            capsys.readouterr().err
        )


def _readonly(base: Path) -> Path:
    d = base / "ro"
    d.mkdir()
    d.chmod(0o555)
    return d


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
@pytest.mark.parametrize("command", ["animate", "plot"])
def test_a_read_only_out_is_refused(scratch, capsys, results, command):
    ro = _readonly(scratch / "in")
    target = ro / ("a.gif" if command == "animate" else "figs")
    refused(capsys, [command, results, "--out", target], "not writable", scratch)
    if command == "plot":
        refused(capsys, [command, results, "--out", ro], "not writable", scratch)


@pytest.mark.parametrize(
    "command,out,why",
    [
        ("plot", "file.txt", "is a file"),
        ("plot", "file.txt/figs", "is a file"),
        ("animate", "folder", "is a folder"),
        ("animate", "file.txt/a.gif", "is a file"),
        ("animate", "a.avi", "must end in"),
    ],
)
def test_an_out_that_is_a_file_or_a_folder_is_refused(scratch, capsys, results, command, out, why):
    (scratch / "work" / "file.txt").write_text("x")
    (scratch / "work" / "folder").mkdir()
    refused(capsys, [command, results, "--out", out], why, scratch)
