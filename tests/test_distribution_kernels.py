"""The constrained torque distributions (issue 23) against scipy.optimize and brute
force, at seeded random ``S`` (n, m) and task forces ``F``, for several n and m.

Truth: ``linprog`` decides whether a distribution within the limits (or keeping every
flank) exists, and gives the least infinity norm and the largest feasible fraction of
``F``; ``minimize`` (SLSQP) the least 2-norm within the constraints; a dense scan of
the null coordinate (n - m = 1) checks feasibility by brute force.
"""

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from rapm import _jit
from rapm.dynamics import distribution as D

SHAPES = [(3, 2), (4, 2), (6, 2), (5, 3), (2, 2), (7, 3)]


def _problems(n, m, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        S = rng.normal(size=(n, m))
        F = rng.normal(size=m) * 5.0
        L = rng.uniform(1.0, 6.0, size=n)
        yield rng, S, F, L


def _least_norm(S, F, x0, bounds):
    q = minimize(
        lambda x: x @ x,
        x0,
        jac=lambda x: 2 * x,
        constraints=[{"type": "eq", "fun": lambda x: S.T @ x - F, "jac": lambda x: S.T}],
        bounds=bounds,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    return q.fun


@pytest.mark.parametrize(("n", "m"), SHAPES)
def test_limits_against_scipy(n, m):
    feasible_seen = infeasible_seen = 0
    for _, S, F, L in _problems(n, m, 40, 100 + 10 * n + m):
        tau, ok = D.distribute_limits(S, F, L)
        lp = linprog(
            np.zeros(n), A_eq=S.T, b_eq=F, bounds=list(zip(-L, L, strict=True)), method="highs"
        )
        assert ok == (lp.status == 0)
        assert np.all(np.abs(tau) <= L * (1 + 1e-9))  # never beyond a limit
        if ok:
            feasible_seen += 1
            np.testing.assert_allclose(S.T @ tau, F, atol=1e-10)
            best = _least_norm(S, F, lp.x, list(zip(-L, L, strict=True)))
            assert tau @ tau <= best * (1 + 1e-6) + 1e-9
        else:
            infeasible_seen += 1
            # the largest fraction s of F within the limits (its direction kept)
            c = np.zeros(n + 1)
            c[-1] = -1.0
            lp2 = linprog(
                c,
                A_eq=np.hstack([S.T, -F[:, None]]),
                b_eq=np.zeros(m),
                bounds=[*zip(-L, L, strict=True), (0.0, 1.0)],
                method="highs",
            )
            s = (S.T @ tau) @ F / (F @ F)
            np.testing.assert_allclose(S.T @ tau, s * F, atol=1e-9)
            assert abs(s - lp2.x[-1]) < 1e-8
    assert feasible_seen and infeasible_seen  # both branches exercised


@pytest.mark.parametrize(("n", "m"), SHAPES)
def test_minimax_against_linprog(n, m):
    for _, S, F, _ in _problems(n, m, 40, 200 + 10 * n + m):
        tau = D.distribute_minimax(S, F)
        np.testing.assert_allclose(S.T @ tau, F, atol=1e-10)
        c = np.zeros(n + 1)
        c[-1] = 1.0
        eye, one = np.eye(n), np.ones((n, 1))
        lp = linprog(
            c,
            A_ub=np.vstack([np.hstack([eye, -one]), np.hstack([-eye, -one])]),
            b_ub=np.zeros(2 * n),
            A_eq=np.hstack([S.T, np.zeros((m, 1))]),
            b_eq=F,
            bounds=[(None, None)] * (n + 1),
            method="highs",
        )
        assert abs(np.max(np.abs(tau)) - lp.fun) <= 1e-9 * (1 + lp.fun)


@pytest.mark.parametrize(("n", "m"), SHAPES)
def test_flank_against_scipy(n, m):
    kept = lost = 0
    for rng, S, F, L in _problems(n, m, 40, 300 + 10 * n + m):
        signs = np.where(rng.normal(size=n) > 0, 1.0, -1.0)
        margin = 0.2
        tau, st = D.distribute_flank(S, F, signs, margin, L)
        bounds = [(margin, li) if s > 0 else (-li, -margin) for s, li in zip(signs, L, strict=True)]
        lp = linprog(np.zeros(n), A_eq=S.T, b_eq=F, bounds=bounds, method="highs")
        assert (st == D.FEASIBLE) == (lp.status == 0)
        if st == D.FEASIBLE:
            kept += 1
            np.testing.assert_allclose(S.T @ tau, F, atol=1e-10)
            assert np.all(signs * tau >= margin - 1e-9)
            assert np.all(np.abs(tau) <= L * (1 + 1e-9))
            assert tau @ tau <= _least_norm(S, F, lp.x, bounds) * (1 + 1e-6) + 1e-9
        else:
            lost += 1
            ref, ok = D.distribute_limits(S, F, L)  # the fallback: the limits distribution
            np.testing.assert_allclose(tau, ref, atol=1e-12)
            assert st == (D.FLANK_LOST if ok else D.INFEASIBLE)
    assert kept and lost


def test_limits_brute_force_one_null_direction():
    """n - m = 1: scanning the null coordinate finds a distribution within the limits
    exactly when the kernel says one exists (cases within 1e-6 of the boundary skipped),
    and the kernel's is the scan's smallest."""
    rng = np.random.default_rng(7)
    zs = np.linspace(-40.0, 40.0, 400001)
    checked = 0
    for _ in range(200):
        S = rng.normal(size=(3, 2))
        F = rng.normal(size=2) * 4.0
        L = rng.uniform(1.0, 5.0, size=3)
        tau, ok = D.distribute_limits(S, F, L)
        v = D.null_basis(S)[:, 0]
        t0 = S @ np.linalg.solve(S.T @ S, F)
        worst = np.max(np.abs(t0[None, :] + zs[:, None] * v[None, :]) / L, axis=1)
        if abs(worst.min() - 1.0) < 1e-6:
            continue
        checked += 1
        assert ok == bool(worst.min() < 1.0)
        if ok:
            inside = worst <= 1.0
            assert tau @ tau <= np.min(np.sum((t0 + zs[inside, None] * v) ** 2, axis=1)) + 1e-6
    assert checked > 150


def test_preload_is_the_target_and_moves_nothing():
    """With a preload ``p`` the min-norm-with-limits solution is the one nearest
    ``tau0 + Z p`` within the limits; where that is inside the limits it is exact."""
    rng = np.random.default_rng(11)
    for n, m in [(3, 2), (4, 2), (6, 3)]:
        S = rng.normal(size=(n, m))
        F = rng.normal(size=m)
        Z = D.null_basis(S)
        np.testing.assert_allclose(S.T @ Z, 0.0, atol=1e-12)
        np.testing.assert_allclose(Z.T @ Z, np.eye(n - m), atol=1e-12)
        p = rng.normal(size=n - m)
        tau, ok = D.distribute_limits(S, F, 1e3, preload=p)
        t0 = S @ np.linalg.solve(S.T @ S, F)
        assert ok
        np.testing.assert_allclose(tau, t0 + Z @ p, atol=1e-10)
        np.testing.assert_allclose(S.T @ tau, F, atol=1e-10)


def test_null_basis_sign_convention(shang):
    """The paper's machine: the unit null vector of S^T has a positive first entry, and
    all three entries are positive along the circle (a positive preload loads every
    motor the same way)."""
    from rapm.trajectories import paper_circle

    tr = paper_circle()
    for t in np.linspace(0.0, tr.duration, 9):
        v = D.null_basis(shang.jacobian(np.asarray(tr.evaluate(t)[0])))[:, 0]
        assert v[0] > 0 and np.all(v > 0)


@pytest.mark.skipif(not _jit.JIT_ENABLED, reason="numba JIT disabled: nothing to compare")
def test_compiled_equals_interpreted():
    rng = np.random.default_rng(5)
    for n, m in [(3, 2), (4, 2), (6, 3)]:
        for _ in range(10):
            S = rng.normal(size=(n, m))
            F = rng.normal(size=m) * 5
            L = rng.uniform(1, 6, size=n)
            p = rng.normal(size=n - m)
            sg = np.where(rng.normal(size=n) > 0, 1.0, -1.0)
            for fn, args in (
                (D.limits_into, (S, F, L, p)),
                (D.minimax_into, (S, F, p)),
                (D.flank_into, (S, F, sg, np.full(n, 0.2), L, p)),
            ):
                a, b = np.empty(n), np.empty(n)
                st_a = fn(*args, D.distribution_work(n, m), a)
                st_b = fn.py_func(*args, D.distribution_work(n, m), b)
                assert st_a == st_b
                np.testing.assert_array_equal(a, b)
