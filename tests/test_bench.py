"""``rapm bench --quick`` runs and writes every figure (a smoke test, not a timing)."""

import json

from rapm.cli.main import main
from rapm.studies.bench import TARGETS


def test_bench_quick_writes_the_keys(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    for key in (
        *TARGETS,
        "paper_run_python_engine_ms",
        "mujoco_run_ms",
        "mujoco_ratio_range",
        "mujoco_ratio_step_selection",
        "per_sample_split_us",
        "machine",
        "versions",
        "targets_met",
    ):
        assert key in res, key
    assert res["quick"] is True and res["fast_equals_python"] is True
    assert res["machine"]["nproc"] >= 1 and res["versions"]["numba"]
    for key in ("controller_step_us", "model_eval_us", "paper_run_ms", "batch_runs_per_s"):
        assert res[key] > 0
    mc = res["mujoco_comparison"]
    if "ratio_range" in mc:  # MuJoCo installed: the range brackets every defined ratio
        lo, hi = mc["ratio_range"]
        assert "RK4/7" in mc["mujoco"] or res["quick"]
        assert mc["ratio_definition"] and mc["mujoco_step_selection"]
        for k in ("ratio_same_integrator", "ratio_matched_accuracy", "ratio_step_selection"):
            assert mc[k] is None or lo <= mc[k] <= hi
    assert "controller_step_us" in capsys.readouterr().out
