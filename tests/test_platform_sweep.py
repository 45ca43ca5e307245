"""`rapm sweep` on a platform machine: every run of a sweep on the 4-RRR equals the same
experiment run alone (the batch/lock-step path against :func:`rapm.experiments.run.run`),
and the command writes its table."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from rapm.cli.main import main
from rapm.experiments.run import load_experiment, run
from rapm.simulation.result import metrics
from rapm.studies.sweep import Sweep, run_sweep

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "4rrr_apd_circle.toml"


def _base():
    exp = load_experiment(EXAMPLE)
    return replace(exp, duration=0.3)


def test_sweep_runs_equal_the_runs_alone():
    sw = Sweep(_base(), {"Kp": [20000.0, 35000.0]}, ("realistic",), seeds=2, after=0.1)
    res = run_sweep(sw, workers=1, keep_runs=True)
    assert len(res.records) == 4
    for (_, exp), rec in zip(sw.experiments(), res.records, strict=True):
        alone = metrics(run(exp), after=0.1)
        assert rec["stable"] and alone["stable"]
        for key in ("max_task_error_m", "rms_task_error_m", "max_orientation_error_rad"):
            np.testing.assert_allclose(rec[key], alone[key], rtol=1e-12, atol=0)


def test_sweep_command_on_a_platform(tmp_path):
    p = tmp_path / "exp.toml"
    p.write_text(EXAMPLE.read_text().replace("duration = 1.4", "duration = 0.3"))
    out = tmp_path / "o"
    args = ["sweep", str(p), "--grid", "Kv=200,300", "--scenario", "ideal", "--after", "0.1"]
    assert main([*args, "--workers", "1", "--out", str(out)]) == 0
    assert (out / "sweep.csv").exists() and (out / "sweep.md").exists()
