"""A law carries its own metadata (label, colour, line style, search space, variants,
references) and everything else reads it through the registry: a user's law in its own
package is compared and swept by kind from the CLI like a built-in, and nothing outside
``control/`` keeps a table of the built-in laws.

``rapm compare`` tells the truth: a run with the reference's own gains holds the budget
it defines (up to the documented relative tolerance), the held-out intervals of
non-negative figures are never negative, a law with no feasible candidate is listed,
and a doubled law or an unbounded comparison is refused before anything is written."""

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.control import APD, Coordination
from rapm.control.law import check_metadata
from rapm.control.registry import (
    BUILTINS,
    ControllerError,
    check_interface,
    comparable,
    entries,
    reference,
    resolve,
    variant,
)
from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch
from rapm.experiments.run import load_experiment
from rapm.studies.compare import (
    COMPARED,
    CompareResult,
    CompareSpec,
    LawRows,
    mean_ci,
    mean_ci_positive,
    run_compare,
)
from rapm.studies.sweep import Sweep, run_scalars
from rapm.studies.tuning import BUDGET_RTOL, Budget, run_draws, scalar

SRC = Path(__file__).resolve().parents[1] / "src" / "rapm"

SHORT = """
[experiment]
duration = 0.2
scenario = "ideal"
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


# ----------------------------------------------------------------- the metadata
def test_builtin_metadata_is_well_formed_and_the_references_lie_in_the_search_space():
    for kind in BUILTINS:
        cls = resolve(kind)
        check_metadata(cls)
        space = cls.search_space
        for ref in cls.references.values():
            for name, value in ref.items():
                if name in space:  # the paper's gains are inside the box tuned over
                    lo, hi = space[name]
                    assert lo < value < hi, (kind, name)
        for opts in cls.variants.values():  # a variant's options build the law
            cls.Params.make(**opts)


class _Bad(APD):
    name = "bad"


class _NothingToTune(APD):
    name = "nothing"
    search_space: ClassVar = {}
    fair_gains = ()


@pytest.mark.parametrize(
    ("attr", "value", "field"),
    [
        ("search_space", {"Kp": (10.0, 1.0)}, "search_space['Kp']"),
        ("search_space", {"Kp": (1.0, math.inf)}, "search_space['Kp']"),
        ("search_space", {"Kq": (1.0, 2.0)}, "search_space"),
        ("variants", {"x": {"map": "pinv"}}, "variants['x']"),
        ("references", {"paper": [1, 2]}, "references['paper']"),
        ("variant_looks", {"x": {"colour": "red"}}, "variant_looks['x']"),
        ("label", 5, "label"),
    ],
)
def test_malformed_metadata_is_refused_naming_the_attribute(monkeypatch, attr, value, field):
    monkeypatch.setattr(_Bad, attr, value)
    with pytest.raises(ParameterError) as exc:
        check_metadata(_Bad)
    assert exc.value.field == f"_Bad.{field}"
    with pytest.raises(ControllerError, match=re.escape(f"_Bad.{field}")):
        check_interface(_Bad, "bad")


def test_entries_variants_and_references_come_from_the_laws():
    rows = entries("coordination")
    assert [(e.name, dict(e.options)) for e in rows] == [
        (f"coordination_{v}", dict(o)) for v, o in Coordination.variants.items()
    ]
    assert [e.name for e in entries("coordination_pinv")] == ["coordination_pinv"]
    assert variant("coordination_transpose") == ("coordination", {"map": "transpose"})
    assert variant("apd") == ("apd", {})
    assert reference("apd-paper") == ("apd", dict(APD.references["paper"]))
    # '-' for '_' in the name, as the budget was spelled before
    assert reference("computed-torque-default") == reference("computed_torque-default")
    with pytest.raises(ParameterError, match="apd-paper"):
        reference("apd-nonsense")
    assert comparable() == [k for k in BUILTINS if resolve(k).search_space]
    with pytest.raises(ParameterError, match="coordination"):
        entries("coordination_cubic")


def test_no_table_of_the_builtin_laws_outside_control():
    """The modules that kept the three tables (and the short labels) name no built-in
    law any more: they read the laws' class attributes."""
    names = [resolve(k).name for k in BUILTINS]
    for rel in ("plots/style.py", "plots/tuning.py", "studies/compare.py", "studies/tuning.py"):
        code = (SRC / rel).read_text()
        code = re.sub(r'""".*?"""', "", code, flags=re.S)  # docstrings may give examples
        code = re.sub(r"#.*", "", code)
        for n in names:
            hits = re.findall(rf"[\"']{n}(?:_\w+)?[\"']", code)
            assert not hits, (rel, hits)


# ------------------------------------------------------------ compare's truths
def _result(values: dict, limit: float, budget=3.0) -> CompareResult:
    spec = CompareSpec(
        scenarios=("realistic",),
        laws=("coordination_pinv",),
        budget=Budget("peak_torque", budget),
        seeds=2,
        heldout=len(next(iter(values.values()))),
        trials=2,
    )
    res = CompareResult(spec)
    res.heldout["realistic"] = {
        row: LawRows([True] * len(v), dict.fromkeys(COMPARED, v)) for row, v in values.items()
    }
    res.limits["realistic"] = limit
    res.tuned["realistic"] = {"coordination_pinv": "no candidate met the budget"}
    return res


def test_the_references_own_gains_hold_its_budget_up_to_the_tolerance():
    lim = 3.0
    same = [lim * (1 + 1e-15), lim * (1 + 1e-15)]  # 3e-15 N m of rounding above the limit
    over = [lim * (1 + 1e3 * BUDGET_RTOL)] * 2
    res = _result({"a tuned": same, "b paper": [lim, lim], "c tuned": over}, lim)
    assert res.budget_holds("realistic", "a tuned") is True
    assert res.budget_holds("realistic", "b paper") is True
    assert res.budget_holds("realistic", "c tuned") is False


def test_heldout_intervals_of_a_non_negative_figure_are_never_negative():
    skewed = [1e-3, 1e-3, 2e-3, 1.0]  # one bad draw among four good ones
    _, lo, _ = mean_ci(skewed)
    assert lo < 0  # what the Student-t interval printed
    res = _result({"x tuned": skewed}, 10.0)
    for v in res.table("realistic")["x tuned"].values():
        if isinstance(v, tuple):
            mean, lo, hi = v
            assert min(skewed) <= lo <= mean <= hi <= max(skewed)


@pytest.mark.parametrize(
    ("draw", "mu", "floor"),
    [
        (lambda r: r.gamma(5.0, 1.0, 10), 5.0, 0.90),
        (lambda r: r.lognormal(0.0, 1.0, 10), math.exp(0.5), 0.78),
    ],
)
def test_the_bootstrap_interval_covers_as_often_as_student_t(draw, mu, floor):
    """Coverage of the 95 % interval of the mean of ten draws (gamma, and a heavily
    skewed log-normal where every interval under-covers), against the Student-t
    interval's on the same draws: as often within 3 points, never below zero."""
    rng = np.random.default_rng(7)
    ours = theirs = 0
    trials = 300
    for _ in range(trials):
        a = draw(rng)
        _, lo, hi = mean_ci_positive(a)
        _, tlo, thi = mean_ci(a)
        assert lo >= a.min() > 0
        ours += lo <= mu <= hi
        theirs += tlo <= mu <= thi
    assert ours / trials >= max(floor, theirs / trials - 0.03)
    assert all(math.isnan(x) for x in mean_ci_positive([2.0])[1:])


def test_a_law_with_no_feasible_candidate_is_listed_not_dropped():
    from rapm.results.compare_report import compare_md, compare_summary

    res = _result({"coordination_pinv paper": [1.0, 1.1]}, 3.0)
    md = compare_md(res, "rapm compare")
    assert "| coordination_pinv tuned | **none feasible** |" in md
    assert "no candidate met the budget" in md
    held = compare_summary(res)["realistic"]["heldout"]
    assert held["coordination_pinv tuned"] == {"infeasible": "no candidate met the budget"}


def test_compare_refuses_a_doubled_law_and_unbounded_work(short, tmp_path, capsys):
    base = ["compare", "--experiment", str(short), "--scenario", "realistic"]
    cases = [
        ["--laws", "apd,apd"],
        ["--laws", "apd,rapm.control.apd:APD"],
        ["--laws", f"apd,{__name__}:_NothingToTune"],  # no search space, no fair gains
        ["--laws", "nope"],
        ["--seeds", "100000000"],
    ]
    for extra in cases:
        out = tmp_path / "c"
        assert main([*base, *extra, "--out", str(out)]) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        err = [x for x in err if not x.startswith("rapm: compiling")]  # a cold cache's notice
        assert len(err) == 1 and err[0].startswith("rapm compare: error:"), (extra, err)
        assert not out.exists()


# ------------------------------------------------- a user's law, from the CLI
SM = "rapm_sliding_mode.law:SlidingMode"


def test_a_users_law_is_compared_from_the_cli_on_the_same_draws(short, tmp_path, capsys):
    pytest.importorskip("rapm_sliding_mode")
    out = tmp_path / "cmp"
    argv = ["compare", "--experiment", str(short), "--laws", f"apd,{SM}", "--scenario", "ideal"]
    argv += ["--trials", "3", "--seeds", "1", "--heldout", "2", "--after", "0.1"]
    assert main([*argv, "--budget", "peak_torque<=1000", "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    js = json.loads((out / "compare.json").read_text())
    laws = js["settings"]["laws"]
    assert laws["sliding_mode"]["kind"] == SM
    assert laws["sliding_mode"]["params"] == list(entries(SM)[0].search_space())
    held = js["scenarios"]["ideal"]["heldout"]
    assert {"apd tuned", "apd paper", "sliding_mode tuned", "sliding_mode default"} <= set(held)
    # the tuned file it wrote reproduces its held-out row (the same draw, the same window)
    exp = load_experiment(out / "tuned-ideal-sliding_mode.toml")
    assert exp.controller == SM
    spec = CompareSpec(
        base=load_experiment(short), scenarios=("ideal",), laws=(SM,), seeds=1, trials=3, after=0.1
    )
    seed = spec.tune_spec("sliding_mode", spec.scenarios[0]).heldout_values[0]
    ((m, _),) = run_draws([replace(exp, seed=seed)], 0.1)
    assert math.isclose(
        scalar(m, "rms_e_a"), held["sliding_mode tuned"]["rms_e_a"]["mean"], rel_tol=1e-12
    )


def test_a_users_law_is_swept_by_kind_from_the_cli(short, tmp_path, capsys):
    pytest.importorskip("rapm_sliding_mode")
    out = tmp_path / "sw"
    argv = ["sweep", str(short), "--grid", f"kind=apd,{SM},coordination_pinv"]
    assert main([*argv, "--seeds", "1", "--after", "0.1", "--out", str(out)]) == 0
    capsys.readouterr()
    cells = json.loads((out / "sweep.json").read_text())["cells"]
    assert [c["kind"] for c in cells] == ["apd", SM, "coordination_pinv"]
    # each cell is the run of its law alone: a kind other than the file's starts from
    # that law's defaults, the file's own law keeps the file's options
    base = load_experiment(short)
    sweep = Sweep(base, {"kind": ["apd", SM, "coordination_pinv"]}, seeds=1, after=0.1)
    seed = sweep.seed_values[0]
    for c, (kind, opts) in zip(
        cells,
        [("apd", {}), (SM, {}), ("coordination", dict(base.controller_options))],
        strict=True,
    ):
        e = replace(base, seed=seed, controller=kind, controller_options=opts)
        (row,) = run_batch([e], after=0.1)
        want = run_scalars(row)["mean_rms_tracking_error_rad"]
        assert c["mean_rms_tracking_error_rad_mean"] == pytest.approx(want, rel=1e-12)


def test_a_sweep_kind_grid_checks_every_combination(short):
    base = load_experiment(short)
    with pytest.raises(ParameterError, match=r"controller\.R"):
        Sweep(base, {"kind": ["apd"], "R": [1.0]}, after=0.1)  # APD has no R
    with pytest.raises(ParameterError, match=r"grid\.kind"):
        Sweep(base, {"kind": [1.0]}, after=0.1)


def test_compare_runs_every_row_on_the_same_draws_with_a_users_law():
    """Through a stand-in runner: every row of every law, the user's included, runs on
    one held-out set, and the context rows carry each law's first reference."""
    pytest.importorskip("rapm_sliding_mode")
    seen = []

    def stand_in(exps, **kw):
        out = []
        for e in exps:
            seen.append(e)
            g = sum(float(v) for v in e.controller_options.values() if isinstance(v, float))
            out.append(
                {
                    "seed": e.seed,
                    "stable": True,
                    "ok": True,
                    "rms_tracking_error_rad": [1e-3 * (1 + abs(math.log(g + 1) - 5))] * 3,
                    "peak_torque_Nm": [1.0 + 1e-4 * g, 0.5, 0.1],
                }
            )
        return out

    spec = CompareSpec(
        scenarios=("realistic",),
        laws=("apd", SM),
        seeds=2,
        heldout=3,
        trials=6,
        budget=Budget("peak_torque", 100.0),
    )
    res = run_compare(spec, runner=stand_in)
    rows = set(res.heldout["realistic"])
    assert rows == {"apd tuned", "apd paper", "sliding_mode tuned", "sliding_mode default"}
    held = set(spec.tune_spec("apd", spec.scenarios[0]).heldout_values)
    last = seen[-3 * len(rows) :]
    assert {e.seed for e in last} == held
    assert {e.controller for e in last} == {"apd", SM}


def test_an_installed_laws_look_comes_from_its_class(monkeypatch):
    pytest.importorskip("rapm_sliding_mode")
    from rapm.plots.style import controller_style, line_kwargs

    cls = resolve("sliding_mode")
    monkeypatch.setattr(cls, "linestyle", ":")
    monkeypatch.setattr(cls, "color", "#123456")
    kw = line_kwargs("sliding_mode")
    assert (kw["ls"], kw["color"], kw["label"]) == (":", "#123456", cls.label)
    # a run's recorded look comes first for a law that is not built in
    assert controller_style("sliding_mode", "#abcdef", "mine") == ("#abcdef", "mine")
    # a built-in's look is its class's whatever a run recorded
    assert controller_style("apd", "#abcdef", "mine") == (APD.color, APD.label)
    assert line_kwargs("apd")["ls"] == APD.linestyle


def test_tunes_default_bounds_are_the_laws_search_space():
    from rapm.cli.cmd_tune import default_bounds

    assert default_bounds("apd", {}, "Kp") == APD.search_space["Kp"]
    # an option outside the search space: a decade either side of the file's value
    assert default_bounds("apd", {"cutoff_hz": 50.0}, "cutoff_hz") == (5.0, 500.0)
