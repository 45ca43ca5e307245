"""The rich excitation for inertial base-parameter identification (rapm.identify.excitation)."""

import json

import numpy as np
import pytest

import rapm
from rapm.control.registry import make_controller
from rapm.identify import check_excitation, default_excitation, estimate, synthetic_log
from rapm.identify.closed_loop import make_plant, run_plant_experiment
from rapm.identify.excitation import excitation_quality, rich_excitation
from rapm.identify.inertial import nominal_inertial
from rapm.model.layout import FC, FV
from rapm.simulation.loop import simulate
from rapm.simulation.scenario import from_spec
from rapm.trajectories import check_trajectory

MARGINS = {"min_transmission": 0.2, "max_condition": 20.0}


@pytest.fixture(scope="module")
def shang():
    return rapm.load_mechanism("shang2009")


@pytest.fixture(scope="module")
def rich(shang):
    return rich_excitation(shang)


def test_rich_excitation_is_deterministic_and_inside_the_workspace(shang, rich):
    assert rich == rich_excitation(shang)  # seeded
    assert rich.duration == pytest.approx(21.0)
    check_trajectory(shang, rich, 0.002, **MARGINS)
    check_excitation(shang, rich, **MARGINS)


def test_rich_excitation_under_closed_loop_stays_inside_margins_and_torque_limit(shang, rich):
    """APD on the realistic plant (10 % inertia error, friction off by 20 % with a Stribeck
    peak, one-sample delay, 17-bit encoders, calibration error and the 60 N m drive
    limit): the *true* end-effector path keeps the workspace margins and the commanded
    torques stay far below the limit (so the saturation never acts)."""
    sc = from_spec("realistic")
    true = sc.true_mechanism(shang, 0)
    ctrl = sc.wrap_controller(make_controller("apd", shang, rich, 0.002))
    run = simulate(sc.wrap_plant(make_plant("rigid", true)), ctrl, rich, shang, 0.002)
    assert run.stable, run.failure
    assert sc.torque_limit == 60.0
    peak = float(np.max(np.abs(run.tau)))
    assert peak < 0.25 * sc.torque_limit, peak
    bad = [k for k in range(0, len(run.t), 5) if not true.in_workspace(run.qe[k], **MARGINS)]
    assert not bad, run.t[bad[:3]]
    # and it is not timid: every joint reverses and moves fast
    dqa = np.array([shang.active_velocity(a, b) for a, b in zip(run.qe, run.dqe, strict=True)])
    assert np.all(dqa.max(axis=0) > 1.0) and np.all(dqa.min(axis=0) < -1.0)


def test_rich_regressor_is_better_conditioned(shang, rich):
    d = excitation_quality(shang, default_excitation(shang))
    r = excitation_quality(shang, rich)
    # column-normalised condition number of the weighted inertial + friction regressor
    assert r["condition_number"] < 0.8 * d["condition_number"]
    # with the columns scaled by the parameter values (relative errors)
    assert r["relative_condition_number"] < 0.3 * d["relative_condition_number"]
    # the predicted relative standard error of every unknown is smaller; of the weakly
    # excited h combinations by more than 4x
    for k, v in r["relative_stderr"].items():
        assert v < d["relative_stderr"][k], k
        if k.startswith("h_"):
            assert v < 0.25 * d["relative_stderr"][k], k


def test_rich_noise_free_recovers_every_base_parameter(shang, rich):
    t, _, tau, (qe, dqe, ddqe) = synthetic_log(shang, rich, internal_torque=2.0, seed=3)
    r = estimate(shang, qe, dqe, ddqe, tau, t=t, inertial=True)
    want = np.r_[r.base.values(nominal_inertial(shang)), shang.P[:, FC], shang.P[:, FV]]
    np.testing.assert_allclose(r.values, want, rtol=1e-9, atol=1e-12)


def test_rich_identifies_the_base_parameters_on_the_rigid_plant(shang, rich):
    """Rigid plant, scenario ``parameters,friction`` (true inertia 10 % and friction 20 %
    off nominal, unmodelled Stribeck peak), seed 0, 0.02 N m torque-sensor noise.

    Tolerance: every base parameter within 4 standard errors of the truth. The
    standard errors are calibrated for torque noise (tests/test_identify.py: 95 %
    coverage 92.5 % over 40 seeds): for a calibrated estimate |z| > 4 has probability
    6e-5 per parameter. At 0.02 N m (0.0055 N m left in the 20 Hz band) the noise
    dominates the closed loop's own, deterministic equation error (residual RMS
    0.0017-0.0023 N m noise-free, which biases by at most about 5 noise-free standard
    errors, i.e. under 2 of the noisy ones), so 4 standard errors leave room for it.
    And the standard errors must be those the design promises: below
    twice the white-noise prediction of :func:`excitation_quality` for 0.02 N m (the
    factor 2 for the filter, the dead-band and the closed loop), which puts the 4-SE band
    of the small ``h - J2`` combinations (0.003 kg m^2) within about 20 % and those of
    the others within 2.5 %.
    """
    e = run_plant_experiment(
        shang,
        "rigid",
        from_spec("parameters,friction"),
        seed=0,
        excitation="rich",
        inertial=True,
        torque_noise=0.02,
        compare_tracking=False,
    )
    assert e.excitation == rich
    c = e.inertial_comparison()
    q = excitation_quality(shang, rich)
    nominal = e.result.base.values(nominal_inertial(shang))
    predicted = 0.02 * np.array([q["relative_stderr"][k] for k in c["names"]]) * np.abs(nominal)
    se = np.array(c["stderr"])
    assert np.all(se < 2 * predicted), (se / predicted).round(2)
    z = dict(zip(c["names"], np.round(c["z"], 2), strict=True))
    assert np.all(np.abs(c["z"]) < 4.0), z
    # J1_i and me combinations within 2.5 %, h_i within 20 % (4 SE)
    assert np.all(4 * se / np.abs(nominal) < np.array([0.025, 0.2] * 3 + [0.025]))
    assert e.comparison()["max_abs_error_percent"] < 3.0  # friction still fine


@pytest.mark.parametrize("extra", [[], ["--excitation", "rich", "--inertial"]])
def test_identified_toml_is_a_controllers_model_for_simulate(tmp_path, shang, extra):
    """``rapm identify --plant rigid --out DIR`` (friction only, and with the rich
    excitation and the inertia) writes a model ``rapm simulate`` runs the controllers on."""
    from rapm.cli.main import main

    out = tmp_path / "id"
    assert main(["identify", "--plant", "rigid", *extra, "--no-compare", "--out", str(out)]) == 0
    if extra:
        doc = json.loads((out / "identified.json").read_text())
        assert doc["inertial_base"]["written_to_toml"]  # physical, so the TOML holds it
        ident = rapm.load_mechanism(out / "identified.toml")
        assert ident.params.chains[0].passive_inertia != shang.params.chains[0].passive_inertia
    body = """duration = 0.6
sample_time = 0.002
scenario = "friction"
seed = 0
plant = "rigid"

[trajectory]
kind = "circle"
center = [0.29, 0.25]
radius = 0.04
speed = 0.2

[controller]
kind = "coordination"
map = "pinv"
"""
    toml = (out / "identified.toml").as_posix()
    steady = {}
    for label, line in (("identified", f'model = "{toml}"\n'), ("nominal", "")):
        exp = tmp_path / f"{label}.toml"
        exp.write_text(f'[experiment]\nmechanism = "shang2009"\n{line}{body}')
        res = tmp_path / label
        assert main(["simulate", str(exp), "--out", str(res)]) == 0  # 0: the run is stable
        m = json.loads((res / "metrics.json").read_text())
        assert m["experiment"]["model"] == (toml if line else "shang2009")
        (steady[label],) = m["controllers_steady_state"].values()
        assert steady[label]["stable"]
    # same true plant (scenario friction, seed 0 as identified): the identified model
    # tracks at least as well as the nominal one
    ident, nom = steady["identified"]["rms_task_error_m"], steady["nominal"]["rms_task_error_m"]
    assert ident <= nom, (ident, nom)
