"""`rapm tune` on a platform machine (issue 22 item 4): APD tuned on the 4-RRR under a
tiny budget; what it writes is checked against runs made independently of the tuning
(the tuned file read back and run alone on the training draws gives the study's
per-draw objective; the budget's limit is APD's paper gains run alone on the same
draws), and an orientation objective on a point machine is refused in one line."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.experiments.run import load_experiment, run
from rapm.simulation.result import metrics

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "4rrr_apd_circle.toml"
POINT = Path(__file__).resolve().parents[1] / "examples" / "paper_coordination_pinv.toml"
AFTER = 0.1


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """The 4-RRR APD example, 0.4 s long, with the angle swinging (phi_period left at
    its default: the tuned file must read it back the same)."""
    text = EXAMPLE.read_text().replace("duration = 1.4", "duration = 0.4")
    text = text.replace("ramp = 0.2", "ramp = 0.2\nphi_amplitude = 0.1")
    p = tmp_path_factory.mktemp("ptune") / "exp.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def tuned(short, tmp_path_factory):
    out = tmp_path_factory.mktemp("ptune_out") / "t"
    argv = [
        "tune",
        str(short),
        "--params",
        "Kp,Kv",
        "--scenario",
        "realistic",
        "--objective",
        "rms_orientation_error",
        "--budget",
        "peak_torque<=apd-paper",
        "--seeds",
        "2",
        "--heldout",
        "2",
        "--trials",
        "4",
        "--after",
        str(AFTER),
        "--workers",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    return out


def _alone(exp, seeds):
    """Each draw run alone (experiments.run.run, not the batch the tuning used):
    (metrics over t >= AFTER, whole-run metrics)."""
    out = []
    for s in seeds:
        r = run(replace(exp, seed=s))
        out.append((metrics(r, after=AFTER), metrics(r, after=0.0)))
    return out


def test_tune_writes_its_files_on_a_platform(tuned):
    names = {p.name for p in tuned.iterdir()}
    assert {
        "tuned.toml",
        "study.jsonl",
        "history.csv",
        "sensitivity.csv",
        "report.md",
        "history.png",
        "heldout.png",
        "tune.json",
        "MANIFEST.json",
    } <= names
    d = json.loads((tuned / "tune.json").read_text())
    assert d["n_trials"] == 4
    assert "m = 3" in d["platform_gains"] and "N m/rad" in d["platform_gains"]
    assert "platform machine" in (tuned / "report.md").read_text()


def test_the_tuned_file_reruns_to_the_studys_objective(tuned, short):
    d = json.loads((tuned / "tune.json").read_text())
    exp = load_experiment(tuned / "tuned.toml")
    base = load_experiment(short)
    assert exp.mechanism == "4rrr" and exp.controller == "apd"
    assert exp.trajectory.settings() == base.trajectory.settings()  # phi swing kept
    assert exp.controller_options["Kp"] == d["tuned_options"]["Kp"]
    assert exp.controller_options["Kv"] == d["tuned_options"]["Kv"]
    seeds = d["settings"]["seed_values"]
    rows = _alone(exp, seeds)
    ori = [m["rms_orientation_error_rad"] for m, _ in rows]
    np.testing.assert_allclose(ori, d["best"]["objective_draws"], rtol=1e-9, atol=0)
    np.testing.assert_allclose(np.mean(ori), d["best"]["objective"], rtol=1e-9)
    peak = [max(w["peak_torque_Nm"]) for _, w in rows]  # the budget: the whole run
    np.testing.assert_allclose(peak, d["best"]["budget_draws"], rtol=1e-9)
    assert all(m["ok"] for m, _ in rows)


def test_the_budget_is_apds_paper_gains_on_the_same_draws(tuned):
    d = json.loads((tuned / "tune.json").read_text())
    exp = load_experiment(tuned / "tuned.toml")
    ref = replace(exp, controller_options={"Kp": 35000.0, "Kv": 300.0})
    for seeds, limit in (
        (d["settings"]["seed_values"], d["budget_limit"]),
        (d["settings"]["heldout_seed_values"], d["heldout_budget_limit"]),
    ):
        peaks = [max(w["peak_torque_Nm"]) for _, w in _alone(ref, seeds)]
        np.testing.assert_allclose(limit, np.mean(peaks), rtol=1e-9)
    assert d["best"]["budget"] <= d["budget_limit"] * (1 + 1e-9)


def test_orientation_objective_on_a_point_machine_is_refused(tmp_path, capsys):
    out = tmp_path / "t"
    argv = ["tune", str(POINT), "--params", "P", "--objective", "rms_orientation_error"]
    assert main([*argv, "--trials", "2", "--seeds", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if not e.startswith("rapm: compiling")]  # once per process
    assert len(err) == 1 and err[0].startswith("rapm tune: error: objective ="), err
    assert "point machine" in err[0]
    assert not out.exists()
