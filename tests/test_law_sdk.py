"""A user's law is as first class as a built-in: named in an experiment file (by entry
point or import path), run by simulate, swept, batched, torque-matched, with its
signals and settings in the result files. Uses the two example packages in examples/
(installed by ``make test``)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.control import available, resolve
from rapm.control.registry import ControllerError, check_interface
from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.run import Experiment, load_experiment, run
from rapm.simulation.scenario import REALISTIC

pytest.importorskip("rapm_sliding_mode")
pytest.importorskip("rapm_adaptive_friction")

EXAMPLES = __import__("pathlib").Path(__file__).parents[1] / "examples"


def test_the_installed_laws_are_listed_beside_the_builtins():
    names = available()
    for n in ("apd", "coordination", "computed_torque", "pd", "sliding_mode", "adaptive_friction"):
        assert n in names
    with pytest.raises(ParameterError, match="did you mean 'sliding_mode'"):
        resolve("sliding_mod")


def test_batch_api_runs_a_registered_law_and_equals_single_runs():
    base = Experiment(controller="adaptive_friction", scenario=REALISTIC, duration=0.3)
    exps = seeded(base, 4, root_seed=1)
    rows = run_batch(exps, workers=2, keep_series=True)
    for e, row in zip(exps, rows, strict=True):
        alone = run(e)
        np.testing.assert_array_equal(row["result"].tau, alone.tau)
        assert row["seed"] == e.seed and row["stable"] == alone.stable
    py = run_batch([replace(exps[0], controller="sliding_mode")], workers=1)
    assert py[0]["stable"]


def test_simulate_and_sweep_a_registered_law_from_its_experiment_file(tmp_path, capsys):
    f = EXAMPLES / "adaptive_friction_law" / "experiment.toml"
    out = tmp_path / "sim"
    assert main(["simulate", str(f), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["experiment"]["controller"] == "adaptive_friction"
    assert m["experiment"]["controller_settings"]["theta0_scale"] == 0.5
    with np.load(out / "results.npz", allow_pickle=False) as z:
        assert z["adaptive_friction/signal/Fc_hat"].shape == (701, 3)
        units = json.loads(str(z["adaptive_friction/signal_units_json"]))
        assert units["Fc_hat"] == "N m" and units["qe_hat"] == "m"
    sw = tmp_path / "sweep"
    argv = ["sweep", str(f), "--grid", "Lambda=40,80", "--grid", "gamma_coulomb=5,40"]
    assert main([*argv, "--scenario", "realistic", "--seeds", "4", "--out", str(sw)]) == 0
    cells = json.loads((sw / "sweep.json").read_text())["cells"]
    assert len(cells) == 4 and all(c["n_runs"] == 4 for c in cells)


def test_fair_rule_scales_a_registered_laws_gains(tmp_path):
    f = EXAMPLES / "sliding_mode_law" / "experiment.toml"
    exp = load_experiment(f)
    tmp = tmp_path / "hot.toml"
    # a stiff variant uses more torque than APD: the rule must scale it down
    tmp.write_text(f.read_text().replace("K = 200.0", "K = 2000.0"))
    out = tmp_path / "fair"
    assert main(["simulate", str(tmp), "--fair", "--out", str(out)]) == 0
    fair = json.loads((out / "metrics.json").read_text())["fair"]
    assert fair["scaled"] == ["K", "Ks"] and 0 < fair["gain_scale"] < 1
    peak = max(
        json.loads((out / "metrics.json").read_text())["controllers"]["sliding_mode"][
            "peak_torque_Nm"
        ]
    )
    assert peak <= fair["peak_limit_Nm"] + 1e-9
    assert exp.controller == "sliding_mode"


def test_fair_rule_raises_a_soft_laws_gains_and_shows_the_baseline(tmp_path):
    """Issue 25: --fair only ever scaled gains down, so a law using less torque than APD
    was compared below its share; and the APD baseline was left out of its output."""
    f = EXAMPLES / "sliding_mode_law" / "experiment.toml"
    tmp = tmp_path / "soft.toml"
    text = f.read_text().replace("K = 200.0", "K = 20.0")
    assert text != f.read_text()
    tmp.write_text(text)
    out = tmp_path / "fair"
    assert main(["simulate", str(tmp), "--fair", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    fair = doc["fair"]
    assert fair["gain_scale"] > 1 and fair["direction"] == "raised"
    law = max(doc["controllers"]["sliding_mode"]["peak_torque_Nm"])
    base = doc["controllers"][fair["reference_run"]]
    assert law <= fair["peak_limit_Nm"] + 1e-9
    assert max(base["peak_torque_Nm"]) == pytest.approx(fair["peak_limit_Nm"], rel=1e-12)
    # at most 2^-14 of the bracket below the limit: the law got (nearly) its full share
    assert law > 0.9 * fair["peak_limit_Nm"]
    from rapm.results.load import load_runs

    runs, _ = load_runs(out)
    assert set(runs) == {"sliding_mode", fair["reference_run"]}
    assert fair["reference_run"] in (out / "metrics.md").read_text()


def test_interface_check_says_what_is_missing():
    class NoSignals:
        name = "x"

        def __init__(self, model, trajectory, sample_time):
            pass

        def reset(self, qa):
            pass

        def step(self, k, t, qa):
            return np.zeros(3)

    with pytest.raises(ControllerError, match="missing signals"):
        check_interface(NoSignals, "m:NoSignals")


def test_a_registered_law_is_drawn_in_its_own_colour_and_label(tmp_path):
    from rapm.plots.paper import _style
    from rapm.results.load import load_runs

    r = run(Experiment(controller="sliding_mode", duration=0.05))
    assert (r.label, r.color) == ("sliding mode", "#8c564b")
    kw = _style(r.controller, r)
    assert kw["color"] == "#8c564b" and kw["label"] == "sliding mode"
    out = tmp_path / "s"
    assert main(["simulate", str(EXAMPLES / "sliding_mode_law" / "experiment.toml"),
                 "--out", str(out)]) == 0  # fmt: skip
    runs, _ = load_runs(out)
    (back,) = runs.values()
    assert back.color == "#8c564b" and back.signals["s"].shape[1] == 2
