"""``rapm reproduce``: the files it writes, their structure and their consistency."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rapm.cli.main import main

CONTROLLERS = ("apd", "coordination_transpose", "coordination_pinv")
PER_JOINT = (
    "rms_tracking_error_rad",
    "max_tracking_error_rad",
    "rms_coordination_error_rad",
    "max_coordination_error_rad",
    "rms_torque_Nm",
    "peak_torque_Nm",
)
SCALAR = ("rms_task_error_m", "max_task_error_m", "control_energy")
FILES = (
    "fig3.png",
    "fig4.png",
    "fig5.png",
    "fig6.png",
    "results.npz",
    "runs.parquet",
    "metrics.json",
    "metrics.md",
    "MANIFEST.json",
)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    rc = main(["reproduce", "--out", str(out), "--no-ablation"])
    return rc, out


def test_exit_status_and_files(reproduced):
    rc, out = reproduced
    assert rc == 0
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for name in ("fig3.png", "fig4.png", "fig5.png", "fig6.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # nothing half-written left behind: no .partial file or folder anywhere
    assert not [p for p in out.rglob("*") if "partial" in p.name]


def test_metrics_json_structure(reproduced):
    _, out = reproduced
    d = json.loads((out / "metrics.json").read_text())
    assert isinstance(d["experiment"], dict)
    e = d["experiment"]
    assert e["sample_time"] == 0.002 and e["seed"] == 0
    assert e["trajectory"]["kind"] == "circle" and e["scenario"]["name"] == "ideal"
    assert set(d["controllers"]) == set(CONTROLLERS)
    for name in CONTROLLERS:
        m = d["controllers"][name]
        assert isinstance(m["stable"], bool)
        for k in PER_JOINT:
            assert k in m, (name, k)
            if m["stable"]:
                assert len(m[k]) == 3 and all(math.isfinite(v) for v in m[k]), (name, k)
        for k in SCALAR:
            assert k in m, (name, k)
            if m["stable"]:
                assert isinstance(m[k], float) and math.isfinite(m[k]) and m[k] >= 0
    # strict JSON: no NaN/Infinity anywhere
    json.loads((out / "metrics.json").read_text(), parse_constant=_no_constants)


def _no_constants(name):
    raise AssertionError(f"non-finite constant {name} in metrics.json")


def test_stability_verdicts_and_report(reproduced):
    """Paper gains at 2 ms on the ideal plant: APD and the pinv map are stable, the
    literal transpose map is not (notes section 4); the report says so."""
    _, out = reproduced
    d = json.loads((out / "metrics.json").read_text())
    c = d["controllers"]
    assert c["apd"]["stable"] and c["coordination_pinv"]["stable"]
    assert c["coordination_transpose"]["stable"] is False
    assert c["coordination_transpose"]["failure"]
    md = (out / "metrics.md").read_text()
    assert "coordination_transpose is UNSTABLE" in md
    assert "nan" not in md.lower()


def test_results_npz_is_consistent_with_metrics(reproduced):
    _, out = reproduced
    d = json.loads((out / "metrics.json").read_text())
    z = np.load(out / "results.npz")
    for name in CONTROLLERS:
        n = len(z[f"{name}/t"])
        assert n > 0
        for key in ("qa", "qa_d", "e_a", "eps_a", "tau", "inconsistency"):
            assert z[f"{name}/{key}"].shape == (n, 3), (name, key)
        for key in ("qe", "dqe", "qe_d", "dqe_d", "e_task", "qe_hat"):
            assert z[f"{name}/{key}"].shape == (n, 2), (name, key)
        assert z[f"{name}/closure_residual"].shape == (n,)
        assert bool(z[f"{name}/stable"]) == d["controllers"][name]["stable"]
        np.testing.assert_allclose(np.diff(z[f"{name}/t"]), 0.002, rtol=1e-9)
        m = d["controllers"][name]
        e = z[f"{name}/e_a"]
        np.testing.assert_allclose(m["rms_tracking_error_rad"], np.sqrt((e**2).mean(0)), rtol=1e-9)
        tau = z[f"{name}/tau"]
        assert m["control_energy"] == pytest.approx(np.sum(tau**2) * 0.002, rel=1e-9)
    assert len(z["apd/t"]) == round(1.4 / 0.002) + 1  # the whole run
    assert len(z["coordination_transpose/t"]) < len(z["apd/t"])  # partial data
    json.loads(str(z["settings_json"]))


def test_result_files_share_one_permission_mode(reproduced):
    _, out = reproduced
    modes = {name: (out / name).stat().st_mode & 0o777 for name in FILES}
    assert len(set(modes.values())) == 1, modes


def test_unknown_scenario_exits_2_with_one_line(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--scenario", "windy", "--no-ablation"])
    assert rc == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("rapm reproduce: error:") and "windy" in lines[0]
    assert "Traceback" not in captured.err
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_mujoco_plant_writes_the_same_file_set(reproduced, tmp_path):
    pytest.importorskip("mujoco")
    out = tmp_path / "mj"
    assert main(["reproduce", "--plant", "mujoco", "--no-ablation", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    rigid = json.loads((reproduced[1] / "metrics.json").read_text())
    mj = json.loads((out / "metrics.json").read_text())
    assert mj["experiment"]["plant"] == "mujoco"
    assert set(mj["controllers"]) == set(rigid["controllers"])
    for name, m in mj["controllers"].items():
        assert m["stable"] == rigid["controllers"][name]["stable"], name
        if m["stable"]:
            assert m["max_closure_residual_m"] < 1e-7  # MuJoCo closes the loops itself
    # same physics on both plants: APD's peak joint error agrees to a few per cent
    a = np.array(rigid["controllers"]["apd"]["max_tracking_error_rad"])
    b = np.array(mj["controllers"]["apd"]["max_tracking_error_rad"])
    assert np.max(np.abs(a - b) / a) < 0.05


@pytest.mark.parametrize("args", [["--ramp", "-1"], ["--seeds", "-2"], ["--sample-time", "0"]])
def test_bad_reproduce_arguments_exit_2(tmp_path, capsys, args):
    assert main(["reproduce", "--no-ablation", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm reproduce: error:")


def test_fair_run_respects_the_torque_budget(tmp_path):
    out = tmp_path / "fair"
    assert main(["reproduce", "--no-ablation", "--fair", "--out", str(out)]) == 0
    data = json.loads((out / "metrics.json").read_text())
    fair = data["controllers"]["coordination_pinv_fair"]
    apd = data["controllers"]["apd"]
    setting = data["experiment"]["controllers"]["coordination_pinv_fair"]
    assert fair["stable"]
    assert max(fair["peak_torque_Nm"]) <= max(apd["peak_torque_Nm"]) + 1e-12
    assert 0 < setting["gain_scale"] < 1  # the paper's gains exceed APD's peak torque
    assert setting["P"] == pytest.approx(100.0 * setting["gain_scale"])
    assert setting["Kd"] == pytest.approx(210.0 * setting["gain_scale"])
    assert "coordination_pinv_fair" in (out / "metrics.md").read_text()
