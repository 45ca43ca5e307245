"""Tuning: the optimiser beats a dense grid on a cheap synthetic objective within its
stated trial budget, infeasible candidates never win, common random numbers and disjoint
held-out draws, the study resumes exactly, the budget holds on held-out draws of a
short real run, ``rapm tune`` writes a tuned file ``rapm simulate`` reads, and bad input
gets one line, exit 2 and nothing written."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.run import Experiment, load_experiment
from rapm.studies.compare import CompareSpec, beats, mean_ci, run_compare
from rapm.studies.tune import run_tuning
from rapm.studies.tuning import Budget, StudyError, TuneSpec, TuningError, acceptable

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_coordination_pinv.toml"
BOUNDS = ((1.0, 100.0), (10.0, 1000.0), (20.0, 2000.0))


def synthetic(exps, after=0.0, keep_series=False, progress=None, **kw):
    """A cheap stand-in for run_batch: a quadratic bowl in log-gains (minimum at
    R = 20, P = 200, Kd = 500) scaled by a per-draw factor; peak torque grows with P and
    Kd, so a budget of 3 N m cuts the bowl; R >= 60 'diverges'."""
    out = []
    for e in exps:
        o = e.controller_options
        s = e.seed
        u, v, w = math.log(o["R"] / 20), math.log(o["P"] / 200), math.log(o["Kd"] / 500)
        a = 1 + 0.1 * ((s % 7) / 7 - 0.5)
        b = 1 + 0.05 * ((s % 5) / 5 - 0.5)
        rms = 1e-3 * a * (1 + u * u + 0.5 * v * v + w * w + 0.3 * u * v)
        peak = 2.0 * (o["P"] / 100) ** 0.3 * (o["Kd"] / 200) ** 0.5 * b
        stable = o["R"] < 60
        out.append(
            {
                "seed": s,
                "stable": stable,
                "failure": "" if stable else "diverged",
                "rms_tracking_error_rad": [rms] * 3,
                "peak_torque_Nm": [peak, 0.5 * peak, 0.1],
            }
        )
    return out


@pytest.fixture(scope="module")
def base():
    return Experiment(
        controller="coordination",
        controller_options={"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"},
    )


def spec_of(base, optimiser="de-nm", trials=120, seed=0, budget=3.0, **kw):
    return TuneSpec(
        base,
        ("R", "P", "Kd"),
        BOUNDS,
        budget=None if budget is None else Budget("peak_torque", budget),
        seeds=4,
        heldout=4,
        trials=trials,
        optimiser=optimiser,
        optimiser_seed=seed,
        **kw,
    )


@pytest.fixture(scope="module")
def grid_best(base):
    g = run_tuning(spec_of(base, "grid", 11**3), runner=synthetic, sensitivity=False)
    assert len(g.history) == 11**3
    return g.best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tuning_beats_a_dense_grid_within_its_budget(base, grid_best, seed):
    res = run_tuning(spec_of(base, "de-nm", 120, seed), runner=synthetic, sensitivity=False)
    assert len(res.history) == 120  # the stated budget, exactly
    assert res.best.feasible and res.best.budget <= 3.0
    assert res.best.objective <= grid_best.objective
    # the constrained optimum lies on the budget: the unconstrained minimum is over it
    assert res.best.budget > 0.97 * 3.0


def test_infeasible_candidates_never_win(base):
    res = run_tuning(spec_of(base, "sobol", 64), runner=synthetic, sensitivity=False)
    feas = [c for c in res.history if c.feasible]
    bad = [c for c in res.history if not c.feasible]
    assert bad and feas
    assert all(c.params["R"] < 60 and c.budget <= 3.0 for c in feas)
    assert min(c.value for c in bad) > max(c.value for c in feas)
    # the unconstrained minimum is over budget: better raw objective, never chosen
    from rapm.studies.tuning import Evaluator, Study

    spec = spec_of(base, "sobol", 64)
    (c,) = Evaluator(spec, Study(spec), synthetic).evaluate([{"R": 20.0, "P": 200.0, "Kd": 500.0}])
    assert not c.feasible and c.budget > 3.0
    assert max(c.objective_draws) < min(res.best.objective_draws)
    assert c.value > res.best.value


def test_common_draws_and_disjoint_heldout(base):
    s = spec_of(base)
    assert s.seed_values == [e.seed for e in seeded(base, 4, 0)]
    assert not set(s.seed_values) & set(s.heldout_values)
    seen = []

    def spy(exps, **kw):
        seen.append(sorted({e.seed for e in exps}))
        return synthetic(exps, **kw)

    run_tuning(spec_of(base, "sobol", 40), runner=spy, sensitivity=False)
    train = sorted(s.seed_values)
    assert seen[0] == train and seen.count(train) >= len(seen) - 2  # reference + search
    assert sorted(s.heldout_values) in seen


def test_acceptable_prefers_a_verdict():
    assert acceptable({"stable": True})
    assert not acceptable({"stable": True, "ok": False})
    assert not acceptable({"stable": True, "verdict": "saturated"})
    assert acceptable({"stable": False, "verdict": "ok"})


def test_an_interrupted_tuning_resumes_where_it_stopped(base, tmp_path):
    spec = spec_of(base, "de-nm", 60)
    path = tmp_path / "study.jsonl"
    calls = {"n": 0}

    def dies(exps, **kw):
        calls["n"] += 1
        if calls["n"] > 6:
            raise KeyboardInterrupt
        return synthetic(exps, **kw)

    with pytest.raises(KeyboardInterrupt):
        run_tuning(spec, path, runner=dies)
    with open(path, "a") as fh:
        fh.write('{"phase": "search", "tru')  # a line torn by the interruption
    done = [json.loads(x) for x in path.read_text().splitlines()[1:-1]]
    counted = []

    def counts(exps, **kw):
        counted.append(len(exps))
        return synthetic(exps, **kw)

    res = run_tuning(spec, path, runner=counts)
    ref = run_tuning(spec, None, runner=synthetic)
    assert res.best.params == ref.best.params
    assert [c.params for c in res.history] == [c.params for c in ref.history]
    assert res.resumed == len(done) > 0
    n_search = sum(e["phase"] == "search" for e in done)
    assert sum(counted) == res.runs < ref.runs
    assert n_search == len(done) and res.runs == ref.runs - 4 * n_search
    with pytest.raises(StudyError, match="different tuning"):
        run_tuning(spec_of(base, "de-nm", 61), path, runner=synthetic)


def test_no_feasible_candidate_is_an_error(base):
    with pytest.raises(TuningError, match="infeasible"):
        run_tuning(spec_of(base, "sobol", 16, budget=0.01), runner=synthetic)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"params": ("R", "Kp"), "bounds": ((1, 2), (1, 2))}, "controller.Kp"),
        ({"params": ("R", "R"), "bounds": ((1, 2), (1, 2))}, "params"),
        ({"params": ("R",), "bounds": ((3, 2),)}, "bounds.R"),
        ({"objective": "speed"}, "objective"),
        ({"statistic": "q1.5"}, "statistic"),
        ({"optimiser": "magic"}, "optimiser"),
    ],
)
def test_bad_specs_name_the_field(base, kwargs, field):
    kw = {"params": ("R", "P", "Kd"), "bounds": BOUNDS, **kwargs}
    with pytest.raises(ParameterError) as exc:
        TuneSpec(base, **kw)
    assert exc.value.field == field


def test_mean_ci_and_beats_closed_forms():
    m, lo, hi = mean_ci([1.0, 2.0, 3.0])  # sd 1, n 3: Student t with 2 dof in closed form
    t = 0.95 * math.sqrt(2 / (1 - 0.95**2))  # t_{0.975, 2}
    assert m == 2.0 and math.isclose(hi - m, t / math.sqrt(3), rel_tol=1e-9)
    assert math.isclose(m - lo, hi - m, rel_tol=1e-12)
    from rapm.studies.compare import LawRows

    a = LawRows([True, True, False], {"rms_e_a": [1.0, 3.0, 0.0]})
    b = LawRows([True, False, False], {"rms_e_a": [2.0, 9.0, 0.0]})
    assert beats(a, b, "rms_e_a") == pytest.approx(2 / 3)  # wins, wins (b failed), ties
    assert beats(b, a, "rms_e_a") == 0.0


SHORT = """
[experiment]
duration = 0.2
scenario = "realistic"
seed = 3

[trajectory]
kind = "circle"
duration = 0.2

[controller]
kind = "coordination"
R = 30.0
P = 100.0
Kd = 210.0
map = "pinv"
"""


@pytest.fixture
def short(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def test_budget_holds_on_heldout_draws_of_a_real_run(short):
    exp = load_experiment(short)
    spec = TuneSpec(
        exp,
        ("R", "P", "Kd"),
        BOUNDS,
        budget=Budget("peak_torque", "apd-paper"),
        seeds=3,
        heldout=6,
        trials=24,
        margin=0.05,
        after=0.1,
    )
    res = run_tuning(spec, sensitivity=False)
    assert res.best.feasible
    assert res.reference.budget > 0 and res.best.budget <= 0.95 * res.reference.budget
    assert res.heldout.n_ok == res.heldout.n == 6
    assert res.heldout_limit == res.heldout_reference.budget  # APD's own, no margin
    assert res.heldout.budget <= res.heldout_limit
    # the paper's gains break this budget: the tuning had to move
    assert res.start.budget > res.limit


def test_cli_tune_writes_a_tuned_file_and_resumes(short, tmp_path, capsys):
    out = tmp_path / "t"
    argv = [
        "tune",
        str(short),
        "--params",
        "P,Kd",
        "--bounds",
        "P=5:500,Kd=10:1000",
        "--budget",
        "peak_torque<=apd-paper",
        "--seeds",
        "2",
        "--heldout",
        "2",
        "--trials",
        "20",
        "--after",
        "0.1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "tuned.toml",
        "study.jsonl",
        "history.csv",
        "sensitivity.csv",
        "report.md",
        "history.png",
        "sensitivity.png",
        "heldout.png",
        "tune.json",
    } <= names
    assert not list(out.rglob("*partial*"))
    d = json.loads((out / "tune.json").read_text())
    tuned = load_experiment(out / "tuned.toml")
    assert tuned.controller == "coordination" and tuned.controller_options["map"] == "pinv"
    assert tuned.controller_options["P"] == d["tuned_options"]["P"]
    assert tuned.controller_options["R"] == 30.0  # untouched
    assert d["n_trials"] == 20 and d["heldout_budget_holds"] in (True, False)
    capsys.readouterr()
    assert main(argv) == 0
    d2 = json.loads((out / "tune.json").read_text())
    assert d2["runs_this_invocation"] == 0 and d2["tuned_options"] == d["tuned_options"]
    (m,) = run_batch([tuned])  # ready to run as it is
    assert m["stable"]


@pytest.mark.parametrize(
    "args",
    [
        ["--params", "R,,P"],
        ["--params", "1x"],
        ["--params", "Kp"],  # the coordination law has no Kp
        ["--params", "P", "--bounds", "P=5"],
        ["--params", "P", "--bounds", "Kd=1:2"],
        ["--params", "P", "--objective", "speed"],
        ["--params", "P", "--budget", "peak_torque<=0"],
        ["--params", "P", "--budget", "peak_torque<=apd-typo"],
        ["--params", "P", "--budget", "speed<=1"],
        ["--params", "P", "--budget", "peak_torque<=0.001"],  # infeasible: found by running
        ["--params", "P", "--statistic", "median"],
        ["--params", "P", "--trials", "0"],
        ["--params", "P", "--scenario", "windy"],
    ],
)
def test_bad_cli_input_exits_2_with_one_line_and_writes_nothing(short, tmp_path, capsys, args):
    out = tmp_path / "t"
    argv = ["tune", str(short), "--seeds", "1", "--heldout", "1", "--trials", "4"]
    assert main([*argv, *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm tune: error:"), err
    assert not out.exists()


def test_compare_tunes_every_law_on_the_same_draws(base):
    """Two laws through the synthetic runner: both tuned under one budget, one held-out
    set, wins that are complementary fractions."""
    runs = []

    def spy(exps, **kw):
        runs.extend(exps)
        return synthetic(exps, **kw)

    spec = CompareSpec(
        base=base,
        scenarios=("realistic",),
        laws=("coordination_pinv", "coordination_transpose"),
        budget=Budget("peak_torque", 3.0),
        seeds=3,
        heldout=5,
        trials=30,
    )
    res = run_compare(spec, runner=spy)
    tab = res.table("realistic")
    assert set(tab) == {
        f"coordination_{m} {w}" for m in ("pinv", "transpose") for w in ("tuned", "paper")
    }
    w = res.wins("realistic", "rms_e_a")
    a, b = "coordination_pinv tuned", "coordination_transpose tuned"
    assert w[(a, b)] + w[(b, a)] <= 1.0
    assert res.budget_holds("realistic", a) is True
    held = {e.seed for e in runs[-20:]}
    assert held == set(spec.tune_spec("coordination_pinv", spec.scenarios[0]).heldout_values)
    assert np.all(np.isfinite([tab[a]["rms_e_a"][0], tab[b]["rms_e_a"][0]]))
    assert replace(base).controller == "coordination"


@pytest.mark.parametrize("optimiser", ["tpe", "cmaes"])
def test_optuna_samplers_respect_the_budget(base, optimiser):
    pytest.importorskip("optuna")
    res = run_tuning(spec_of(base, optimiser, 40), runner=synthetic, sensitivity=False)
    assert len(res.history) == 40
    assert res.best.feasible and res.best.budget <= 3.0 and res.best.params["R"] < 60
    again = run_tuning(spec_of(base, optimiser, 40), runner=synthetic, sensitivity=False)
    assert again.best.params == res.best.params  # seeded: a study replays exactly
