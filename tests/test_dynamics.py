"""Dynamics of the closed mechanism (issue #2): eq. (1) of the paper,
``Me ddqe + Ce dqe + S^T f_a = S^T tau_a``.

Proved here on every preset, at seeded random states: Me is SPD and equals the kinetic
energy computed independently from the link COM velocities; Me' - 2 Ce is skew; the
open chains' C_i are the Christoffel matrices of their M_i; absolute and relative
derivations agree; forward/inverse dynamics invert each other (friction, weights,
preload); the torque distribution's algebra; the friction model's limits; energy is
conserved in free motion and the work-energy balance holds under torques and friction.
"""

import math

import numpy as np
import pytest

import rapm
from rapm.check import sample_configurations
from rapm.simulation.integrators import rk4_advance

T_REL = np.array([[1.0, 0.0], [1.0, 1.0]])  # theta_abs = T theta_rel


def _configs(m, count=6, seed=0):
    return sample_configurations(m, count, np.random.default_rng(seed))


def _u(a):
    return np.array([np.cos(a), np.sin(a)])


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


# ------------------------------------------------------------------- inertia matrix
def test_mass_matrix_spd(mechanism):
    for qe in _configs(mechanism, seed=20):
        Me, _ = mechanism.task_dynamics(qe, np.zeros(2))
        assert _rel(Me, Me.T) < 1e-14
        ev = np.linalg.eigvalsh(Me)
        # sum_i G_i^T M_i G_i is PSD (each M_i is SPD), so Me >= me I
        assert ev[0] >= mechanism.me * (1 - 1e-12)
        assert ev[0] > 0


def _kinetic_energy_from_links(m, qe, dqe, h=1e-6):
    """T from the links directly: COM positions from the IK geometry, velocities and
    angular rates by central differences along qe + t dqe. Independent of Me."""

    def state(q):
        qa, phi = m.inverse_kinematics(q), m.passive_angles(q)
        out = []
        for i, c in enumerate(m.params.chains):
            A = np.array(c.base)
            g1 = A + c.active_com * _u(qa[i])
            g2 = A + c.active_length * _u(qa[i]) + c.passive_com * _u(phi[i])
            out.append((g1, g2, qa[i], phi[i]))
        return out

    sp, sm = state(qe + h * dqe), state(qe - h * dqe)
    T = 0.5 * m.me * dqe @ dqe
    for c, (g1p, g2p, ap, pp), (g1m, g2m, am, pm) in zip(m.params.chains, sp, sm, strict=True):
        v1 = (g1p - g1m) / (2 * h)
        v2 = (g2p - g2m) / (2 * h)
        w1 = math.remainder(ap - am, 2 * math.pi) / (2 * h)
        w2 = math.remainder(pp - pm, 2 * math.pi) / (2 * h)
        T += 0.5 * c.active_mass * v1 @ v1 + 0.5 * (c.active_inertia + c.rotor_inertia) * w1**2
        T += 0.5 * c.passive_mass * v2 @ v2 + 0.5 * c.passive_inertia * w2**2
    return T


def test_mass_matrix_is_the_kinetic_energy_of_the_links(mechanism):
    rng = np.random.default_rng(21)
    for qe in _configs(mechanism, seed=21):
        Me, _ = mechanism.task_dynamics(qe, np.zeros(2))
        dqe = rng.normal(0.0, 0.3, 2)
        T = _kinetic_energy_from_links(mechanism, qe, dqe)
        assert 0.5 * dqe @ Me @ dqe == pytest.approx(T, rel=1e-8)
        assert mechanism.kinetic_energy(qe, dqe) == pytest.approx(T, rel=1e-8)
        # every entry, by polarisation: Me_jk = T(e_j + e_k) - T(e_j) - T(e_k)
        e = np.eye(2)
        Tj = [_kinetic_energy_from_links(mechanism, qe, e[j]) for j in range(2)]
        M_ref = np.array(
            [
                [
                    _kinetic_energy_from_links(mechanism, qe, e[j] + e[k]) - Tj[j] - Tj[k]
                    if j != k
                    else 2 * Tj[j]
                    for k in range(2)
                ]
                for j in range(2)
            ]
        )
        np.testing.assert_allclose(Me, M_ref, rtol=0, atol=1e-7 * np.max(np.abs(Me)))


# ------------------------------------------------------------------ Coriolis matrix
def test_skew_symmetry(mechanism):
    """Me' - 2 Ce is skew-symmetric (Me' by central differences along dqe)."""
    rng = np.random.default_rng(22)
    h = 1e-6
    for qe in _configs(mechanism, seed=22):
        dqe = rng.normal(0.0, 0.3, 2)
        _, Ce = mechanism.task_dynamics(qe, dqe)
        Md = (
            mechanism.task_dynamics(qe + h * dqe, dqe)[0]
            - mechanism.task_dynamics(qe - h * dqe, dqe)[0]
        ) / (2 * h)
        N = Md - 2 * Ce
        assert np.max(np.abs(N + N.T)) < 1e-7 * np.max(np.abs(Ce))
        # Ce is linear in dqe and not symmetric in general (else N would vanish)
        np.testing.assert_allclose(
            mechanism.task_dynamics(qe, -2.5 * dqe)[1], -2.5 * Ce, rtol=1e-12, atol=1e-15
        )


def _christoffel_fd(Mfun, th, dth, h=1e-6):
    """C_kj = sum_i 1/2 (dM_kj/dth_i + dM_ki/dth_j - dM_ij/dth_k) dth_i, dM by central FD."""
    dM = []
    for i in range(2):
        e = np.eye(2)[i] * h
        dM.append((Mfun(th + e) - Mfun(th - e)) / (2 * h))
    C = np.zeros((2, 2))
    for k in range(2):
        for j in range(2):
            C[k, j] = sum(
                0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * dth[i] for i in range(2)
            )
    return C


@pytest.mark.parametrize("coordinates", ["absolute", "relative"])
def test_open_chain_coriolis_is_christoffel(mechanism, coordinates):
    rng = np.random.default_rng(23)
    for i in range(mechanism.n):
        for _ in range(3):
            th = rng.uniform(-np.pi, np.pi, 2)
            dth = rng.normal(0.0, 2.0, 2)

            def Mfun(t, i=i, dth=dth):
                return mechanism.open_chain_dynamics(i, t, dth, coordinates)[0]

            M, C = mechanism.open_chain_dynamics(i, th, dth, coordinates)
            np.testing.assert_allclose(C, _christoffel_fd(Mfun, th, dth), rtol=0, atol=1e-9)
            assert np.all(np.linalg.eigvalsh(M) > 0)


def test_absolute_and_relative_coordinates_agree(mechanism):
    rng = np.random.default_rng(24)
    for qe in _configs(mechanism, seed=24):
        dqe = rng.normal(0.0, 0.3, 2)
        Me, Ce = mechanism.task_dynamics(qe, dqe)
        Me_r, Ce_r = mechanism.task_dynamics_relative(qe, dqe)
        assert _rel(Me_r, Me) < 1e-12
        assert _rel(Ce_r, Ce) < 1e-12
    # and chain by chain: M_rel = T^T M_abs T, C_rel = T^T C_abs T
    for i in range(mechanism.n):
        qa, qb, dqa, dqb = rng.uniform(-3, 3, 4)
        M_r, C_r = mechanism.open_chain_dynamics(i, (qa, qb), (dqa, dqb), "relative")
        M_a, C_a = mechanism.open_chain_dynamics(i, (qa, qa + qb), (dqa, dqa + dqb))
        np.testing.assert_allclose(M_r, T_REL.T @ M_a @ T_REL, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(C_r, T_REL.T @ C_a @ T_REL, rtol=1e-13, atol=1e-15)


# -------------------------------------------------------------- forward / inverse
@pytest.mark.parametrize(
    "kw",
    [
        {"friction": False},
        {"friction": True},
        {"friction": True, "smoothing": 0.05},
        {"friction": True, "weights": "random"},
        {"friction": True, "preload": "random"},
        {"friction": True, "weights": "random", "preload": "random", "smoothing": 0.01},
    ],
    ids=["no-friction", "friction", "smooth", "weights", "preload", "all"],
)
def test_forward_inverse_roundtrip(mechanism, kw):
    rng = np.random.default_rng(25)
    n = mechanism.n
    for qe in _configs(mechanism, seed=25):
        dqe = rng.normal(0.0, 0.3, 2)
        ddqe = rng.normal(0.0, 2.0, 2)
        args = dict(kw)
        if args.get("weights") == "random":
            args["weights"] = rng.uniform(0.2, 5.0, n)
        if args.get("preload") == "random":
            args["preload"] = rng.normal(0.0, 10.0, n)
        tau = mechanism.inverse_dynamics(qe, dqe, ddqe, **args)
        fwd = {k: v for k, v in args.items() if k in ("friction", "smoothing")}
        back = mechanism.forward_dynamics(qe, dqe, tau, **fwd)
        assert _rel(back, ddqe) < 1e-10
        # and eq. (1) itself
        Me, Ce = mechanism.task_dynamics(qe, dqe)
        S = mechanism.jacobian(qe)
        f = (
            mechanism.friction(S @ dqe, args.get("smoothing", 0.0))
            if args["friction"]
            else np.zeros(n)
        )
        np.testing.assert_allclose(
            S.T @ (tau - f), Me @ ddqe + Ce @ dqe, rtol=0, atol=1e-10 * np.max(np.abs(tau))
        )


def test_friction_is_in_joint_space(mechanism):
    """With friction on, the torques differ from the frictionless ones by exactly f_a."""
    rng = np.random.default_rng(26)
    qe = _configs(mechanism, 1, seed=26)[0]
    dqe, ddqe = rng.normal(0, 0.3, 2), rng.normal(0, 2, 2)
    t1 = mechanism.inverse_dynamics(qe, dqe, ddqe, friction=True)
    t0 = mechanism.inverse_dynamics(qe, dqe, ddqe, friction=False)
    fa = mechanism.friction(mechanism.active_velocity(qe, dqe))
    np.testing.assert_allclose(t1 - t0, fa, rtol=0, atol=1e-14)
    assert np.all(np.abs(fa) > 0)


# ------------------------------------------------------------------- distribution
def test_distribution_algebra(mechanism):
    rng = np.random.default_rng(27)
    n = mechanism.n
    for qe in _configs(mechanism, seed=27):
        S = mechanism.jacobian(qe)
        # S^T (S^T)^+ = I, with (S^T)^+ from numpy and from the distribution
        pinv = np.linalg.pinv(S.T)
        np.testing.assert_allclose(S.T @ pinv, np.eye(2), rtol=0, atol=1e-12)
        cols = np.column_stack([mechanism.distribute(S, e) for e in np.eye(2)])
        np.testing.assert_allclose(cols, pinv, rtol=0, atol=1e-12 * np.max(np.abs(pinv)))
        np.testing.assert_allclose(S.T @ cols, np.eye(2), rtol=0, atol=1e-12)
        tau_e = rng.normal(0.0, 5.0, 2)
        # min norm: tau in range(S); weighted: W tau in range(S) (the KKT condition)
        N = np.eye(n) - S @ np.linalg.pinv(S)
        tau = mechanism.distribute(S, tau_e)
        assert np.max(np.abs(N @ tau)) < 1e-12 * np.max(np.abs(tau))
        w = rng.uniform(0.2, 5.0, n)
        tw = mechanism.distribute(S, tau_e, weights=w)
        np.testing.assert_allclose(S.T @ tw, tau_e, rtol=0, atol=1e-12 * np.max(np.abs(tau_e)))
        assert np.max(np.abs(N @ (w * tw))) < 1e-12 * np.max(np.abs(w * tw))
        if n > 2:  # any other solution costs more
            z = N @ rng.normal(size=n)
            assert np.sum(w * tw**2) < np.sum(w * (tw + 1e-3 * z) ** 2)
            assert tau @ tau < (tau + 1e-3 * z) @ (tau + 1e-3 * z)
        # the preload adds exactly its null-space part
        t0 = rng.normal(0.0, 10.0, n)
        tp = mechanism.distribute(S, tau_e, preload=t0)
        np.testing.assert_allclose(tp - tau, N @ t0, rtol=0, atol=1e-12 * np.max(np.abs(t0)))


def test_null_space_preload_changes_no_acceleration(mechanism):
    rng = np.random.default_rng(28)
    n = mechanism.n
    for qe in _configs(mechanism, seed=28):
        dqe, ddqe = rng.normal(0, 0.3, 2), rng.normal(0, 2, 2)
        pre = rng.normal(0.0, 20.0, n)
        tau = mechanism.inverse_dynamics(qe, dqe, ddqe)
        tau_p = mechanism.inverse_dynamics(qe, dqe, ddqe, preload=pre)
        if n > 2:
            assert np.linalg.norm(tau_p - tau) > 1e-3 * np.linalg.norm(pre)
        else:  # n = 2: S^T is invertible, no internal load exists
            np.testing.assert_allclose(tau_p, tau, rtol=0, atol=1e-10 * np.linalg.norm(pre))
        a0 = mechanism.forward_dynamics(qe, dqe, tau)
        a1 = mechanism.forward_dynamics(qe, dqe, tau_p)
        np.testing.assert_allclose(a1, a0, rtol=0, atol=1e-10 * np.max(np.abs(a0)))
        # a null-space torque alone, from rest with friction off, moves nothing
        S = mechanism.jacobian(qe)
        z = (np.eye(n) - S @ np.linalg.pinv(S)) @ pre
        a = mechanism.forward_dynamics(qe, np.zeros(2), z, friction=False)
        assert np.max(np.abs(a)) < 1e-12 * max(1.0, np.max(np.abs(z)))


# ---------------------------------------------------------------------- friction
def _chain_params(m, i):
    c = m.params.chains[i]
    return c.coulomb_friction, c.viscous_friction, c.static_friction, c.stribeck_velocity


def test_friction_coulomb_viscous_closed_form(mechanism):
    rng = np.random.default_rng(29)
    for _ in range(5):
        v = rng.normal(0.0, 1.0, mechanism.n)
        f = mechanism.friction(v)
        for i in range(mechanism.n):
            fc, fv, _, vs = _chain_params(mechanism, i)
            assert vs == 0.0  # the presets are plain Coulomb + viscous
            assert f[i] == pytest.approx(fc * np.sign(v[i]) + fv * v[i], rel=1e-14)
        np.testing.assert_allclose(mechanism.friction(-v), -f, rtol=1e-15)
        assert np.all(f * v > 0)  # dissipative
    np.testing.assert_array_equal(mechanism.friction(np.zeros(mechanism.n)), 0.0)


def test_friction_smoothing_limits(mechanism):
    rng = np.random.default_rng(30)
    v = rng.normal(0.0, 1.0, mechanism.n)
    fc = np.array([_chain_params(mechanism, i)[0] for i in range(mechanism.n)])
    fv = np.array([_chain_params(mechanism, i)[1] for i in range(mechanism.n)])
    f0 = mechanism.friction(v)
    for s in (1e-1, 1e-2, 1e-3):
        fs = mechanism.friction(v, smoothing=s)
        # exactly Fc (sgn - tanh) apart, which vanishes as s -> 0
        np.testing.assert_allclose(f0 - fs, fc * (np.sign(v) - np.tanh(v / s)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(mechanism.friction(v, smoothing=1e-9), f0, rtol=1e-15)
    # wide smoothing: linear, Fc v / s + Fv v
    small = 1e-6 * v
    np.testing.assert_allclose(
        mechanism.friction(small, smoothing=1.0), (fc + fv) * small, rtol=1e-9
    )
    with pytest.raises(rapm.ParameterError):
        mechanism.friction(v, smoothing=-1.0)


def test_stribeck_friction(shang):
    fc = shang.params.chains[0].coulomb_friction
    fv = shang.params.chains[0].viscous_friction
    fs, vs = 2.0 * fc, 0.05
    m = shang.with_params(shang.params.replace_chains(static_friction=fs, stribeck_velocity=vs))
    # just above rest: the breakaway level F_s; far above v_s: Coulomb + viscous
    f = m.friction(np.array([1e-9, -1e-9, 1e-9]))
    np.testing.assert_allclose(f, np.array([1, -1, 1]) * fs, rtol=1e-9)
    v = np.array([1.0, -2.0, 3.0])
    np.testing.assert_allclose(m.friction(v), shang.friction(v), rtol=1e-15)
    # at v = v_s the peak has decayed by 1/e
    g = fc + (fs - fc) * math.exp(-1.0)
    assert m.friction(np.full(3, vs))[0] == pytest.approx(g + fv * vs, rel=1e-14)
    # decreasing from F_s to F_c (the Stribeck dip) for the Coulomb part
    vv = np.linspace(1e-6, 0.5, 50)
    coul = np.array([m.friction(np.full(3, x))[0] - fv * x for x in vv])
    assert np.all(np.diff(coul) <= 0) and coul[0] > coul[-1] + 0.9 * (fs - fc)
    # stribeck_velocity = 0 is plain Coulomb, whatever static_friction says
    m0 = shang.with_params(shang.params.replace_chains(static_friction=fs, stribeck_velocity=0.0))
    rng = np.random.default_rng(31)
    for _ in range(5):
        v = rng.normal(0.0, 0.1, 3)
        np.testing.assert_array_equal(m0.friction(v), shang.friction(v))
        np.testing.assert_array_equal(m0.friction(v, 0.01), shang.friction(v, 0.01))


# ------------------------------------------------------------------------ energy
def test_free_motion_conserves_kinetic_energy(mechanism):
    """No torque, no friction: T is constant along the rk4_advance solution over 1 s."""
    rng = np.random.default_rng(32)
    qe0 = mechanism.home
    d = rng.normal(size=2)
    dqe0 = 0.02 * d / np.linalg.norm(d)
    x0 = np.concatenate([qe0, dqe0])
    x1, status = rk4_advance(
        mechanism.P, mechanism.me, x0, np.zeros(mechanism.n), 1.0, 5000, False, 0.0
    )
    assert status == -1
    assert np.linalg.norm(x1[:2] - qe0) > 0.005  # it did move
    T0 = mechanism.kinetic_energy(x0[:2], x0[2:])
    T1 = mechanism.kinetic_energy(x1[:2], x1[2:])
    assert abs(T1 - T0) / T0 < 1e-8
    # with friction on it must lose energy
    x2, _ = rk4_advance(mechanism.P, mechanism.me, x0, np.zeros(mechanism.n), 0.05, 500, True, 0.01)
    assert mechanism.kinetic_energy(x2[:2], x2[2:]) < 0.5 * T0


def test_work_energy_balance(mechanism):
    """Integrate [qe, dqe, W] with W' = (tau - f_a)^T dqa under time-varying torques and
    (smoothed) friction: the work done equals the change of kinetic energy."""
    rng = np.random.default_rng(33)
    n = mechanism.n
    tau0 = rng.normal(0.0, 0.5, n)
    om = rng.uniform(2.0, 6.0, n)
    smooth = 0.1

    def tau(t):
        return tau0 * np.cos(om * t)

    def rhs(t, y):
        qe, dqe = y[:2], y[2:4]
        ta = tau(t)
        acc = mechanism.forward_dynamics(qe, dqe, ta, friction=True, smoothing=smooth)
        dqa = mechanism.active_velocity(qe, dqe)
        p = (ta - mechanism.friction(dqa, smooth)) @ dqa
        return np.concatenate([dqe, acc, [p, abs(ta @ dqa)]])

    y = np.concatenate([mechanism.home, rng.normal(0.0, 0.05, 2), [0.0, 0.0]])
    T0 = mechanism.kinetic_energy(y[:2], y[2:4])
    dt, t = 5e-4, 0.0  # RK4's error in the balance falls 16x per halving of dt
    for _ in range(1000):
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, y + dt / 2 * k1)
        k3 = rhs(t + dt / 2, y + dt / 2 * k2)
        k4 = rhs(t + dt, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    T1 = mechanism.kinetic_energy(y[:2], y[2:4])
    work, gross = y[4], y[5]
    assert abs(T1 - T0) > 1e-3 * gross  # the balance is not trivially 0 = 0
    assert abs(work - (T1 - T0)) < 1e-8 * max(gross, T0)
