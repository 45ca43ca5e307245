"""The benchmark protocol (``rapm compare --protocol benchmark``, docs/benchmark.md):
its named scenarios are what docs/scenarios.md says (one effect each on the ideal
plant; the sensor noise has the stated standard deviation, is drawn per seed and leaves
the truth alone), every built-in single-trial law and a user's ``module:Class`` law is
tuned and scored on every scenario, every file is written, the verdicts are counted,
and a scenario typo is refused in one line before anything is written."""

import json
import math
from dataclasses import fields

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.control.registry import BUILTINS, entries
from rapm.errors import ParameterError
from rapm.mechanism import load_mechanism
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import IDEAL, NAMED, REALISTIC, Scenario, from_spec, only
from rapm.studies.compare import (
    PROTOCOLS,
    CompareResult,
    CompareSpec,
    LawRows,
    bad_verdicts,
    builtin_entries,
    deterministic,
    single_trial_skips,
)
from rapm.studies.tuning import Budget

SHORT = """
[experiment]
duration = 0.2
scenario = "ideal"
seed = 3

[trajectory]
kind = "circle"
duration = 0.2

[controller]
kind = "apd"
"""

SM = "rapm_sliding_mode.law:SlidingMode"


@pytest.fixture
def short(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


# ------------------------------------------------------------- named scenarios
def _differs(sc: Scenario) -> set[str]:
    return {f.name for f in fields(Scenario) if f.name != "name"} - {
        f.name for f in fields(Scenario) if getattr(sc, f.name) == getattr(IDEAL, f.name)
    }


def test_friction_mismatch_is_the_realistic_friction_alone():
    fm = from_spec("friction-mismatch")
    assert fm.name == "friction-mismatch" and fm.active_parts() == ["friction"]
    assert _differs(fm) == {"friction_error", "stribeck_ratio", "stribeck_velocity"}
    for f in _differs(fm):
        assert getattr(fm, f) == getattr(REALISTIC, f) == getattr(only("friction"), f)
    assert not deterministic(fm)  # each seed draws its own friction


def test_sensor_noise_is_encoder_noise_alone_and_not_part_of_realistic():
    sn = from_spec("sensor-noise")
    assert _differs(sn) == {"encoder_noise"} and sn.active_parts() == ["noise"]
    assert sn.encoder_noise == 1.0e-4
    assert REALISTIC.encoder_noise == 0.0 and not deterministic(sn) and deterministic(IDEAL)
    assert set(NAMED) == {"friction-mismatch", "sensor-noise"}
    with pytest.raises(ParameterError, match="encoder_noise"):
        Scenario(encoder_noise=-1e-4)


def test_sensor_noise_has_its_std_is_drawn_per_seed_and_leaves_the_truth_alone():
    """Readings of a machine at rest, again and again: their spread about the exact
    reading is the stated std (chi-square bound on 4000 draws per joint), the mean is
    zero, the same seed repeats them bit for bit, another seed does not, and the true
    state the plant reports is untouched."""
    m = load_mechanism("shang2009")
    sn = from_spec("sensor-noise")
    qe = np.array([0.29, 0.29])

    def readings(seed, k=4000):
        plant = sn.wrap_plant(RigidPlant(m), seed=seed)
        plant.reset(qe, np.zeros(2))
        return np.array([plant.measure() for _ in range(k)]), plant

    exact = m.inverse_kinematics(qe)
    r0, plant = readings(0)
    e = r0 - exact
    s = sn.encoder_noise
    assert e.shape == (4000, 3)
    for j in range(3):
        assert abs(np.std(e[:, j]) / s - 1) < 0.05  # 5 % ~ 3.2 std errors of the std
        assert abs(np.mean(e[:, j])) < 4 * s / math.sqrt(4000)
    assert abs(np.corrcoef(e.T)[0, 1]) < 0.1  # independent per joint
    r0b, _ = readings(0)
    r1, _ = readings(1)
    assert np.array_equal(r0, r0b) and not np.allclose(r0, r1)
    assert np.array_equal(plant.state()[0], qe)  # the truth is not noisy
    # the ideal plant's readings are exact
    ideal = IDEAL.wrap_plant(RigidPlant(m), seed=0)
    ideal.reset(qe, np.zeros(2))
    assert np.allclose(ideal.measure(), exact, atol=1e-12)


def test_a_scenario_name_typo_is_refused_naming_the_named_scenarios():
    with pytest.raises(ParameterError) as exc:
        from_spec("sensor-nosie")
    assert exc.value.field == "scenario" and "'sensor-noise'" in exc.value.allowed


def test_a_scenario_typo_is_refused_in_one_line_from_the_cli(short, tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["compare", "--protocol", "benchmark", "--scenario", "friction-mismach"]
    assert main([*argv, "--experiment", str(short), "--out", str(out)]) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if "compiling" not in x]
    assert len(err) == 1, err
    assert err[0].startswith("rapm compare: error: scenario = 'friction-mismach':")
    assert not out.exists()
    assert main(["compare", "--protocol", "benchmarks", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rapm compare: error: --protocol = 'benchmarks': must be one")
    assert not out.exists()


# ------------------------------------------------------------------ the laws
def test_the_builtin_set_is_every_single_trial_law_and_says_why_ilc_is_not():
    rows = {e.name: e for e in builtin_entries()}
    kinds = {e.kind for e in rows.values()}
    skips = single_trial_skips()
    assert kinds == set(BUILTINS) - set(skips) and set(skips) == {"ilc"}
    assert "rapm learn" in skips["ilc"]
    for kind in kinds:  # every variant of every law is a row
        assert {e.name for e in entries(kind)} <= set(rows)
    # the adaptive law itself, adapting (its only variant switches adaptation off)
    assert rows["adaptive"].options == {} and "gamma_coulomb" in rows["adaptive"].search_space()
    assert rows["adaptive_no_adaptation"].options["gamma_coulomb"] == 0.0
    # a law whose default is one of its variants is not doubled
    assert "coordination" not in rows and "smc" not in rows
    assert rows["pd"].search_space()  # the derived one: fair_gains a decade either side
    spec = CompareSpec(
        scenarios=("ideal",), laws=("builtin",), seeds=1, heldout=2, trials=1, protocol="benchmark"
    )
    assert spec.laws == tuple(rows) and spec.skipped() == skips
    assert spec.settings()["protocol"]["scenarios"] == list(PROTOCOLS["benchmark"].scenarios)


def test_verdicts_are_counted_per_row_and_a_failed_run_is_diverged():
    assert bad_verdicts({"stable": False, "failure": "diverged"}) == ("diverged",)
    assert bad_verdicts({"stable": True, "verdicts": {"bad": ["chattering"]}}) == ("chattering",)
    assert bad_verdicts({"stable": True, "verdicts": {"bad": []}}) == ()
    spec = CompareSpec(
        scenarios=("realistic",), laws=("apd",), seeds=1, heldout=3, trials=1, budget=None
    )
    res = CompareResult(spec)
    v = [1.0, 2.0, 3.0]
    res.heldout["realistic"] = {
        "apd tuned": LawRows(
            [False, False, True],
            dict.fromkeys(res.COMPARED, v),
            [("diverged",), ("chattering", "saturated"), ()],
        ),
        "apd paper": LawRows([True] * 3, dict.fromkeys(res.COMPARED, v), [(), (), ()]),
    }
    assert res.verdicts("realistic") == {
        "apd tuned": {"diverged": 1, "saturated": 1, "chattering": 1},
        "apd paper": {},
    }


# ------------------------------------------------- the protocol, end to end
def test_the_protocol_on_a_tiny_size_runs_every_law_on_every_scenario(short, tmp_path, capsys):
    """``--protocol benchmark`` with a user's law by module:Class: every built-in
    single-trial law and the user's appear in every scenario (tuned, or listed as
    infeasible), every file is written, ilc's absence is explained, each row carries its
    verdict counts, and the internal torque is a figure of every acceptable point-machine
    row."""
    pytest.importorskip("rapm_sliding_mode")
    out = tmp_path / "bench"
    argv = ["compare", "--protocol", "benchmark", "--laws", SM, "--experiment", str(short)]
    argv += ["--trials", "2", "--seeds", "1", "--heldout", "2", "--after", "0.1"]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    js = json.loads((out / "compare.json").read_text())
    st = js["settings"]
    want = list(PROTOCOLS["benchmark"].scenarios)
    assert st["scenarios"] == want == ["ideal", "realistic", "friction-mismatch", "sensor-noise"]
    laws = [e.name for e in builtin_entries()] + ["sliding_mode"]
    assert list(st["laws"]) == laws and st["laws"]["sliding_mode"]["kind"] == SM
    assert (st["seeds"], st["heldout"], st["trials"]) == (1, 2, 2)
    assert st["protocol"]["name"] == "benchmark" and "ilc" in st["skipped"]
    files = {p.name for p in out.iterdir()}
    assert {"compare.md", "compare.json", "comparison.png", "wins.png", "MANIFEST.json"} <= files
    md = (out / "compare.md").read_text()
    assert "Not in this comparison: `ilc`" in md and "bad verdicts (draws)" in md
    for sc in want:
        held = js["scenarios"][sc]["heldout"]
        tuned = js["scenarios"][sc]["tuned"]
        assert set(tuned) == set(laws), sc
        for law in laws:
            assert f"{law} tuned" in held, (sc, law)
            row = held[f"{law} tuned"]
            if "infeasible" in row:
                assert "infeasible" in tuned[law]
                continue
            assert f"tuned-{sc}-{law}.toml" in files
            assert isinstance(row["bad_verdicts"], dict)
            assert set(row["bad_verdicts"]) <= set(CompareResult.VERDICTS)
            if row["n_ok"]:
                it = row["rms_internal_torque"]["mean"]
                assert math.isfinite(it) and it >= 0
                for m in ("rms_e_a", "max_e_a", "rms_torque", "peak_torque", "energy"):
                    assert row[m]["mean"] >= 0, (sc, law, m)
                assert row["max_e_a"]["mean"] >= row["rms_e_a"]["mean"]
                assert row["peak_torque"]["mean"] >= row["rms_torque"]["mean"]
    # one budget for every scenario: APD at the paper's gains on the nominal plant, whose
    # held-out run there (the same plant: ideal draws nothing) has exactly that peak
    limits = {js["scenarios"][sc]["heldout_budget_limit"] for sc in want}
    (limit,) = limits
    assert "measured once on `ideal`" in js["budget_note"]
    apd_ideal = js["scenarios"]["ideal"]["heldout"]["apd paper"]["peak_torque"]["mean"]
    assert apd_ideal == limit
    assert st["budget"] == f"peak_torque<={limit:g}"
    # the noisy and friction draws differ from draw to draw; the ideal plant has one draw
    assert js["scenarios"]["ideal"]["heldout"]["apd paper"]["n"] == 1
    assert js["scenarios"]["sensor-noise"]["heldout"]["apd paper"]["n"] == 2


def test_a_protocol_law_named_again_is_refused(short, tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["compare", "--protocol", "benchmark", "--laws", "apd", "--experiment", str(short)]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rapm compare: error: laws = ") and "twice" in err[-1]
    assert not out.exists()


def test_budget_and_spec_defaults_of_the_protocol_apply_unless_given():
    from argparse import Namespace

    from rapm.cli.cmd_compare import spec_from_args

    args = Namespace(
        protocol="benchmark",
        experiment=None,
        laws=None,
        scenario=[],
        budget=None,
        objective="rms_e_a",
        statistic="mean",
        seeds=None,
        heldout="3",
        trials=None,
        optimiser="de-nm",
        after="0.3",
        margin="0",
    )
    spec = spec_from_args(args)
    p = PROTOCOLS["benchmark"]
    assert (spec.seeds, spec.heldout, spec.trials) == (p.seeds, 3, p.trials)
    assert [s.name for s in spec.scenarios] == list(p.scenarios)
    assert spec.budget == Budget.parse("peak_torque<=apd-paper")
