"""Result sets are whole or absent: staged, manifest last, switched in one step, locked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rapm.cli.main import main
from rapm.errors import OutputBusyError
from rapm.results import resultset
from rapm.results.output import ResultDir, verify_result_set, write_json
from rapm.results.resultset import ResultSetError

SRC = Path(__file__).resolve().parents[1] / "src"
QUICK = ["stability", "--R", "30", "--Ts", "2", "--map", "pinv"]  # one short run


def _write_set(out, files: dict) -> list[str]:
    with ResultDir(out) as rd:
        for name, text in files.items():
            rd.path(name).write_text(text)
        return rd.commit()


def test_commit_switches_the_whole_set_and_the_manifest_lists_it(tmp_path):
    out = tmp_path / "res"
    names = _write_set(out, {"a.md": "one", "metrics.json": "{}"})
    assert names == ["a.md", "metrics.json", "MANIFEST.json"]
    assert sorted(p.name for p in out.iterdir()) == ["MANIFEST.json", "a.md", "metrics.json"]
    man = verify_result_set(out)
    assert man["files"]["a.md"]["bytes"] == 3
    # nothing hidden is left beside it: no lock, no staging folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_a_new_set_replaces_the_old_one_whole(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(resultset, "_exchange", lambda a, b: False)
    out = tmp_path / "res"
    _write_set(out, {"metrics.md": "old", "runs.csv": "old rows"})
    _write_set(out, {"metrics.md": "new"})
    assert sorted(p.name for p in out.iterdir()) == ["MANIFEST.json", "metrics.md"]
    assert (out / "metrics.md").read_text() == "new"  # never a mix of old and new
    verify_result_set(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_an_error_before_commit_leaves_the_old_set_and_nothing_else(tmp_path):
    out = tmp_path / "res"
    _write_set(out, {"metrics.md": "old"})
    with pytest.raises(RuntimeError), ResultDir(out) as rd:
        rd.path("metrics.md").write_text("half")
        raise RuntimeError("interrupted")
    assert (out / "metrics.md").read_text() == "old"
    verify_result_set(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_an_error_leaves_no_new_folder_and_no_parents(tmp_path):
    out = tmp_path / "a" / "b" / "res"
    with pytest.raises(RuntimeError), ResultDir(out):
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_a_second_writer_is_refused_naming_the_first_ones_pid(tmp_path, capsys):
    out = tmp_path / "res"
    with ResultDir(out):
        with pytest.raises(OutputBusyError, match=f"process {os.getpid()}"):
            ResultDir(out)
        rc = main([*QUICK, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    err = [ln for ln in err if not ln.startswith("rapm: compiling")]  # first-run notice
    assert rc == 2 and len(err) == 1 and f"process {os.getpid()}" in err[0]
    assert not out.exists()


def test_a_writer_in_another_process_is_refused_with_its_pid(tmp_path, capsys):
    out = tmp_path / "res"
    ready = tmp_path / "ready"
    code = (
        "import sys, time, pathlib\n"
        "from rapm.results.output import ResultDir\n"
        f"with ResultDir({str(out)!r}) as rd:\n"
        f"    pathlib.Path({str(ready)!r}).write_text('x')\n"
        "    time.sleep(30)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    child = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert child.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        rc = main([*QUICK, "--out", str(out)])
        err = capsys.readouterr().err
        assert rc == 2 and f"process {child.pid}" in err, err
    finally:
        child.kill()
        child.wait()
    # the kernel released the dead writer's lock: the next run goes through and
    # removes the staging folder the killed one left behind
    assert list(tmp_path.glob(".res.staging-*"))
    _write_set(out, {"metrics.md": "next"})
    verify_result_set(out)
    assert not list(tmp_path.glob(".res.*"))


def test_stale_staging_and_old_partial_folders_are_cleaned(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    (out / ".partial-abc").mkdir()  # rapm 0.1's staging, inside the folder
    (out / ".partial-abc" / "fig3.png").write_bytes(b"half")
    (out / "metrics.json").write_text("{}")  # an older, manifest-less result set
    stale = tmp_path / ".res.staging-999999-dead"
    stale.mkdir()
    (stale / "fig4.png").write_bytes(b"half")
    (tmp_path / ".res.old-999999-dead").mkdir()
    _write_set(out, {"metrics.md": "new"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    assert sorted(p.name for p in out.iterdir()) == ["MANIFEST.json", "metrics.md"]


def test_readers_detect_an_incomplete_or_altered_set(tmp_path):
    out = tmp_path / "res"
    _write_set(out, {"metrics.md": "x"})
    (out / "metrics.md").write_text("y")
    with pytest.raises(ResultSetError, match="does not match"):
        verify_result_set(out)
    (out / "metrics.md").unlink()
    with pytest.raises(ResultSetError, match="missing"):
        verify_result_set(out)
    (out / "MANIFEST.json").unlink()
    with pytest.raises(ResultSetError, match="not a complete result set"):
        verify_result_set(out)


def test_identify_writes_through_a_result_set(tmp_path):
    from rapm.identify import default_excitation, synthetic_log
    from rapm.identify.logs import write_log
    from rapm.mechanism import load_mechanism

    m = load_mechanism("shang2009")
    t, qa, tau, _ = synthetic_log(m, default_excitation(m), duration=6.0, seed=1)
    log = write_log(tmp_path / "log.csv", t, qa, tau)
    out = tmp_path / "id"
    argv = ["identify", "--log", str(log), "--mechanism", "shang2009", "--out", str(out)]
    assert main(argv) == 0
    man = verify_result_set(out)
    assert set(man["files"]) == {"identified.json", "identified.toml", "torques.png", "torques.npz"}
    doc = json.loads((out / "identified.json").read_text())
    assert doc["plausibility"]["ratio"] > 0


def test_json_written_through_write_json_has_no_nan(tmp_path):
    with ResultDir(tmp_path / "r") as rd:
        write_json(rd.path("metrics.json"), {"x": float("nan")})
        rd.commit()
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == {"x": None}
