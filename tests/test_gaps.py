"""The gaps a new user hit, each fixed: documented trajectory kinds with example files,
a smooth stop for lines, the mechanism's own workspace for identify --plant and
rapm stability, a circle's duration, computed torque's gains in the docs, and one run
per cell on a deterministic scenario."""

import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import rapm
from rapm.cli.main import main
from rapm.control.registry import make_controller
from rapm.errors import ParameterError, TrajectoryError
from rapm.experiments.run import Experiment, load_experiment, run
from rapm.studies.sweep import Sweep, run_sweep
from rapm.trajectories import KINDS, Line, check_trajectory, paper_circle, workspace_circle

ROOT = Path(__file__).resolve().parents[1]


def test_every_trajectory_kind_is_documented_with_an_example_that_loads():
    doc = (ROOT / "docs" / "trajectories.md").read_text()
    kinds_in_examples = set()
    for f in sorted((ROOT / "examples").glob("*.toml")):
        if "chain" in tomllib.loads(f.read_text()):
            continue  # a mechanism file (the compliant examples), not an experiment
        exp = load_experiment(f)  # loads, validates, checks the workspace
        kinds_in_examples.add(exp.trajectory.kind)
        assert f.name in doc
    for kind, cls in KINDS.items():
        assert f"`{kind}`" in doc and kind in kinds_in_examples
        for name in cls.__dataclass_fields__:
            assert f"`{name}`" in doc, (kind, name)


def test_line_smooth_stop_is_rest_to_rest_and_consistent():
    ln = Line(start=(0.27, 0.25), end=(0.31, 0.25), speed=0.1, ramp=0.1, stop=0.1, duration=0.6)
    t = np.arange(0.0, 0.6, 1e-5)
    q, v, a = ln.evaluate(t)
    # derivatives agree with finite differences (trapezoid rule)
    np.testing.assert_allclose(np.diff(q, axis=0), 0.5 * (v[1:] + v[:-1]) * 1e-5, atol=1e-11)
    np.testing.assert_allclose(np.diff(v, axis=0), 0.5 * (a[1:] + a[:-1]) * 1e-5, atol=1e-9)
    assert ln.arrival_time == pytest.approx(0.04 / 0.1 + 0.1)
    end = t >= ln.arrival_time
    np.testing.assert_allclose(q[end], [[0.31, 0.25]] * int(end.sum()), atol=1e-15)
    assert np.all(v[end] == 0) and np.max(np.linalg.norm(v, axis=1)) == pytest.approx(0.1)
    with pytest.raises(ParameterError, match="stop"):
        Line(start=(0.27, 0.25), end=(0.31, 0.25), speed=0.1, ramp=0.5, stop=0.5)


def test_smooth_stop_removes_the_error_spike_at_the_end():
    """Closed loop (APD, ideal plant): the peak task error after the cruise phase, with
    and without the smooth stop (measured: 0.64 mm spike without)."""
    peaks = {}
    for stop in (0.0, 0.1):
        ln = Line(start=(0.27, 0.25), end=(0.31, 0.25), speed=0.2, ramp=0.1, stop=stop,
                  duration=0.6)  # fmt: skip
        r = run(Experiment(trajectory=ln, controller="apd"))
        late = r.t >= 0.25
        peaks[stop] = float(np.max(np.linalg.norm(r.e_task[late], axis=1)))
    assert peaks[0.1] < 0.2 * peaks[0.0]


def test_workspace_circle_is_the_papers_on_shang2009_and_fits_the_others():
    assert workspace_circle(rapm.load_mechanism("shang2009")) == paper_circle()
    m = rapm.load_mechanism("fivebar")
    with pytest.raises(TrajectoryError):
        check_trajectory(m, paper_circle(), 0.002)
    c = workspace_circle(m)
    check_trajectory(m, c, 0.002)
    assert c.center == tuple(m.home) and c.speed == pytest.approx(5 * c.radius)


def test_identify_plant_compares_on_the_mechanisms_own_workspace():
    from rapm.identify.closed_loop import run_plant_experiment
    from rapm.identify.excitation import default_excitation

    m = rapm.load_mechanism("fivebar")
    exc = replace(default_excitation(m), duration=2.5)
    exp = run_plant_experiment(m, "rigid", excitation=exc)
    assert exp.tracking_trajectory["center"] == list(m.home)
    for label in ("nominal", "identified"):
        assert exp.tracking[label]["stable"]


def test_stability_on_another_mechanism(tmp_path):
    args = ["stability", "--mechanism", "fourchain", "--R", "0,30", "--Ts", "2"]
    assert main([*args, "--map", "pinv", "--out", str(tmp_path)]) == 0
    import json

    doc = json.loads((tmp_path / "stability.json").read_text())
    assert doc["experiment"]["mechanism"] == "fourchain"
    assert doc["experiment"]["trajectory"]["center"] == [0.25, 0.25]
    assert all(doc["maps"]["pinv"]["stable"][i][0] for i in range(2))


def test_a_file_duration_beyond_the_trajectory_is_refused(tmp_path, capsys):
    f = tmp_path / "e.toml"
    f.write_text(
        '[experiment]\nduration = 1.4\n[trajectory]\nkind = "circle"\nduration = 0.7\n'
        '[controller]\nkind = "apd"\n'
    )
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "experiment.duration" in capsys.readouterr().err
    # without [experiment] duration, the circle's is honoured
    f.write_text('[trajectory]\nkind = "circle"\nduration = 0.3\n[controller]\nkind = "apd"\n')
    exp = load_experiment(f)
    assert exp.duration is None and run(exp).t[-1] == pytest.approx(0.3)


def test_computed_torque_takes_omega_zeta_as_documented():
    from rapm.control.computed_torque import DEFAULT_OMEGA, DEFAULT_ZETA

    doc = (ROOT / "docs" / "controllers.md").read_text()
    row = next(line for line in doc.splitlines() if line.startswith("| `computed_torque`"))
    w, z = (float(x) for x in re.findall(r"`(?:omega|zeta) = ([\d.]+)`", row))
    assert (w, z) == (DEFAULT_OMEGA, DEFAULT_ZETA)
    m = rapm.load_mechanism("shang2009")
    a = make_controller("computed_torque", m, paper_circle(), 0.002, omega=100.0, zeta=1.0)
    b = make_controller("computed_torque", m, paper_circle(), 0.002, Kp=1e4, Kv=200.0)
    assert a.params.Kp == b.params.Kp and a.params.Kv == b.params.Kv
    d = make_controller("computed_torque", m, paper_circle(), 0.002)
    np.testing.assert_allclose(np.asarray(d.params.Kp), w**2 * np.eye(2))
    np.testing.assert_allclose(np.asarray(d.params.Kv), 2 * z * w * np.eye(2))
    with pytest.raises(ParameterError, match="not both"):
        make_controller("computed_torque", m, paper_circle(), 0.002, omega=100.0, Kp=1.0)


def test_deterministic_scenario_runs_once_per_cell():
    base = Experiment(trajectory=paper_circle(duration=0.4), controller="coordination",
                      controller_options={"map": "pinv"})  # fmt: skip
    sw = Sweep(base, {"R": [0, 30]}, ("ideal", "delay,quantization", "realistic"), seeds=3,
               after=0.1)  # fmt: skip
    assert sw.deterministic_scenarios == ["ideal", "delay,quantization"]
    assert sw.n_runs == 2 * (1 + 1 + 3)
    res = run_sweep(sw, workers=1)
    n = {(c["R"], c["scenario"]): c["n_runs"] for c in res.cells}
    assert n[(0, "ideal")] == 1 and n[(30, "realistic")] == 3
    # the seed does not matter on a deterministic scenario: a second seed gives the same run
    e = replace(sw.experiments()[0][1], seed=sw.seed_values[1])
    r0, r1 = run(sw.experiments()[0][1]), run(e)
    np.testing.assert_array_equal(r0.qa, r1.qa)
