"""Encoder zero offsets: ``qa`` is what the encoder reads, ``qa = theta + offset``.

Every kinematic kernel must agree: IK returns readings, FK takes them, ``S`` and
``S' dqe`` are those of the link angles (an offset is a constant, it changes no
rate), the dynamics do not depend on the offset, the file round-trips, and both
plants' encoders read the offset.
"""

import math

import numpy as np
import pytest

import rapm
from rapm.check import check_mechanism, sample_configurations
from rapm.errors import MechanismFileError, ParameterError
from rapm.mechanism import Mechanism
from rapm.model.loading import dumps, parameters_from_dict

OFFSETS = (0.31, -0.17, 3.0)  # the last one makes readings wrap through +-pi


def _with_offsets(m, offsets=OFFSETS):
    chains = tuple(
        c.replace(encoder_offset=o) for c, o in zip(m.params.chains, offsets, strict=True)
    )
    return Mechanism(m.params.replace(chains=chains))


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


@pytest.fixture
def pair(shang):
    return shang, _with_offsets(shang)


@pytest.fixture
def points(shang):
    return sample_configurations(shang, 12, np.random.default_rng(7))


def test_ik_returns_link_angle_plus_offset(pair, points):
    m0, m = pair
    for qe in points:
        qa = m.inverse_kinematics(qe)
        assert np.all(np.abs(qa) <= math.pi)
        np.testing.assert_allclose(_wrap(qa - m0.inverse_kinematics(qe) - OFFSETS), 0, atol=1e-13)
        np.testing.assert_allclose(m.passive_angles(qe), m0.passive_angles(qe), atol=1e-13)


def test_fk_takes_readings_round_trip_and_consistent(pair, points):
    _, m = pair
    for qe in points:
        sol = m.forward_kinematics_lsq(m.inverse_kinematics(qe))
        np.testing.assert_allclose(sol.qe, qe, atol=1e-12)
        assert np.max(np.abs(sol.inconsistency)) < 1e-11


def test_fk_ignoring_the_offset_is_wrong(pair, points):
    """The test can fail: readings with offsets are inconsistent for the nominal model."""
    m0, _ = pair
    m = _with_offsets(m0, (0.01, -0.01, 0.005))
    sol = m0.forward_kinematics_lsq(m.inverse_kinematics(points[0]), guess=points[0])
    assert np.max(np.abs(sol.inconsistency)) > 1e-3


def test_jacobian_and_rate_by_finite_differences(pair, points):
    _, m = pair
    h = 1e-6
    rng = np.random.default_rng(3)
    for qe in points:
        S = m.jacobian(qe)
        dqe = rng.standard_normal(2) * 0.2
        fd = _wrap(m.inverse_kinematics(qe + h * dqe) - m.inverse_kinematics(qe - h * dqe)) / (
            2 * h
        )
        np.testing.assert_allclose(S @ dqe, fd, rtol=1e-6, atol=1e-7)
        Sd = m.jacobian_rate(qe, dqe)
        fd2 = (m.jacobian(qe + h * dqe) - m.jacobian(qe - h * dqe)) @ dqe / (2 * h)
        np.testing.assert_allclose(Sd, fd2, rtol=1e-5, atol=1e-6)


def test_rates_and_dynamics_do_not_depend_on_the_offset(pair, points):
    m0, m = pair
    for qe in points:
        dqe = np.array([0.13, -0.07])
        np.testing.assert_allclose(m.jacobian(qe), m0.jacobian(qe), rtol=1e-12)
        np.testing.assert_allclose(m.jacobian_rate(qe, dqe), m0.jacobian_rate(qe, dqe), rtol=1e-10)
        for a, b in zip(m.task_dynamics(qe, dqe), m0.task_dynamics(qe, dqe), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12)
        Me_r, Ce_r = m.task_dynamics_relative(qe, dqe)
        Me, Ce = m.task_dynamics(qe, dqe)
        np.testing.assert_allclose(Me_r, Me, rtol=1e-10)
        np.testing.assert_allclose(Ce_r, Ce, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m.transmission(qe), m0.transmission(qe), rtol=1e-12)


def test_task_model_angles_are_readings(pair, points):
    from rapm.dynamics.task import task_model

    _, m = pair
    qe = points[0]
    out = task_model(m.P, m.me, qe, np.zeros(2))
    np.testing.assert_allclose(_wrap(out[4] - m.inverse_kinematics(qe)), 0, atol=1e-13)


def test_check_mechanism_passes_with_offsets(pair):
    check_mechanism(pair[1], samples=6)


def test_file_round_trip_and_validation(pair):
    import tomllib

    _, m = pair
    text = dumps(m.params)
    assert "encoder_offset = 0.31" in text
    back = parameters_from_dict(tomllib.loads(text))
    assert back == m.params
    assert "encoder_offset" not in dumps(rapm.load_mechanism("shang2009").params)
    data = tomllib.loads(text)
    for bad in (4.0, float("nan"), "0.1"):
        data["chain"][1]["encoder_offset"] = bad
        with pytest.raises(MechanismFileError, match="chain 2: encoder_offset"):
            parameters_from_dict(data)
    with pytest.raises(ParameterError, match="encoder_offset"):
        m.params.chains[0].replace(encoder_offset=-3.5)


def test_rigid_plant_encoders_read_the_offset(pair, points):
    from rapm.simulation.rigid import RigidPlant

    _, m = pair
    plant = RigidPlant(m)
    plant.reset(points[1], np.zeros(2))
    np.testing.assert_allclose(plant.measure(), m.inverse_kinematics(points[1]), atol=1e-14)


def test_mujoco_plant_and_export_honour_the_offset(pair, points):
    pytest.importorskip("mujoco")
    from rapm.mujoco.mjcf import mechanism_to_mjcf
    from rapm.mujoco.plant import MujocoPlant

    m0, m = pair
    xml = mechanism_to_mjcf(m)
    assert 'name="chain3_encoder_offset" data="3.0"' in xml
    assert "encoder_offset" not in mechanism_to_mjcf(m0)
    plant = MujocoPlant(m)
    plant.reset(points[2], np.array([0.05, -0.02]))
    assert plant.closure_residual() < 1e-9
    np.testing.assert_allclose(
        _wrap(plant.measure() - m.inverse_kinematics(points[2])), 0, atol=1e-9
    )
    np.testing.assert_allclose(plant.state()[0], points[2], atol=1e-9)


@pytest.mark.parametrize("engine", ["fast", "python"])
def test_a_model_with_the_true_offsets_tracks_the_offset_machine(tmp_path, engine):
    """Through Experiment(model=...) and both loop engines: with the true geometry and
    offsets as the controllers' model the encoders are consistent and the joint error is
    the ideal plant's; with the nominal model it is the offsets' size."""
    from rapm.experiments.run import Experiment, run
    from rapm.simulation.result import metrics
    from rapm.simulation.scenario import only

    sc = only("calibration")
    nominal = rapm.load_mechanism("shang2009")
    true = sc.true_parameters(nominal.params, 4)
    assert all(abs(c.encoder_offset) > 0 for c in true.chains)
    path = tmp_path / "true.toml"
    path.write_text(dumps(true))
    base = Experiment(scenario=sc, seed=4, duration=0.6, engine=engine)
    m_nom = metrics(run(base), after=0.3)
    m_cal = metrics(run(Experiment(**{**base.__dict__, "model": str(path)})), after=0.3)
    e_nom = np.max(m_nom["rms_tracking_error_rad"])
    e_cal = np.max(m_cal["rms_tracking_error_rad"])
    assert m_cal["rms_encoder_inconsistency_rad"] < 1e-9 < m_nom["rms_encoder_inconsistency_rad"]
    assert e_cal < e_nom / 20, (e_cal, e_nom)
