"""Kinematics of the closed mechanism (issue #2): closed-form IK against the geometry,
IK/FK round trips, least-squares FK, the Jacobian S and S' dqe against finite
differences of the IK, workspace measures, the paper's numbers, and the errors that
name the offending chain.

Every reference value here is computed from geometry or by finite differences, never
copied from an earlier run; the paper's angles (notes §1) come from its geometry.
"""

import math

import numpy as np
import pytest

import rapm
from rapm.check import sample_configurations

PRESETS = rapm.preset_names()
MECHS = {name: rapm.load_mechanism(name) for name in PRESETS}
REDUNDANT = [name for name in PRESETS if MECHS[name].n > 2]
NON_REDUNDANT = [name for name in PRESETS if MECHS[name].n == 2]


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def _u(a):
    return np.array([np.cos(a), np.sin(a)])


def _configs(m, count=6, seed=0):
    return sample_configurations(m, count, np.random.default_rng(seed))


def test_presets_cover_both_cases():
    # the n = 2 and n > 2 tests below must not be vacuous
    assert NON_REDUNDANT and REDUNDANT


# ----------------------------------------------------------------- inverse kinematics
def test_ik_satisfies_the_geometry_and_working_mode(mechanism):
    """|A B| = l1, |B O| = l2, phi = direction B -> O, and the elbow lies on the side of
    A -> O that the working mode says (+1: active link counter-clockwise from A -> O)."""
    for qe in _configs(mechanism, seed=11):
        qa = mechanism.inverse_kinematics(qe)
        phi = mechanism.passive_angles(qe)
        for i, c in enumerate(mechanism.params.chains):
            A = np.array(c.base)
            B = A + c.active_length * _u(qa[i])
            assert np.hypot(*(B - A)) == pytest.approx(c.active_length, abs=1e-15)
            assert np.hypot(*(qe - B)) == pytest.approx(c.passive_length, rel=1e-12)
            np.testing.assert_allclose(B + c.passive_length * _u(phi[i]), qe, rtol=0, atol=1e-14)
            ao, ab = qe - A, B - A
            cross = ao[0] * ab[1] - ao[1] * ab[0]
            assert np.sign(cross) == c.working_mode
            assert -np.pi < qa[i] <= np.pi


def test_ik_fk_roundtrip(mechanism):
    for k, qe in enumerate(_configs(mechanism, count=8, seed=1)):
        qa = mechanism.inverse_kinematics(qe)
        sol = mechanism.forward_kinematics_lsq(qa)  # from the circle-intersection start
        np.testing.assert_allclose(sol.qe, qe, rtol=0, atol=1e-12)
        assert np.max(np.abs(sol.inconsistency)) < 1e-12
        guess = qe + np.random.default_rng(k).normal(0.0, 5e-3, 2)
        np.testing.assert_allclose(
            mechanism.forward_kinematics(qa, guess=guess), qe, rtol=0, atol=1e-12
        )


@pytest.mark.parametrize("name", NON_REDUNDANT)
def test_fk_is_exact_for_two_chains(name):
    """n = 2: any assembling pair of encoder readings is explained exactly."""
    m = MECHS[name]
    rng = np.random.default_rng(2)
    for qe in _configs(m, seed=2):
        qa = m.inverse_kinematics(qe) + rng.uniform(-0.02, 0.02, m.n)
        sol = m.forward_kinematics_lsq(qa)
        assert np.max(np.abs(sol.inconsistency)) < 1e-12
        np.testing.assert_allclose(m.inverse_kinematics(sol.qe), qa, rtol=0, atol=1e-12)
        # and the point is the intersection of the circles of radius l2 about the elbows
        for i, c in enumerate(m.params.chains):
            B = np.array(c.base) + c.active_length * _u(qa[i])
            assert np.hypot(*(sol.qe - B)) == pytest.approx(c.passive_length, rel=1e-12)


@pytest.mark.parametrize("name", REDUNDANT)
def test_fk_lsq_with_inconsistent_encoders(name):
    """n > 2, one encoder perturbed: the readings no longer assemble, the inconsistency is
    non-zero, and qe is the least-squares optimum of |qa - IK(qe)|^2: the gradient
    -2 S^T r vanishes and no nearby point does better."""
    m = MECHS[name]
    rng = np.random.default_rng(3)
    for qe in _configs(m, seed=3):
        for j in range(m.n):
            qa = m.inverse_kinematics(qe)
            delta = 2e-3 * (1.0 if rng.uniform() < 0.5 else -1.0)
            qa[j] += delta
            sol = m.forward_kinematics_lsq(qa)
            r = _wrap(qa - m.inverse_kinematics(sol.qe))
            np.testing.assert_allclose(sol.inconsistency, r, rtol=0, atol=1e-14)
            S0 = m.jacobian(qe)
            N0 = np.eye(m.n) - S0 @ np.linalg.pinv(S0)
            first_order = N0[:, j] * delta  # the part of the kick no motion explains
            assert np.linalg.norm(r) > 0.5 * np.linalg.norm(first_order) > 0
            np.testing.assert_allclose(
                r, first_order, rtol=0, atol=0.05 * np.linalg.norm(first_order)
            )
            S = m.jacobian(sol.qe)
            grad = S.T @ r
            assert np.max(np.abs(grad)) < 1e-10 * np.max(np.abs(S)) * np.max(np.abs(r)) + 1e-13
            cost = r @ r
            for d in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.6, -0.8])):
                for s in (1e-5, -1e-5):
                    rr = _wrap(qa - m.inverse_kinematics(sol.qe + s * d))
                    assert rr @ rr > cost
            # so the residual lies in the null space of S^T at the solution
            N = np.eye(m.n) - S @ np.linalg.pinv(S)
            np.testing.assert_allclose(N @ r, r, rtol=0, atol=1e-9 * np.linalg.norm(r))


# ---------------------------------------------------------------- Jacobian and rate
def _ik_fd(m, qe, d, h):
    """Central first and second differences of the IK along direction d (wrapped)."""
    qp = m.inverse_kinematics(qe + h * d)
    q0 = m.inverse_kinematics(qe)
    qm = m.inverse_kinematics(qe - h * d)
    first = _wrap(qp - qm) / (2 * h)
    second = (_wrap(qp - q0) - _wrap(q0 - qm)) / h**2
    return first, second


def test_jacobian_against_fd_of_ik(mechanism):
    for qe in _configs(mechanism, seed=4):
        S = mechanism.jacobian(qe)
        assert S.shape == (mechanism.n, 2)
        S_fd = np.column_stack([_ik_fd(mechanism, qe, d, 1e-6)[0] for d in np.eye(2)])
        np.testing.assert_allclose(S, S_fd, rtol=0, atol=1e-7 * np.max(np.abs(S)))
        # the closed form of the rows: u(phi_i)^T / (l1 sin(phi_i - qa_i))
        qa, phi = mechanism.inverse_kinematics(qe), mechanism.passive_angles(qe)
        l1 = np.array([c.active_length for c in mechanism.params.chains])
        rows = np.column_stack([np.cos(phi), np.sin(phi)]) / (l1 * np.sin(phi - qa))[:, None]
        np.testing.assert_allclose(S, rows, rtol=1e-13)


def test_jacobian_rate_against_fd_of_ik(mechanism):
    """Along the straight line qe + t dqe (ddqe = 0): d^2 qa / dt^2 = S' dqe."""
    rng = np.random.default_rng(5)
    for qe in _configs(mechanism, seed=5):
        dqe = rng.normal(0.0, 0.3, 2)
        Sd = mechanism.jacobian_rate(qe, dqe)
        h = 2e-4 / np.linalg.norm(dqe)  # Richardson: O(h^4) second difference
        second = (4 * _ik_fd(mechanism, qe, dqe, h / 2)[1] - _ik_fd(mechanism, qe, dqe, h)[1]) / 3
        np.testing.assert_allclose(Sd, second, rtol=0, atol=1e-5 * np.max(np.abs(Sd)))
        # and by differentiating S itself: (S(qe + h dqe) - S(qe - h dqe)) / 2h  dqe
        h = 1e-6
        Sd_fd = (
            (mechanism.jacobian(qe + h * dqe) - mechanism.jacobian(qe - h * dqe)) @ dqe / (2 * h)
        )
        np.testing.assert_allclose(Sd, Sd_fd, rtol=0, atol=1e-7 * np.max(np.abs(Sd)))
        # the closed form (l1 dqa^2 cos(phi - qa) + l2 dphi^2) / (l1 sin(phi - qa)), with
        # dqa = u(phi).dqe / (l1 s) and dphi = -u(qa).dqe / (l2 s)
        qa, phi = mechanism.inverse_kinematics(qe), mechanism.passive_angles(qe)
        for i, c in enumerate(mechanism.params.chains):
            l1, l2, sn = c.active_length, c.passive_length, np.sin(phi[i] - qa[i])
            w_a = _u(phi[i]) @ dqe / (l1 * sn)
            w_p = -_u(qa[i]) @ dqe / (l2 * sn)
            ref = (l1 * w_a**2 * np.cos(phi[i] - qa[i]) + l2 * w_p**2) / (l1 * sn)
            assert Sd[i] == pytest.approx(ref, rel=1e-11, abs=1e-13)
        # quadratic in dqe
        np.testing.assert_allclose(mechanism.jacobian_rate(qe, 3.0 * dqe), 9.0 * Sd, rtol=1e-12)


def test_active_velocity_and_acceleration_along_a_trajectory(mechanism):
    """qe(t) = home + a sin(w t) + b t^2 (curved, accelerating): qa(t) = IK(qe(t)) and its
    time derivatives by central differences equal S dqe and S ddqe + S' dqe."""
    rng = np.random.default_rng(6)
    a = rng.uniform(-0.02, 0.02, 2)
    b = rng.uniform(-0.05, 0.05, 2)
    w = 3.0
    c0 = mechanism.home

    def q(t):
        return c0 + a * np.sin(w * t) + b * t**2

    def dq(t):
        return a * w * np.cos(w * t) + 2 * b * t

    def ddq(t):
        return -a * w**2 * np.sin(w * t) + 2 * b

    h = 1e-4
    for t in np.linspace(0.0, 1.0, 7):
        qp, q0, qm = (mechanism.inverse_kinematics(q(s)) for s in (t + h, t, t - h))
        v_fd = _wrap(qp - qm) / (2 * h)
        a_fd = (_wrap(qp - q0) - _wrap(q0 - qm)) / h**2
        v = mechanism.active_velocity(q(t), dq(t))
        acc = mechanism.active_acceleration(q(t), dq(t), ddq(t))
        np.testing.assert_allclose(v, v_fd, rtol=0, atol=1e-7 * np.max(np.abs(v)))
        np.testing.assert_allclose(acc, a_fd, rtol=0, atol=1e-5 * np.max(np.abs(acc)))


# ------------------------------------------------------------------ workspace measures
def _point_out_of_reach_of_only(m, i, beyond):
    """A point at distance l1 + l2 + beyond from A_i that every other chain reaches."""
    c = m.params.chains[i]
    A = np.array(c.base)
    L = c.active_length + c.passive_length
    for ang in np.linspace(-np.pi, np.pi, 720, endpoint=False):
        p = A + (L + beyond) * _u(ang)
        margin = m.reach_margin(p)
        if all(margin[j] > 1e-3 for j in range(m.n) if j != i):
            return p
    pytest.fail(f"no point found that only chain {i + 1} cannot reach")


def test_reach_margin_matches_the_annulus(mechanism):
    for qe in _configs(mechanism, seed=7):
        margin = mechanism.reach_margin(qe)
        assert np.all(margin > 0)
        for i, c in enumerate(mechanism.params.chains):
            d = math.dist(qe, c.base)
            lo, hi = abs(c.active_length - c.passive_length), c.active_length + c.passive_length
            assert margin[i] == pytest.approx(min(hi - d, d - lo), abs=1e-15)


@pytest.mark.parametrize("name", PRESETS)
def test_beyond_l1_plus_l2_is_out_and_named(name):
    m = MECHS[name]
    for i in range(m.n):
        p = _point_out_of_reach_of_only(m, i, beyond=0.01)
        assert m.reach_margin(p)[i] == pytest.approx(-0.01, abs=1e-12)
        assert not m.in_workspace(p)
        for call in (m.inverse_kinematics, m.jacobian, m.transmission):
            with pytest.raises(rapm.WorkspaceError) as info:
                call(p)
            assert info.value.chain == i
            assert f"chain {i + 1} " in str(info.value)
        with pytest.raises(rapm.WorkspaceError) as info:
            m.task_dynamics(p, np.zeros(2))
        assert info.value.chain == i
        # just inside, the same chain reaches
        q = _point_out_of_reach_of_only(m, i, beyond=-0.01)
        assert m.reach_margin(q)[i] == pytest.approx(0.01, abs=1e-12)
        m.inverse_kinematics(q)


def test_transmission_is_the_sine_of_the_elbow_angle(mechanism):
    """|sin(phi - qa)| = sin(gamma), gamma the interior elbow angle of the triangle A B O
    with sides l1, l2, d: cos(gamma) = (l1^2 + l2^2 - d^2) / (2 l1 l2)."""
    for qe in _configs(mechanism, seed=8):
        t = mechanism.transmission(qe)
        for i, c in enumerate(mechanism.params.chains):
            l1, l2, d = c.active_length, c.passive_length, math.dist(qe, c.base)
            cg = (l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2)
            assert t[i] == pytest.approx(math.sqrt(1 - cg * cg), rel=1e-9)
        assert np.all((t > 0) & (t <= 1))


def test_condition_number_and_in_workspace(mechanism):
    for qe in _configs(mechanism, seed=9):
        S = mechanism.jacobian(qe)
        sv = np.linalg.svd(S, compute_uv=False)
        k = mechanism.condition_number(qe)
        assert k == pytest.approx(sv[0] / sv[-1], rel=1e-10)
        assert k >= 1.0
        assert mechanism.in_workspace(qe, min_transmission=0.3, max_condition=10.0)
        assert not mechanism.in_workspace(qe, max_condition=0.999 * k)
        tmin = np.min(mechanism.transmission(qe))
        assert not mechanism.in_workspace(qe, min_transmission=1.001 * tmin)
        assert mechanism.in_workspace(qe, min_transmission=0.999 * tmin, max_condition=1.001 * k)


# ------------------------------------------------------------------ the paper's machine
def test_paper_start_point_angles(shang):
    """Notes §1: at (0.29, 0.29), q_a = (60.99, 164.75, -65.63) deg and the passive links
    at (-45.28, 67.75, 177.12) deg (from the paper's geometry and the Fig. 1 mode)."""
    qe = np.array([0.29, 0.29])
    np.testing.assert_allclose(
        np.degrees(shang.inverse_kinematics(qe)), [60.99, 164.75, -65.63], rtol=0, atol=0.01
    )
    np.testing.assert_allclose(
        np.degrees(shang.passive_angles(qe)), [-45.28, 67.75, 177.12], rtol=0, atol=0.01
    )
    # and from the notes' closed form, written out here
    for i, c in enumerate(shang.params.chains):
        dx, dy = qe - np.array(c.base)
        d = math.hypot(dx, dy)
        ref = math.atan2(dy, dx) + math.acos(d / (2 * 0.244))
        assert shang.inverse_kinematics(qe)[i] == pytest.approx(_wrap(ref), abs=1e-13)


def test_paper_geometry(shang):
    bases = np.array([c.base for c in shang.params.chains])
    np.testing.assert_array_equal(bases, [[0.0, 0.25], [0.433, 0.0], [0.433, 0.5]])
    for c in shang.params.chains:
        assert (c.active_length, c.passive_length, c.working_mode) == (0.244, 0.244, 1)


def test_paper_circle_is_well_conditioned(shang):
    """Notes §1: along the circle of centre (0.29, 0.25), radius 0.04, cond(S) stays
    within 1.0-1.4 and every chain stays far from its singularity."""
    c = np.array([0.29, 0.25])
    for th in np.linspace(0.0, 2 * np.pi, 73):
        qe = c + 0.04 * _u(th)
        assert 1.0 <= shang.condition_number(qe) <= 1.4
        assert np.min(shang.transmission(qe)) > 0.5
        assert shang.in_workspace(qe)


# ------------------------------------------------------------------------ singularities
@pytest.mark.parametrize("name", PRESETS)
def test_chain_singularity_is_named(name):
    """At |O - A_i| = l1 + l2 - eps chain i's links are (numerically) aligned: the point is
    still reachable, but S does not exist there; the error names the chain."""
    m = MECHS[name]
    for i in range(m.n):
        c = m.params.chains[i]
        A = np.array(c.base)
        L = c.active_length + c.passive_length
        p = _point_out_of_reach_of_only(m, i, beyond=0.0)
        u = (p - A) / np.linalg.norm(p - A)
        aligned = A + (L - 1e-15) * u
        qa = m.inverse_kinematics(aligned)  # reachable
        phi = m.passive_angles(aligned)
        assert abs(math.sin(phi[i] - qa[i])) < 1e-6
        for call in (
            lambda p=aligned: m.jacobian(p),
            lambda p=aligned: m.jacobian_rate(p, np.ones(2)),
            lambda p=aligned: m.task_dynamics(p, np.zeros(2)),
            lambda p=aligned: m.forward_dynamics(p, np.zeros(2), np.zeros(m.n)),
        ):
            with pytest.raises(rapm.SingularityError) as info:
                call()
            assert info.value.chain == i
            assert f"chain {i + 1} " in str(info.value)
        # at l1 + l2 - 1e-12 the transmission is ~sqrt(2 L eps / (l1 l2)), a few 1e-6:
        near = A + (L - 1e-12) * u
        t = m.transmission(near)[i]
        expected = math.sqrt(2 * L * 1e-12 / (c.active_length * c.passive_length))
        assert t == pytest.approx(expected, rel=0.05)
        with pytest.raises(rapm.SingularityError) as info:
            m.jacobian(near, min_transmission=10 * t)
        assert info.value.chain == i
        m.jacobian(near, min_transmission=0.1 * t)
