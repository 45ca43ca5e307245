"""SIGINT/SIGTERM at any moment: exit 130/143, one line, no traceback, nothing half-written.

Real signals need real processes: each case starts ``python -m rapm.cli.main``,
signals it at a chosen phase (while importing; while computing, i.e. inside the
compiled loop or the batch threads) and checks the exit status, the one line on
stderr, that the output folder is absent (or still holds the previous, complete
result set) and that no staging folder or lock is left behind.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rapm.results.output import verify_result_set

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc")

SRC = Path(__file__).resolve().parents[1] / "src"
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_coordination_pinv.toml"


def _start(argv, cwd):
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    env.pop("RAPM_MAX_SECONDS", None)
    return subprocess.Popen(
        [sys.executable, "-m", "rapm.cli.main", *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(cond, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not cond():
        if proc.poll() is not None:
            pytest.fail(f"finished before the signal: {proc.communicate()}")
        assert time.monotonic() < deadline, "timed out waiting for the phase"
        time.sleep(0.01)


def _importing_numpy(proc) -> bool:
    """numpy's core library is mapped: the process is importing rapm (which imports
    numpy), long before any command runs."""
    try:
        return "_multiarray_umath" in Path(f"/proc/{proc.pid}/maps").read_text()
    except OSError:
        return False


def _finish(proc, signum, timeout=60):
    _, err = proc.communicate(timeout=timeout)
    # without the informational first-run compile notice (an empty kernel cache)
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("rapm: compiling")]
    assert proc.returncode == 128 + signum, (proc.returncode, err)
    assert len(lines) == 1 and "interrupted" in lines[0], err
    assert signal.Signals(signum).name in lines[0]
    assert "Traceback" not in err
    return lines[0]


def _no_leftovers(folder: Path, name: str):
    assert not list(folder.glob(f".{name}.*")), list(folder.iterdir())


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_while_importing(tmp_path, signum):
    proc = _start(["reproduce", "--no-ablation", "--out", "res"], tmp_path)
    _wait_for(lambda: _importing_numpy(proc), proc)
    proc.send_signal(signum)
    _finish(proc, signum)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "signum,seed",
    [(signal.SIGINT, 1), (signal.SIGTERM, 2), (signal.SIGINT, 3)],
    ids=["SIGINT-a", "SIGTERM", "SIGINT-b"],
)
def test_signal_while_computing_keeps_the_previous_set_whole(tmp_path, signum, seed):
    out = tmp_path / "res"
    prev = _start(
        ["stability", "--R", "30", "--Ts", "2", "--map", "pinv", "--out", "res"], tmp_path
    )
    assert prev.wait(timeout=180) == 0, prev.communicate()
    before = verify_result_set(out)
    proc = _start(["reproduce", "--seeds", "40", "--out", "res"], tmp_path)
    _wait_for(lambda: bool(list(tmp_path.glob(".res.staging-*"))), proc)
    time.sleep(random.Random(seed).uniform(0.05, 1.5))  # somewhere in the runs
    proc.send_signal(signum)
    _finish(proc, signum)
    assert verify_result_set(out) == before  # the old set, whole, untouched
    _no_leftovers(tmp_path, "res")


def test_sigint_during_a_threaded_sweep_ends_promptly(tmp_path):
    proc = _start(
        ["sweep", str(EXAMPLE), "--seeds", "200", "--workers", "2", "--out", "sw"], tmp_path
    )
    _wait_for(lambda: bool(list(tmp_path.glob(".sw.staging-*"))), proc)
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _finish(proc, signal.SIGINT)
    assert time.monotonic() - t0 < 15
    assert not (tmp_path / "sw").exists()
    _no_leftovers(tmp_path, "sw")


def test_sigint_8_s_into_a_1000_seed_sweep(tmp_path):
    """Issue 25: it took 13.6 s and left the lock and the staging folder. Now the pool
    does not wait for the runs in flight, and if the clean-up still hangs (numba
    compiling in C) the watchdog removes both before it ends the process."""
    from rapm._interrupts import GRACE_SECONDS

    proc = _start(["sweep", str(EXAMPLE), "--seeds", "1000", "--out", "sw"], tmp_path)
    _wait_for(lambda: bool(list(tmp_path.glob(".sw.staging-*"))), proc)
    time.sleep(8.0)
    if proc.poll() is not None:
        pytest.skip("the sweep finished within 8 s")
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    elapsed = time.monotonic() - t0
    lines = [  # without the compile notices and the progress log lines
        ln for ln in err.strip().splitlines() if not ln.startswith(("rapm: compiling", "sweep"))
    ]
    assert proc.returncode == 130 and lines == ["rapm sweep: interrupted (SIGINT)"], err
    assert elapsed < GRACE_SECONDS + 1.5, elapsed
    assert not (tmp_path / "sw").exists()
    _no_leftovers(tmp_path, "sw")  # neither .sw.lock nor .sw.staging-*


HANGING_CLEAN_UP = """
import time
from rapm import _interrupts
from rapm.results.resultset import ResultDir

with _interrupts.handling("rapm test"):
    with ResultDir("out") as rd:
        rd.path("x.txt").write_text("half")
        try:
            print("ready", flush=True)
            time.sleep(60)
        except KeyboardInterrupt:
            while True:  # a clean-up that hangs (numba compiling in C, a stuck thread)
                time.sleep(0.1)
"""


def test_the_watchdog_removes_the_staging_folder_and_the_lock(tmp_path):
    """When the clean-up after a signal hangs, the watchdog ends the process after
    GRACE_SECONDS: it now removes the staged result set and its lock first (they were
    left behind: issue 25)."""
    from rapm._interrupts import GRACE_SECONDS

    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(
        [sys.executable, "-c", HANGING_CLEAN_UP],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "ready"
    assert list(tmp_path.glob(".out.staging-*")) and (tmp_path / ".out.lock").exists()
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert GRACE_SECONDS - 0.5 < time.monotonic() - t0 < GRACE_SECONDS + 3
    assert "rapm test: interrupted (SIGINT)" in err
    assert not (tmp_path / "out").exists()
    _no_leftovers(tmp_path, "out")
