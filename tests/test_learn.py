"""``rapm learn`` and :func:`rapm.studies.learn.learn`: the learning curve, the learned
feed-forward and the converged flag, written as one result set; bad input refused in one
line with nothing written."""

import csv
import json

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.experiments.run import Experiment
from rapm.simulation.scenario import IDEAL
from rapm.studies.learn import ilc_experiment, learn

EXPERIMENT = """
[experiment]
scenario = "ideal"
seed = 0
duration = 0.3

[trajectory]
kind = "circle"

[controller]
kind = "ilc"
law = "computed_torque"
law_options = {omega = 100.0}
update = "p"
gamma_p = 200.0
"""


def test_learn_command_writes_the_learning_curve_and_feedforward(tmp_path, capsys):
    f = tmp_path / "exp.toml"
    f.write_text(EXPERIMENT)
    out = tmp_path / "out"
    assert main(["learn", str(f), "--trials", "3", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for name in (
        "learning_curve.csv",
        "learn.json",
        "learn.md",
        "learning_curve.png",
        "feedforward.csv",
        "results.npz",
        "MANIFEST.json",
    ):
        assert name in names, name
    rows = list(csv.DictReader((out / "learning_curve.csv").open()))
    assert [int(r["trial"]) for r in rows] == [1, 2, 3]
    rms = [float(r["rms_joint_error_rad"]) for r in rows]
    assert rms[2] < rms[0]  # the ideal plant: learning helps
    doc = json.loads((out / "learn.json").read_text())
    assert doc["experiment"]["controller_options"]["law"] == "computed_torque"
    assert isinstance(doc["converged"], bool)
    assert doc["rms_ratio_last_first"] == pytest.approx(rms[2] / rms[0])
    ff = np.loadtxt(out / "feedforward.csv", delimiter=",", skiprows=1)
    assert ff.shape == (151, 4) and np.abs(ff[:, 1:]).max() > 0
    np.testing.assert_allclose(ff[:, 0], np.arange(151) * 0.002, atol=1e-9)


def test_learn_api_wraps_any_law_and_its_result(tmp_path):
    exp = Experiment(controller="pd", scenario=IDEAL, duration=0.2)
    wrapped = ilc_experiment(exp, gamma_p=50.0)
    assert wrapped.controller == "ilc"
    assert wrapped.controller_options == {"law": "pd", "law_options": {}, "gamma_p": 50.0}
    res = learn(exp, 2, update="p", gamma_p=50.0)
    assert len(res.rows()) == 2 and res.feedforward.shape == (101, 3)
    assert len(res.runs) == 2 and all(res.stable)
    # the feed-forward learned is what the second trial applied after the first
    assert np.abs(res.runs[1].signals["u_ff"]).max() > 0
    np.testing.assert_array_equal(res.runs[0].signals["u_ff"], 0.0)


@pytest.mark.parametrize("trials", ["0", "-3", "two", "1e9"])
def test_bad_trials_are_one_line_and_nothing_is_written(tmp_path, capsys, trials):
    f = tmp_path / "exp.toml"
    f.write_text(EXPERIMENT)
    out = tmp_path / "out"
    assert main(["learn", str(f), "--trials", trials, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm learn: error: --trials")
    assert not out.exists()


def test_a_bad_learning_option_names_its_field(tmp_path, capsys):
    f = tmp_path / "exp.toml"
    f.write_text(EXPERIMENT.replace('update = "p"', 'update = "q"'))
    out = tmp_path / "out"
    assert main(["learn", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "update" in err[0] and err[0].startswith("rapm learn: error:")
    assert not out.exists()


def test_ilc_wraps_a_python_law_through_its_law_method():
    """A law without a kernel (the installed example's sliding mode) is wrapped too: the
    ILC runs it from Python, adds the feed-forward, and keeps the law's signals."""
    pytest.importorskip("rapm_sliding_mode")
    res = learn(Experiment(controller="sliding_mode", scenario=IDEAL, duration=0.4), 3)
    r = res.runs[-1]
    assert {"s", "u_ff"} <= set(r.signals) and all(res.stable)
    assert res.rms_joint_error_rad[2] < res.rms_joint_error_rad[0]
    np.testing.assert_array_equal(res.runs[0].signals["u_ff"], 0.0)
    assert np.abs(r.signals["u_ff"]).max() > 0  # trial 3 applied what trials 1-2 learned
