"""The derived facts of the project notes (§4), checked on the paper's geometry.

These depend only on the paper's published geometry (bases, link lengths) and the
working mode, not on the estimated dynamic parameters."""

import numpy as np

from rapm.control.coordination import neighbour_differences

CENTRE = np.array([0.29, 0.25])


def _D(n):
    return np.array([neighbour_differences(e) for e in np.eye(n)]).T


def test_literal_map_puts_a_fast_error_pole(shang):
    """Notes §4: at the circle centre S^T D S has eigenvalues ~ 41.5 +- 24.0j, so with
    R = 30 the coupling pole (~1250 1/s) is 2.5 per 2 ms sample: beyond what a sampled
    loop with a one-sample-old velocity can follow."""
    S = shang.jacobian(CENTRE)
    ev = np.linalg.eigvals(S.T @ _D(3) @ S)
    ev = ev[np.argsort(ev.imag)]
    np.testing.assert_allclose(ev, [41.5 - 24.0j, 41.5 + 24.0j], atol=0.1)
    assert 30.0 * ev[0].real * 0.002 > 2.0  # R Re(lambda) T_s


def test_pinv_map_keeps_the_neighbour_difference_spectrum(shang):
    """With S^+, the coupling acts like D itself restricted to range(S): D's non-zero
    eigenvalues are 3/2 +- (sqrt 3 / 2) j, and range(S) is nearly orthogonal to D's null
    vector (1, 1, 1) -- the common mode that the coordination errors cannot see."""
    S = shang.jacobian(CENTRE)
    D = _D(3)
    ev = np.sort_complex(np.linalg.eigvals(np.linalg.pinv(S) @ D @ S))
    np.testing.assert_allclose(
        ev, [1.5 - np.sqrt(3) / 2 * 1j, 1.5 + np.sqrt(3) / 2 * 1j], atol=1e-4
    )
    ones = np.ones(3) / np.sqrt(3)
    q, _ = np.linalg.qr(S)
    assert np.linalg.norm(q.T @ ones) < 1e-2  # (1,1,1) is (nearly) in the null space of S^T
    assert np.allclose(D @ np.ones(3), 0.0)


def test_first_order_joint_error_is_S_times_task_error(shang, rng):
    """Notes §4: to first order e_a = S e_t, so eps_a = D S e_t carries nothing beyond
    e_t on an exact model."""
    qe = CENTRE
    et = 1e-6 * rng.normal(size=2)
    ea = shang.inverse_kinematics(qe + et) - shang.inverse_kinematics(qe)
    np.testing.assert_allclose(ea, shang.jacobian(qe) @ et, rtol=0, atol=1e-10)
