"""The per-run Parquet table: one row per run with the documented columns, loaded back
by load_results into pandas with the values the runs returned."""

import math

import numpy as np
import pytest

from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.run import Experiment
from rapm.results.tables import ResultsError, load_results, write_runs
from rapm.simulation.scenario import REALISTIC
from rapm.trajectories import paper_circle


def test_batch_table_round_trip(tmp_path):
    base = Experiment(
        trajectory=paper_circle(duration=0.15),
        controller="coordination",
        controller_options={"map": "pinv", "R": 20.0},
        scenario=REALISTIC,
    )
    exps = seeded(base, 3, root_seed=1)
    rows = run_batch(exps, workers=1, after=0.05)
    write_runs(tmp_path / "runs.parquet", exps, rows, {"note": "test"})
    df = load_results(tmp_path)  # a folder
    assert len(df) == 3 and df.attrs["rapm"] == {"note": "test"}
    # settings, seed, verdicts
    assert list(df["seed"]) == [e.seed for e in exps]
    assert list(df["index"]) == [0, 1, 2]
    assert set(df["controller"]) == {"coordination"} and set(df["scenario"]) == {"realistic"}
    assert list(df["controller.R"]) == [20.0] * 3 and list(df["controller.map"]) == ["pinv"] * 3
    assert list(df["trajectory"]) == ["circle"] * 3
    assert df["trajectory.center_1"].iloc[0] == 0.29 and df["trajectory.duration"].iloc[0] == 0.15
    assert df["scenario.delay_samples"].iloc[0] == 1
    assert df["stable"].dtype == bool and df["stable"].all()
    assert (df["failure"] == "").all() and (df["error"] == "").all()
    # metrics: scalars as they are, per-joint lists as _1.._n
    for i, r in enumerate(rows):
        assert df["rms_task_error_m"].iloc[i] == r["rms_task_error_m"]
        for j in range(3):
            assert df[f"rms_tracking_error_rad_{j + 1}"].iloc[i] == r["rms_tracking_error_rad"][j]
            assert df[f"peak_torque_Nm_{j + 1}"].iloc[i] == r["peak_torque_Nm"][j]
    assert "rms_tracking_error_rad_4" not in df.columns
    assert df["window_start_s"].iloc[0] == 0.05
    # a file path works too, and str paths
    assert len(load_results(str(tmp_path / "runs.parquet"))) == 3


def test_error_rows_and_missing_table(tmp_path):
    exp = Experiment(trajectory=paper_circle(duration=0.1))
    rec = {"index": 0, "seed": 0, "stable": False, "failure": "error after 2 attempt(s): X: y",
           "error": "Traceback ...", "attempts": 2}  # fmt: skip
    write_runs(tmp_path / "t.parquet", [exp], [rec])
    df = load_results(tmp_path / "t.parquet")
    assert not df["stable"].iloc[0] and df["error"].iloc[0] == "Traceback ..."
    assert df["attempts"].iloc[0] == 2
    assert "rms_task_error_m" not in df.columns or math.isnan(df["rms_task_error_m"].iloc[0])
    with pytest.raises(ResultsError, match=r"no runs\.parquet"):
        load_results(tmp_path / "nothing")


def test_simulate_writes_a_table(tmp_path):
    from rapm.cli.main import main

    f = tmp_path / "e.toml"
    f.write_text(
        '[experiment]\nscenario = "ideal"\n[trajectory]\nkind = "circle"\nduration = 0.2\n'
        '[controller]\nkind = "apd"\n'
    )
    assert main(["simulate", str(f), "--out", str(tmp_path / "o"), "--format", "svg"]) == 0
    df = load_results(tmp_path / "o")
    assert list(df["run"]) == ["apd"] and df["duration"].iloc[0] == 0.2
    npz = np.load(tmp_path / "o" / "results.npz")
    assert df["max_task_error_m"].iloc[0] == pytest.approx(
        np.max(np.linalg.norm(npz["apd/e_task"], axis=1)), rel=1e-12
    )


def test_the_run_table_shows_the_one_verdict_not_stable_yes():
    """Issue 25: a run table said `stable: yes` beside 50 N m of chattering torque; the
    table's column is now the run's verdict, the word its verdict column elsewhere uses."""
    from rapm.results.report import metrics_table

    row = {
        "stable": True,
        "verdict": "chattering",
        "rms_tracking_error_rad": [1e-3] * 3,
        "max_tracking_error_rad": [2e-3] * 3,
        "rms_coordination_error_rad": [1e-4] * 3,
        "max_coordination_error_rad": [2e-4] * 3,
        "rms_task_error_m": 1e-3,
        "max_task_error_m": 2e-3,
        "rms_torque_Nm": [20.0] * 3,
        "peak_torque_Nm": [50.0] * 3,
        "control_energy": 10.0,
    }
    text = metrics_table({"law": row, "apd": {**row, "verdict": "ok"}})
    assert "| verdict |" in text and "| stable |" not in text
    assert "| law | chattering |" in text and "| apd | ok |" in text
    assert "yes" not in text
    failed = metrics_table({"x": {"stable": False, "rms_tracking_error_rad": None}})
    assert "| x | DIVERGED |" in failed
