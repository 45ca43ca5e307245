"""``python -m rapm._warm`` (make run's set-up): after it, a fresh process's paper run
compiles nothing (every kernel it needs comes from the on-disk cache)."""

import os
import subprocess
import sys

CHECK = """
from rapm._cache import set_compile_reporter
events = []
set_compile_reporter(lambda event, what, s: events.append((event, what)))
from rapm.studies.bench import paper_experiment
from rapm.experiments.run import run
from rapm.simulation.scenario import IDEAL
r = run(paper_experiment())
r2 = run(paper_experiment(scenario=IDEAL, controller="apd", controller_options={}))
assert r.stable and r2.stable
print(len(events))
"""


def _env(cache):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    return dict(env, NUMBA_CACHE_DIR=str(cache))


def test_after_warming_a_paper_run_compiles_nothing(tmp_path):
    cache = tmp_path / "warm"
    w = subprocess.run(
        [sys.executable, "-m", "rapm._warm"], env=_env(cache), capture_output=True, text=True
    )
    assert w.returncode == 0, w.stderr
    assert "cached" in w.stderr
    c = subprocess.run(
        [sys.executable, "-c", CHECK], env=_env(cache), capture_output=True, text=True
    )
    assert c.returncode == 0, c.stderr
    assert c.stdout.split()[-1] == "0"
