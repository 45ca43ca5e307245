"""The numba-compiled kernels and their interpreted ``.py_func`` agree to 1e-12.

``kernel.py_func`` runs the kernel's own body in Python (the kernels it calls stay
compiled), so each comparison checks that one kernel's compiled body computes what
its source says. Skipped when the JIT is disabled (``RAPM_DISABLE_JIT=1``): there the
two are the same function.
"""

import numpy as np
import pytest

from rapm import _jit
from rapm.check import sample_configurations
from rapm.dynamics import distribution, friction, open_chain, task
from rapm.kinematics import chain, parallel
from rapm.simulation import integrators

pytestmark = pytest.mark.skipif(
    not _jit.JIT_ENABLED, reason="numba JIT disabled (RAPM_DISABLE_JIT): nothing to compare"
)


def _same(a, b, tol=1e-12):
    """Compiled and interpreted outputs agree (recursively over tuples)."""
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y, tol)
        return
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_allclose(
        a, b, rtol=tol, atol=tol * max(1.0, float(np.max(np.abs(b), initial=0)))
    )


def _both(fn, *args):
    assert hasattr(fn, "py_func") and fn.py_func is not fn  # really compiled
    return fn(*args), fn.py_func(*args)


@pytest.fixture
def states(mechanism):
    rng = np.random.default_rng(77)
    pts = sample_configurations(mechanism, 4, rng)
    return [
        (
            qe,
            rng.normal(0.0, 0.3, 2),
            rng.normal(0.0, 1.0, mechanism.n),
            rng.uniform(0.2, 5, mechanism.n),
        )
        for qe in pts
    ]


def test_kinematics_kernels(mechanism, states):
    P = mechanism.P
    rng = np.random.default_rng(78)
    for qe, dqe, _, _ in states:
        _same(*_both(chain.inverse_kinematics, P, qe))
        _same(*_both(chain.reach_margin, P, qe))
        qa, phi, _ = chain.inverse_kinematics(P, qe)
        _same(*_both(parallel.jacobian_from_angles, P, qa, phi))
        _same(*_both(parallel.jacobian_rate_from_angles, P, qa, phi, dqe))
        _same(*_both(parallel.joint_rates, P, qa, phi, dqe))
        qa_noisy = qa + rng.normal(0.0, 1e-3, mechanism.n)
        for args in ((np.zeros(2), False), (qe + 1e-3, True)):
            got, ref = _both(parallel.forward_kinematics, P, qa_noisy, args[0], args[1], 1e-14, 50)
            _same(got, ref)
            assert got[3] == 0  # converged
        S, _ = parallel.jacobian_from_angles(P, qa, phi)
        _same(*_both(parallel.singular_values, S))


def test_dynamics_kernels(mechanism, states):
    P, me = mechanism.P, mechanism.me
    for qe, dqe, tau, _ in states:
        _same(*_both(task.task_model, P, me, qe, dqe))
        _same(*_both(task.task_dynamics_relative, P, me, qe, dqe))
        _same(*_both(task.kinetic_energy, P, me, qe, dqe))
        for use_friction, smoothing in ((False, 0.0), (True, 0.0), (True, 0.05)):
            _same(*_both(task.forward_dynamics, P, me, qe, dqe, tau, use_friction, smoothing))
        qa, phi, _ = chain.inverse_kinematics(P, qe)
        for i in range(mechanism.n):
            _same(*_both(open_chain.open_chain_absolute, P, i, qa[i], phi[i], dqe[0], dqe[1]))
            _same(
                *_both(open_chain.open_chain_relative, P, i, qa[i], phi[i] - qa[i], dqe[0], dqe[1])
            )


def test_friction_kernel(mechanism):
    rng = np.random.default_rng(79)
    for P in (
        mechanism.P,
        mechanism.with_params(
            mechanism.params.replace_chains(static_friction=0.6, stribeck_velocity=0.02)
        ).P,
    ):
        for _ in range(5):
            dqa = rng.normal(0.0, 0.5, mechanism.n)
            for smoothing in (0.0, 0.01, 1.0):
                _same(*_both(friction.friction, P, dqa, smoothing))
        _same(*_both(friction.friction, P, np.zeros(mechanism.n), 0.0))


def test_distribution_kernels(mechanism, states):
    P = mechanism.P
    rng = np.random.default_rng(80)
    for qe, _, tau, w in states:
        qa, phi, _ = chain.inverse_kinematics(P, qe)
        S, _ = parallel.jacobian_from_angles(P, qa, phi)
        tau_e = rng.normal(0.0, 5.0, 2)
        _same(*_both(distribution.distribute_weighted, S, tau_e, w))
        _same(*_both(distribution.distribute_min_norm, S, tau_e))
        _same(*_both(distribution.null_space_projector, S))
        _same(*_both(distribution.add_preload, S, tau, rng.normal(0.0, 10.0, mechanism.n)))


def test_integrator_kernels(mechanism, states):
    P, me = mechanism.P, mechanism.me
    for qe, dqe, tau, _ in states:
        x = np.concatenate([qe, dqe])
        for use_friction, smoothing in ((False, 0.0), (True, 0.02)):
            got, ref = _both(
                integrators.rk4_step, P, me, x, 0.1 * tau, 2e-3, use_friction, smoothing
            )
            _same(got, ref)
            assert got[1] == -1
            _same(
                *_both(
                    integrators.rk4_advance, P, me, x, 0.1 * tau, 2e-3, 4, use_friction, smoothing
                )
            )


def test_compiled_and_interpreted_report_the_same_failure(shang):
    """Out of reach: both return the same bad-chain index and NaNs."""
    far = np.array([2.0, 2.0])
    got, ref = _both(chain.inverse_kinematics, shang.P, far)
    assert got[2] == ref[2] == 0
    assert np.all(np.isnan(got[0])) and np.all(np.isnan(ref[0]))
    got, ref = _both(
        integrators.rk4_step,
        shang.P,
        shang.me,
        np.array([2.0, 2.0, 0, 0]),
        np.zeros(3),
        1e-3,
        False,
        0.0,
    )
    assert got[1] == ref[1] == 0
