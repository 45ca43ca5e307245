"""Kinematics of the closed mechanism: the active-joint Jacobian ``S``, ``S' dqe``,
forward kinematics from all encoders, and conditioning (pure kernels).

``S`` (n, 2) maps task velocities to active-joint rates, ``dqa = S dqe``. Cutting the
mechanism at O gives open chains with ``dO = J_i dtheta_i``, ``theta_i = (qa_i, phi_i)``,

    J_i = [[-l1 sin qa_i, -l2 sin phi_i],
           [ l1 cos qa_i,  l2 cos phi_i]],    det J_i = l1 l2 sin(phi_i - qa_i),

and ``G_i = J_i^{-1}`` gives ``dtheta_i = G_i dqe``; row ``i`` of ``S`` is the first row
of ``G_i``: ``S_i = [cos phi_i, sin phi_i] / (l1 sin(phi_i - qa_i))``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..model.layout import L1, L2
from .chain import SINGULAR_SIN, elbow_points, inverse_kinematics, wrap_angle


@kernel
def chain_inverse_jacobian(P, i, qa_i, phi_i):
    """``G_i = J_i^{-1}`` (2, 2) of open chain ``i`` in absolute angles, and ``sin(phi - qa)``."""
    l1 = P[i, L1]
    l2 = P[i, L2]
    s = math.sin(phi_i - qa_i)
    det = l1 * l2 * s
    G = np.empty((2, 2))
    G[0, 0] = l2 * math.cos(phi_i) / det
    G[0, 1] = l2 * math.sin(phi_i) / det
    G[1, 0] = -l1 * math.cos(qa_i) / det
    G[1, 1] = -l1 * math.sin(qa_i) / det
    return G, s


@kernel
def jacobian_from_angles(P, qa, phi):
    """``S`` (n, 2) from the active and passive angles; ``worst`` = index of a chain with
    ``|sin(phi - qa)| < SINGULAR_SIN`` (-1 when none)."""
    n = P.shape[0]
    S = np.empty((n, 2))
    worst = -1
    for i in range(n):
        s = math.sin(phi[i] - qa[i])
        if abs(s) < SINGULAR_SIN:
            worst = i
            s = SINGULAR_SIN if s >= 0.0 else -SINGULAR_SIN
        k = 1.0 / (P[i, L1] * s)
        S[i, 0] = math.cos(phi[i]) * k
        S[i, 1] = math.sin(phi[i]) * k
    return S, worst


@kernel
def joint_rates(P, qa, phi, dqe):
    """Active and passive angular rates ``dqa, dphi`` (n,) [rad/s] for the task velocity
    ``dqe`` (2,) [m/s]: ``dtheta_i = G_i dqe``."""
    n = P.shape[0]
    dqa = np.empty(n)
    dphi = np.empty(n)
    for i in range(n):
        G, _ = chain_inverse_jacobian(P, i, qa[i], phi[i])
        dqa[i] = G[0, 0] * dqe[0] + G[0, 1] * dqe[1]
        dphi[i] = G[1, 0] * dqe[0] + G[1, 1] * dqe[1]
    return dqa, dphi


@kernel
def jacobian_rate_from_angles(P, qa, phi, dqe):
    """``S' dqe`` (n,) [rad/s^2]: the part of ``ddqa = S ddqe + S' dqe`` due to the motion.

    From ``G' = -G J' G`` with ``J' dtheta = -(l1 qa'^2 u(qa) + l2 phi'^2 u(phi))``:
    ``(S' dqe)_i = [G_i (l1 qa_i'^2 u(qa_i) + l2 phi_i'^2 u(phi_i))]_0``.
    """
    n = P.shape[0]
    out = np.empty(n)
    for i in range(n):
        G, _ = chain_inverse_jacobian(P, i, qa[i], phi[i])
        dqa = G[0, 0] * dqe[0] + G[0, 1] * dqe[1]
        dph = G[1, 0] * dqe[0] + G[1, 1] * dqe[1]
        l1 = P[i, L1]
        l2 = P[i, L2]
        vx = l1 * dqa * dqa * math.cos(qa[i]) + l2 * dph * dph * math.cos(phi[i])
        vy = l1 * dqa * dqa * math.sin(qa[i]) + l2 * dph * dph * math.sin(phi[i])
        out[i] = G[0, 0] * vx + G[0, 1] * vy
    return out


@kernel
def solve_normal_2(S, r):
    """Least-squares ``x`` (2,) minimising ``|S x - r|`` for ``S`` (n, 2), by the 2x2 normal
    equations (``S`` is well conditioned wherever this is used)."""
    a = 0.0
    b = 0.0
    c = 0.0
    g0 = 0.0
    g1 = 0.0
    for i in range(S.shape[0]):
        a += S[i, 0] * S[i, 0]
        b += S[i, 0] * S[i, 1]
        c += S[i, 1] * S[i, 1]
        g0 += S[i, 0] * r[i]
        g1 += S[i, 1] * r[i]
    det = a * c - b * b
    x = np.empty(2)
    x[0] = (c * g0 - b * g1) / det
    x[1] = (a * g1 - b * g0) / det
    return x


@kernel
def _circle_candidates(B, P, i, j):
    """The two intersections (2, 2) of the circles of radius l2 about elbows B_i, B_j
    (the discriminant is clipped at 0 when they do not meet)."""
    r0 = P[i, L2]
    r1 = P[j, L2]
    ex = B[j, 0] - B[i, 0]
    ey = B[j, 1] - B[i, 1]
    d = math.sqrt(ex * ex + ey * ey)
    out = np.empty((2, 2))
    if d == 0.0:
        out[:, :] = np.nan
        return out
    a = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d)
    h = math.sqrt(max(r0 * r0 - a * a, 0.0))
    mx = B[i, 0] + a * ex / d
    my = B[i, 1] + a * ey / d
    out[0, 0] = mx - h * ey / d
    out[0, 1] = my + h * ex / d
    out[1, 0] = mx + h * ey / d
    out[1, 1] = my - h * ex / d
    return out


@kernel
def joint_residual(P, qa, qe):
    """``qa - IK(qe)`` (n,) wrapped to (-pi, pi] [rad], the passive angles and the IK status."""
    qa_hat, phi, bad = inverse_kinematics(P, qe)
    n = P.shape[0]
    r = np.empty(n)
    for i in range(n):
        r[i] = wrap_angle(qa[i] - qa_hat[i])
    return r, qa_hat, phi, bad


@kernel
def forward_kinematics(P, qa, guess, use_guess, tol, max_iter):
    """End-effector position from all ``n`` active angles, least squares in joint space.

    Minimises ``sum_i (qa_i - IK_i(qe))^2`` by Gauss-Newton (``dqe = S^+ r``), started
    from ``guess`` (2,) when ``use_guess`` else from the intersection of the circles of
    chains 0 and 1 consistent with the working modes. For ``n = 2`` the solution is
    exact; for ``n > 2`` the final residual is the inconsistency between encoders.

    The step test is relative: ``|dqe|_1 < tol (1 + |qe|_1)``.
    Returns ``(qe (2,), residual (n,) [rad], iterations, status)``; ``status`` is 0 on
    convergence, 1 if an iterate left some chain's reach, 2 if not converged.
    """
    n = P.shape[0]
    qe = np.empty(2)
    if use_guess:
        qe[0] = guess[0]
        qe[1] = guess[1]
    else:
        B = elbow_points(P, qa)
        cand = _circle_candidates(B, P, 0, 1)
        best = np.inf
        qe[:] = cand[0]
        for k in range(2):
            r, _, _, bad = joint_residual(P, qa, cand[k])
            if bad < 0:
                cost = 0.0
                for i in range(n):
                    cost += r[i] * r[i]
                if cost < best:
                    best = cost
                    qe[:] = cand[k]
    status = 2
    it = 0
    r = np.zeros(n)
    while it < max_iter:
        it += 1
        r, qa_hat, phi, bad = joint_residual(P, qa, qe)
        if bad >= 0:
            status = 1
            break
        S, _ = jacobian_from_angles(P, qa_hat, phi)
        dx = solve_normal_2(S, r)
        qe[0] += dx[0]
        qe[1] += dx[1]
        if abs(dx[0]) + abs(dx[1]) < tol * (1.0 + abs(qe[0]) + abs(qe[1])):
            r, _, _, bad = joint_residual(P, qa, qe)
            status = 0 if bad < 0 else 1
            break
    return qe, r, it, status


@kernel
def singular_values(S):
    """Singular values (largest first) of an (n, 2) matrix, in closed form from ``S^T S``."""
    a = 0.0
    b = 0.0
    c = 0.0
    for i in range(S.shape[0]):
        a += S[i, 0] * S[i, 0]
        b += S[i, 0] * S[i, 1]
        c += S[i, 1] * S[i, 1]
    m = 0.5 * (a + c)
    q = math.sqrt(max(0.25 * (a - c) * (a - c) + b * b, 0.0))
    out = np.empty(2)
    out[0] = math.sqrt(max(m + q, 0.0))
    out[1] = math.sqrt(max(m - q, 0.0))
    return out
