"""Friction and inertial base-parameter identification (rapm.identify)."""

import json

import numpy as np
import pytest

import rapm
from rapm.identify import (
    Differentiator,
    default_excitation,
    estimate,
    find_base_parameters,
    identify_log,
    nominal_inertial,
    regressor_rows,
    synthetic_log,
    validate_log,
)
from rapm.model.layout import FC, FV


def _truth(m):
    return np.r_[m.P[:, FC], m.P[:, FV]]


def _distinct_friction(m):
    """Different friction per joint, so a swapped or averaged estimate cannot pass."""
    chains = tuple(
        c.replace(
            coulomb_friction=0.2 + 0.1 * i,
            viscous_friction=0.3 - 0.05 * i,
            static_friction=0.2 + 0.1 * i,
        )
        for i, c in enumerate(m.params.chains)
    )
    return rapm.Mechanism(m.params.replace(chains=chains))


@pytest.fixture(scope="module")
def shang():
    return _distinct_friction(rapm.load_mechanism("shang2009"))


@pytest.fixture(scope="module")
def excitation(shang):
    return default_excitation(shang)


@pytest.mark.parametrize("name", rapm.preset_names())
def test_noise_free_recovers_friction_to_solver_precision(name):
    m = _distinct_friction(rapm.load_mechanism(name))
    traj = default_excitation(m)
    t, _, tau, (qe, dqe, ddqe) = synthetic_log(m, traj, internal_torque=2.0, seed=1)
    r = estimate(m, qe, dqe, ddqe, tau, t=t)
    np.testing.assert_allclose(r.values, _truth(m), rtol=0, atol=1e-12)
    assert r.residual_rms < 1e-12
    # the internal (null-space) torque is invisible to the task-space regression
    _, _, tau0, _ = synthetic_log(m, traj, internal_torque=0.0, seed=1)
    if m.n > 2:
        assert np.max(np.abs(tau - tau0)) > 0.5
    r0 = estimate(m, qe, dqe, ddqe, tau0, t=t)
    np.testing.assert_allclose(r0.values, r.values, atol=1e-12)
    # with inertia: base parameters and friction together, also exactly
    ri = estimate(m, qe, dqe, ddqe, tau, t=t, inertial=True)
    want = np.r_[ri.base.values(nominal_inertial(m)), _truth(m)]
    np.testing.assert_allclose(ri.values, want, rtol=1e-9, atol=1e-12)


def test_noise_free_log_path_is_accurate(shang, excitation):
    t, qa, tau, _ = synthetic_log(shang, excitation, internal_torque=1.0, seed=2)
    r = identify_log(shang, validate_log(t, qa, tau))
    err = np.abs(r.values - _truth(shang)) / _truth(shang)
    assert err.max() < 2e-4, err  # limited by the filter, not the solver
    r2 = identify_log(
        shang,
        validate_log(t, qa, tau),
        differentiator=Differentiator(method="savgol", window_s=0.1),
    )
    assert (np.abs(r2.values - _truth(shang)) / _truth(shang)).max() < 1e-2


def test_regressors_reproduce_the_model(shang, rng):
    qe = shang.home + rng.uniform(-0.04, 0.04, (50, 2))
    dqe = rng.normal(size=(50, 2)) * 0.3
    ddqe = rng.normal(size=(50, 2)) * 3
    tau = rng.normal(size=(50, 3))
    y, Yf, Yi, S, dqa, bad = regressor_rows(shang.P, shang.me, qe, dqe, ddqe, tau)
    assert bad == -1
    pi = nominal_inertial(shang)
    for k in range(50):
        Me, Ce = shang.task_dynamics(qe[k], dqe[k])
        np.testing.assert_allclose(Yi[k] @ pi, Me @ ddqe[k] + Ce @ dqe[k], atol=1e-12)
        f = shang.friction(dqa[k])
        np.testing.assert_allclose(Yf[k] @ _truth(shang), S[k].T @ f, atol=1e-12)
        np.testing.assert_allclose(y[k], S[k].T @ tau[k] - Me @ ddqe[k] - Ce @ dqe[k], atol=1e-12)


@pytest.mark.parametrize("name", rapm.preset_names())
def test_base_parameters_are_the_analytic_regrouping(name):
    m = rapm.load_mechanism(name)
    bp = find_base_parameters(m)
    n = m.n
    assert bp.count == 2 * n + 1
    assert bp.dependent == tuple(3 * i + 1 for i in range(n))  # the J2_i
    for a, j in enumerate(bp.independent):
        for b, i in enumerate(range(n)):
            l1, l2 = m.P[i, 2], m.P[i, 3]
            want = 0.0
            if j == 3 * i:
                want = -((l1 / l2) ** 2)
            elif j == 3 * i + 2:
                want = -l1 / l2
            elif j == 3 * n:
                want = 1.0 / l2**2
            assert bp.K[a, b] == pytest.approx(want, rel=1e-7, abs=1e-9), (bp.base_names[a], i)
    # the null directions (a point mass moved from O into chain i) change no base value
    pi = nominal_inertial(m)
    for i in range(n):
        l1, l2 = m.P[i, 2], m.P[i, 3]
        v = np.zeros(3 * n + 1)
        v[3 * i : 3 * i + 3] = (l1 * l1, l2 * l2, l1 * l2)
        v[3 * n] = -1.0
        np.testing.assert_allclose(bp.values(pi + 0.01 * v), bp.values(pi), atol=1e-12)
    # realize() returns a full vector with the requested base values
    np.testing.assert_allclose(
        bp.values(bp.realize(bp.values(pi) * 1.01, pi)), bp.values(pi) * 1.01, rtol=1e-10
    )


def test_confidence_intervals_cover_the_truth_over_seeds(shang, excitation):
    """16-bit encoders (9.6e-5 rad steps, random grid offset) and 0.02 N m torque noise.

    Nominal 95 % intervals; over 40 seeds x 6 parameters we require >= 88 % pooled
    coverage, >= 80 % for each parameter (P < 1e-3 for a calibrated method), and the
    RMS of the standardised errors between 0.7 and 1.4: the intervals are neither too
    narrow nor uselessly wide.
    """
    truth = _truth(shang)
    z = []
    for seed in range(40):
        t, qa, tau, _ = synthetic_log(
            shang, excitation, encoder_bits=16, torque_noise=0.02, internal_torque=0.3, seed=seed
        )
        r = identify_log(shang, validate_log(t, qa, tau))
        z.append((r.values - truth) / r.stderr)
    z = np.array(z)
    inside = np.abs(z) < 1.959964
    assert inside.mean() >= 0.88, inside.mean(axis=0)
    assert inside.mean(axis=0).min() >= 0.80, inside.mean(axis=0)
    rms = np.sqrt(np.mean(z**2, axis=0))
    assert np.all((rms > 0.7) & (rms < 1.4)), rms
    assert np.max(r.stderr / truth) < 0.02  # and the estimates are informative


def test_rank_deficient_motion_is_refused(shang, excitation):
    from rapm.identify import IdentificationError

    t, _, tau, (qe, _dqe, ddqe) = synthetic_log(shang, excitation, seed=0)
    # one configuration, velocities along one direction -> viscous columns dependent
    k = np.arange(len(t))
    qe1 = np.repeat(qe[len(t) // 2][None], len(t), axis=0)
    dqe1 = np.outer(np.sin(2 * np.pi * k / 500), [0.1, 0.05])
    with pytest.raises(IdentificationError, match="rank deficient"):
        estimate(shang, qe1, dqe1, ddqe * 0, tau, t=t)


def test_one_direction_joint_is_refused(shang, excitation):
    from rapm.identify import LogError

    t, _, tau, (qe, dqe, ddqe) = synthetic_log(shang, excitation, seed=0)
    dqa = np.array([shang.active_velocity(a, b) for a, b in zip(qe, dqe, strict=True)])
    sel = dqa[:, 1] > 0  # joint 2 never moves the negative way
    with pytest.raises(LogError, match="joint 2 is not excited in the negative direction"):
        estimate(shang, qe[sel], dqe[sel], ddqe[sel], tau[sel], t=t[sel])


def test_closed_loop_rigid_plant(tmp_path):
    """APD excitation on the rigid plant with friction drawn 20 % off nominal: estimates
    within 3 % of the truth (measured 1.0-2.0 % over seeds 0-3), and the identified model
    tracks at least as well after the start transient (measured over seeds 0-3: RMS task
    error 3.2-3.9 um identified against 4.3-9.3 um nominal)."""
    from rapm.cli.main import main

    assert main(["identify", "--plant", "rigid", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "report.json").read_text())
    c = rep["estimates_vs_truth"]
    assert c["max_abs_error_percent"] < 3.0
    tr = rep["tracking_coordination_pinv"]
    assert tr["identified"]["stable"] and tr["nominal"]["stable"]
    assert tr["identified"]["rms_task_error_m"] <= tr["nominal"]["rms_task_error_m"]
    m = rapm.load_mechanism(tmp_path / "identified.toml")
    np.testing.assert_allclose([c.coulomb_friction for c in m.params.chains], c["coulomb"])
    assert (tmp_path / "torques.png").stat().st_size > 10_000


def test_closed_loop_mujoco_plant():
    pytest.importorskip("mujoco")
    from rapm.identify.closed_loop import run_plant_experiment
    from rapm.simulation.scenario import from_spec

    m = rapm.load_mechanism("shang2009")
    e = run_plant_experiment(m, "mujoco", from_spec("friction"), seed=1)
    assert e.comparison()["max_abs_error_percent"] < 3.0  # measured 1.0-2.0 % over seeds 0-3
    nominal = e.tracking["nominal"]["rms_task_error_m"]
    assert e.tracking["identified"]["rms_task_error_m"] <= nominal
