"""The compiled platform kernels (issue 22.1's foundation) against the NumPy platform
model they re-implement, at seeded poses and velocities on every platform preset, and
the interpreted form of each kernel against its compiled form."""

from __future__ import annotations

import numpy as np
import pytest

from rapm.check.platform import sample_poses
from rapm.dynamics import platform_kernels as dk
from rapm.kinematics import platform as _kin
from rapm.kinematics import platform_kernels as kk
from rapm.mechanism import load_mechanism
from rapm.model.loading import platform_preset_names

PLATFORMS = platform_preset_names()


@pytest.fixture(params=PLATFORMS)
def platform(request):
    return load_mechanism(request.param, task="any")


def _states(m, count, seed):
    rng = np.random.default_rng(seed)
    poses = sample_poses(m, count, rng)
    vel = rng.normal(size=(count, 3)) * np.array([0.3, 0.3, 1.5])
    tau = rng.normal(size=(count, m.n)) * (2.0 if "RRR" in m.kinds else 20.0)
    return poses, vel, tau


def _tables(m):
    return kk.platform_table(m.params), kk.platform_vector(m.params), kk.platform_work(m.n)


def test_kinematics_kernels_equal_the_numpy_model(platform):
    m = platform
    T, _, w = _tables(m)
    rate = np.empty(m.n)
    for qe, dqe, _ in zip(*_states(m, 12, seed=1), strict=True):
        bad, st = kk.kinematics_into(T, qe, w)
        assert (bad, st) == (-1, 0)
        ref = _kin.kinematics(m.params, qe)
        np.testing.assert_allclose(w.qa, ref.qa, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w.th, ref.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w.S, m.jacobian(qe), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(w.tr, ref.transmission, rtol=1e-12, atol=1e-14)
        kk.jacobian_rate_into(T, dqe, w, rate)
        np.testing.assert_allclose(rate, m.jacobian_rate(qe, dqe), rtol=1e-11, atol=1e-11)


def test_dynamics_kernels_equal_the_numpy_model(platform):
    m = platform
    T, pl, w = _tables(m)
    dd = np.empty(3)
    for qe, dqe, tau in zip(*_states(m, 12, seed=2), strict=True):
        kk.kinematics_into(T, qe, w)
        dk.task_terms_into(T, pl, qe, dqe, w)
        Me, Ce = m.task_dynamics(qe, dqe)
        scale = np.max(np.abs(Me))
        np.testing.assert_allclose(w.Me, Me, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(w.Ce, Ce, rtol=0, atol=1e-11 * max(scale, np.max(np.abs(Ce))))
        np.testing.assert_allclose(w.g, m.task_gravity(qe), rtol=0, atol=1e-11 * (1 + scale))
        for smoothing in (0.0, 1e-3):
            bad, st = dk.forward_dynamics_into(T, pl, qe, dqe, tau, True, smoothing, w, dd)
            assert (bad, st) == (-1, 0)
            want = m.forward_dynamics(qe, dqe, tau, smoothing=smoothing)
            np.testing.assert_allclose(dd, want, rtol=1e-10, atol=1e-10 * np.max(np.abs(want)))
        dk.forward_dynamics_into(T, pl, qe, dqe, tau, False, 0.0, w, dd)
        want = m.forward_dynamics(qe, dqe, tau, friction=False)
        np.testing.assert_allclose(dd, want, rtol=1e-10, atol=1e-10 * np.max(np.abs(want)))
        f = np.empty(m.n)
        dqa = m.active_velocity(qe, dqe)
        dk.friction_into(T, dqa, 1e-3, f)
        np.testing.assert_allclose(f, m.friction(dqa, 1e-3), rtol=1e-14, atol=0)


def test_forward_kinematics_kernel_equals_the_numpy_model(platform):
    m = platform
    T, _, w = _tables(m)
    rng = np.random.default_rng(3)
    x = np.empty(3)
    for qe in sample_poses(m, 8, rng):
        qa = m.inverse_kinematics(qe)
        guess = qe + rng.normal(size=3) * np.array([5e-3, 5e-3, 2e-2])
        it, st = kk.forward_kinematics_into(T, qa, guess, 1e-14, 50, w, x)
        assert st == 0 and it >= 1
        np.testing.assert_allclose(x, qe, rtol=0, atol=1e-11)
        np.testing.assert_allclose(x, m.forward_kinematics(qa, guess), rtol=0, atol=1e-12)
        # inconsistent encoders: the least-squares pose of the NumPy model
        qa_noisy = qa + rng.normal(size=m.n) * 1e-4
        kk.forward_kinematics_into(T, qa_noisy, guess, 1e-14, 50, w, x)
        sol = m.forward_kinematics_lsq(qa_noisy, guess)
        np.testing.assert_allclose(x, sol.qe, rtol=0, atol=1e-11)
        np.testing.assert_allclose(w.r, sol.inconsistency, rtol=0, atol=1e-11)


def test_out_of_reach_is_reported_with_the_chain(platform):
    m = platform
    T, pl, w = _tables(m)
    far = m.home + np.array([5.0, 0.0, 0.0])
    bad, st = kk.kinematics_into(T, far, w)
    with pytest.raises(Exception) as exc:
        m.inverse_kinematics(far)
    assert bad == exc.value.chain and st in (kk.REACH, kk.STROKE)
    dd = np.empty(3)
    assert dk.forward_dynamics_into(T, pl, far, np.zeros(3), np.zeros(m.n), True, 0, w, dd)[0] >= 0
    assert np.all(np.isnan(dd))


def test_interpreted_kernels_agree_with_compiled():
    m = load_mechanism("4rrr", task="any")
    T, pl, w = _tables(m)
    w2 = kk.platform_work(m.n)
    qe, dqe, tau = (a[0] for a in _states(m, 1, seed=4))
    a, b = np.empty(3), np.empty(3)
    dk.forward_dynamics_into(T, pl, qe, dqe, tau, True, 1e-3, w, a)
    py = getattr(dk.forward_dynamics_into, "py_func", None)
    if py is None:
        pytest.skip("the kernels already run interpreted")
    py(T, pl, qe, dqe, tau, True, 1e-3, w2, b)
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * np.max(np.abs(a)))
