"""Executors: local threads/processes, a Dask LocalCluster and a local Ray give the same
per-run numbers for the same seeds; failures become per-run records (retried first);
workers use the compiled-kernel cache; the cluster recipes' local variants run."""

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rapm.cli.main import main
from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch, run_one, seeded
from rapm.experiments.executors import kernel_cache_status, map_runs
from rapm.experiments.run import Experiment
from rapm.results.tables import load_results
from rapm.simulation.scenario import REALISTIC
from rapm.trajectories import paper_circle

ROOT = Path(__file__).resolve().parents[1]
BASE = Experiment(
    trajectory=paper_circle(duration=0.2),
    controller="coordination",
    controller_options={"map": "pinv"},
    scenario=REALISTIC,
)
N = 6


def _numbers(rows):
    """Every metric of every run, as floats (lists flattened), for exact comparison."""
    out = []
    for r in rows:
        for k in sorted(r):
            v = r[k]
            if isinstance(v, list):
                out.extend(float(x) for x in v)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append(float(v))
    return np.array(out)


@pytest.fixture(scope="module")
def exps():
    return seeded(BASE, N, root_seed=7)


@pytest.fixture(scope="module")
def reference(exps):
    return [run_one(e, i, after=0.05) for i, e in enumerate(exps)]


def test_local_threads_processes_and_serial_agree(exps, reference):
    done = []
    for kw in ({"workers": 1}, {"workers": 2}, {"workers": 2, "backend": "processes"}):
        rows = map_runs(exps, "local", after=0.05, progress=done.append, **kw)
        assert [r["index"] for r in rows] == list(range(N))
        assert [r["seed"] for r in rows] == [e.seed for e in exps]
        np.testing.assert_array_equal(_numbers(rows), _numbers(reference))
    assert sum(done) == 3 * N
    # the batch API's executor option goes the same way
    rows = run_batch(exps, workers=2, after=0.05, executor="local")
    np.testing.assert_array_equal(_numbers(rows), _numbers(reference))
    # different seeds do give different plants (the comparison can fail)
    assert len({r["rms_task_error_m"] for r in reference}) == N


def test_a_failing_run_is_recorded_not_dropped(exps):
    bad = Experiment(mechanism="no_such_machine", trajectory=paper_circle(duration=0.1))
    rows = map_runs([exps[0], bad, exps[1]], "local", workers=2, retries=1, after=0.05)
    assert rows[0]["stable"] and rows[2]["stable"]
    r = rows[1]
    assert r["index"] == 1 and r["stable"] is False and r["attempts"] == 2
    assert r["failure"].startswith("error after 2 attempt(s): MechanismFileError")
    assert "Traceback" in r["error"]


_calls: dict = {}


def _flaky(exp, index, **kw):
    """Fails on its first call for each index, then runs."""
    _calls[index] = _calls.get(index, 0) + 1
    if _calls[index] == 1:
        raise RuntimeError("transient")
    return run_one(exp, index, **kw)


def test_retries_recover_a_transient_failure(exps, reference):
    _calls.clear()
    rows = map_runs(exps[:3], "local", workers=1, retries=1, task=_flaky, after=0.05)
    np.testing.assert_array_equal(_numbers(rows), _numbers(reference[:3]))
    _calls.clear()
    rows = map_runs(exps[:2], "local", workers=1, retries=0, task=_flaky, after=0.05)
    assert all(r["failure"] == "error after 1 attempt(s): RuntimeError: transient" for r in rows)


def test_bad_arguments_are_refused(exps):
    for kw, field in (
        ({"executor": "spark"}, "executor"),
        ({"workers": 0}, "workers"),
        ({"retries": -1}, "retries"),
        ({"executor": "local", "address": "tcp://x:1"}, "address"),
        ({"executor": "ray", "address": "127.0.0.1:1"}, "address"),  # nobody listens
    ):
        with pytest.raises(ParameterError) as e:
            map_runs(exps, **kw)
        assert e.value.field == field


def _sweep_file(tmp_path):
    f = tmp_path / "exp.toml"
    f.write_text(
        (ROOT / "examples" / "paper_coordination_pinv.toml")
        .read_text()
        .replace("duration = 1.4 ", "duration = 0.3 ")
    )
    return f


def test_sweep_cli_on_dask_gives_the_local_table(tmp_path, monkeypatch):
    """The command-line local variant of docs/cluster.md: ``rapm sweep --executor dask``
    (a LocalCluster started and stopped by the command) writes the same per-run numbers
    as ``--executor local``, and nothing outside --out. (Ray: the Python recipe below.)"""
    f = _sweep_file(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    tables = {}
    for ex in ("local", "dask"):
        out = work / ex
        args = ["sweep", str(f), "--grid", "R=0,30", "--seeds", "2", "--after", "0.1"]
        workers = "2" if ex == "local" else "1"  # one worker process starts faster
        assert main([*args, "--executor", ex, "--workers", workers, "--out", str(out)]) == 0
        tables[ex] = load_results(out)
        assert (out / "sweep_heatmap.png").is_file()
    assert sorted(p.name for p in work.iterdir()) == ["dask", "local"]
    metrics = [c for c in tables["local"].columns if c.startswith(("rms_", "max_", "peak_"))]
    assert len(tables["local"]) == 4 and len(metrics) > 10
    for ex in ("dask",):
        pd.testing.assert_frame_equal(
            tables[ex][["seed", "controller.R", *metrics]],
            tables["local"][["seed", "controller.R", *metrics]],
            check_exact=True,
        )
        assert tables[ex].attrs["rapm"]["settings"]["executor"] == ex


def _blocks(lang_tag):
    text = (ROOT / "docs" / "cluster.md").read_text()
    return re.findall(rf"```{lang_tag}\n(.*?)```", text, flags=re.S)


def test_cluster_doc_local_python_variants_run(tmp_path, monkeypatch):
    """docs/cluster.md's Python recipes, local variants, as written."""
    monkeypatch.chdir(tmp_path)
    blocks = _blocks("python local")
    assert len(blocks) == 2  # Dask (dask-jobqueue's local twin) and Ray
    import numba

    kernel_cache_status(run=True)  # this process compiles (and caches) what workers load
    results = []
    for code in blocks:
        ns = {"__name__": "__main__"}
        exec(compile(code, "cluster.md", "exec"), ns)
        rows = ns["rows"]
        assert len(rows) == 8 and all(r["stable"] for r in rows)
        results.append(_numbers(rows))
        # each variant asks workers about their kernel cache (Dask: every one, Ray: one)
        assert len(ns["status"]) in (1, 2)
        for st in ns["status"].values():
            assert st["cache_dir"] == str(numba.config.CACHE_DIR)
            # the closed-loop kernel came from the on-disk cache, never compiled there
            assert st["closed_loop_cache_hits"] >= 1 and st["closed_loop_cache_misses"] == 0
    # Dask and Ray: the same numbers as here
    exps = seeded(Experiment(controller="coordination", controller_options={"map": "pinv"},
                             scenario=REALISTIC), 8, root_seed=0)  # fmt: skip
    local = _numbers([run_one(e, i, after=0.3) for i, e in enumerate(exps)])
    for r in results:
        np.testing.assert_array_equal(r, local)


def test_cluster_doc_slurm_recipe_makes_a_job_script(monkeypatch):
    """The SLURM recipe builds a dask-jobqueue SLURMCluster whose job script starts rapm
    workers (no SLURM here: the script is generated, not submitted)."""
    (code,) = _blocks("python slurm")
    head = code.split("# -- submit --")[0]
    ns = {"__name__": "not_main"}
    exec(compile(head, "cluster.md", "exec"), ns)
    script = ns["cluster"].job_script()
    assert "#SBATCH" in script and "distributed.cli.dask_worker" in script
    ns["cluster"].close()


def test_a_missing_extra_is_one_line(monkeypatch, exps):
    from rapm.experiments.executors import ExecutorNotInstalledError

    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed
    with pytest.raises(ExecutorNotInstalledError, match=r"pip install 'rapm\[ray\]'"):
        map_runs(exps, "ray")
