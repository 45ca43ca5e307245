"""The compile announcement: said exactly when numba compiles (nothing in memory, nothing
in the on-disk cache), before it starts and with its duration after; silent when cached."""

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import rapm._jit as jit
from rapm import _cache
from rapm.cli._progress import CompileAnnouncer

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(not jit.JIT_ENABLED, reason="nothing compiles interpreted")


def _twice(x):
    return 2.0 * x


def _template(x):
    return F(x) + 1.0  # noqa: F821  (bound by specialize)


@pytest.fixture
def events(monkeypatch, tmp_path):
    """The reporter's calls, with numba caching into an empty folder."""
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    got = []
    previous = _cache.compile_reporter()
    _cache.set_compile_reporter(lambda event, what, s: got.append((event, what, s)))
    yield got
    _cache.set_compile_reporter(previous)


def test_reported_once_when_compiled_and_not_when_cached(events):
    inner = jit.kernel(_twice)  # a new dispatcher: this process has compiled nothing of it
    fn = jit.describe(jit.specialize(_template, F=inner), "the tiny loop")
    assert fn(1.5) == 4.0
    # one report for the outermost kernel (the bound kernel compiles inside it)
    assert [(e, w) for e, w, _ in events] == [("start", "the tiny loop"), ("end", "the tiny loop")]
    assert events[1][2] > 0.0
    events.clear()
    assert fn(2.5) == 6.0  # compiled in memory
    assert events == []
    again = jit.kernel(fn.py_func)  # a fresh dispatcher: found in the on-disk cache
    assert again(1.5) == 4.0
    assert events == []
    assert jit.kernel(_twice)(3.0) == 6.0  # unlabelled, also from the disk cache
    assert events == []


def test_unlabelled_and_failed_compiles(events):
    def bad(x):
        return x.no_such_attribute

    jit.kernel(_twice)(1.0)  # a new dispatcher and an empty cache folder: compiles
    assert [e for e, _, _ in events] == ["start", "end"] and events[0][1] is None
    events.clear()
    from numba.core.errors import TypingError

    with pytest.raises(TypingError):
        jit.kernel(bad)(1.0)
    assert [e for e, _, _ in events] == ["start", "failed"]


def test_announcer_lines():
    buf = io.StringIO()
    say = CompileAnnouncer(buf)
    say("start", None, 0.0)
    say("end", None, 1.0)
    say("start", None, 0.0)  # the setup's helpers: one line per process
    say("start", "the closed loop for apd on the rigid plant (bs3)", 0.0)
    say("end", "the closed loop for apd on the rigid plant (bs3)", 8.14)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("rapm: compiling numeric kernels (first run only; cached in ")
    assert lines[1].startswith(
        "rapm: compiling the closed loop for apd on the rigid plant (bs3) (first run only; "
    )
    assert lines[1].endswith(" ... compiled in 8.1 s")


def _simulate(out, cache):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(cache))
    env.pop("RAPM_DISABLE_JIT", None)
    p = subprocess.run(
        [
            *(sys.executable, "-m", "rapm.cli.main", "simulate", "--format", "png"),
            *(str(ROOT / "examples" / "paper_coordination_pinv.toml"), "--out", str(out)),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr
    return p.stderr


def test_cli_announces_a_cold_cache_only(tmp_path):
    """One cold compile (slow: the whole closed loop), then the same command cached."""
    from rapm.experiments.run import Experiment

    cache = tmp_path / "cache"
    err = _simulate(tmp_path / "a", cache)
    line = re.search(
        r"^rapm: compiling the closed loop for coordination\w* on the rigid plant "
        + re.escape(f"({Experiment().integrator}) (first run only; cached in {cache}) ...")
        + r" compiled in \d+\.\d s$",
        err,
        re.MULTILINE,
    )
    assert line, err
    assert err.index("rapm: compiling numeric kernels") < line.start()
    err = _simulate(tmp_path / "b", cache)
    assert "compiling" not in err, err
