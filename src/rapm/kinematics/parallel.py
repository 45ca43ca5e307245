"""Kinematics of the closed mechanism: the active-joint Jacobian ``S``, ``S' dqe``,
forward kinematics from all encoders, and conditioning (pure kernels).

``S`` (n, 2) maps task velocities to active-joint rates, ``dqa = S dqe``. Cutting the
mechanism at O gives open chains with ``dO = J_i dtheta_i``, ``theta_i = (qa_i, phi_i)``,

    J_i = [[-l1 sin qa_i, -l2 sin phi_i],
           [ l1 cos qa_i,  l2 cos phi_i]],    det J_i = l1 l2 sin(phi_i - qa_i),

and ``G_i = J_i^{-1}`` gives ``dtheta_i = G_i dqe``; row ``i`` of ``S`` is the first row
of ``G_i``: ``S_i = [cos phi_i, sin phi_i] / (l1 sin(phi_i - qa_i))``.

Here ``qa_i`` is the link angle; the kernels take encoder readings and subtract the
constant offset (:func:`rapm.kinematics.chain.link_angle`), which changes no rate:
``S`` and ``S' dqe`` are the same for any offset.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel, llvm_inline_kernel
from ..model.layout import L1, L2
from .chain import (
    SINGULAR_SIN,
    chain_directions,
    elbow_points,
    encoder_reading,
    inverse_kinematics,
    link_angle,
    transmission,
    wrap_angle,
)


@kernel
def chain_inverse_jacobian(P, i, qa_i, phi_i):
    """``G_i = J_i^{-1}`` (2, 2) of open chain ``i`` at the encoder reading ``qa_i`` and
    the passive angle ``phi_i``, and ``sin(phi - theta)``."""
    l1 = P[i, L1]
    l2 = P[i, L2]
    qa_i = link_angle(P, i, qa_i)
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
    """``S`` (n, 2) from the encoder readings and the passive angles; ``worst`` = index of
    a chain with ``|sin(phi - theta)| < SINGULAR_SIN`` (-1 when none)."""
    n = P.shape[0]
    S = np.empty((n, 2))
    worst = -1
    for i in range(n):
        s = math.sin(phi[i] - link_angle(P, i, qa[i]))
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
        th = link_angle(P, i, qa[i])
        vx = l1 * dqa * dqa * math.cos(th) + l2 * dph * dph * math.cos(phi[i])
        vy = l1 * dqa * dqa * math.sin(th) + l2 * dph * dph * math.sin(phi[i])
        out[i] = G[0, 0] * vx + G[0, 1] * vy
    return out


@inline_kernel
def solve_normal_2_terms(S, r):
    """:func:`solve_normal_2` as two scalars ``(x0, x1)`` (no array)."""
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
    return (c * g0 - b * g1) / det, (a * g1 - b * g0) / det


@kernel
def solve_normal_2(S, r):
    """Least-squares ``x`` (2,) minimising ``|S x - r|`` for ``S`` (n, 2), by the 2x2 normal
    equations (``S`` is well conditioned wherever this is used)."""
    x = np.empty(2)
    x[0], x[1] = solve_normal_2_terms(S, r)
    return x


@inline_kernel
def _jacobian_row(P, i, cp, sp, sd, S):
    """Row ``i`` of ``S`` from chain ``i``'s direction cosines, into ``S`` (as
    :func:`jacobian_from_angles`); True when ``|sin(phi - qa)| < SINGULAR_SIN``."""
    s = sd
    worst = abs(s) < SINGULAR_SIN
    if worst:
        s = SINGULAR_SIN if s >= 0.0 else -SINGULAR_SIN
    k = 1.0 / (P[i, L1] * s)
    S[i, 0] = cp * k
    S[i, 1] = sp * k
    return worst


@llvm_inline_kernel
def jacobian_into(P, x, y, S):
    """:func:`jacobian` at ``(x, y)`` written into ``S`` (n, 2) (rows from ``bad`` on
    NaN); returns ``(bad, worst)``. Allocates nothing."""
    n = P.shape[0]
    worst = -1
    for i in range(n):
        ok, _, _, cp, sp, sd, _ = chain_directions(P, i, x, y)
        if not ok:
            for j in range(i, n):
                S[j, 0] = np.nan
                S[j, 1] = np.nan
            return i, worst
        if _jacobian_row(P, i, cp, sp, sd, S):
            worst = i
    return -1, worst


@kernel
def jacobian(P, qe):
    """``S`` (n, 2) at the task point ``qe`` without angles (:func:`chain_directions`).

    Returns ``(S, bad, worst)``: ``bad`` the first chain that cannot reach ``qe`` (then
    ``S`` is NaN from that row on), ``worst`` as :func:`jacobian_from_angles`."""
    S = np.empty((P.shape[0], 2))
    bad, worst = jacobian_into(P, qe[0], qe[1], S)
    return S, bad, worst


@inline_kernel
def _residual_jacobian(P, cq, sq, x, y, r, S):
    """Into ``r`` (n,): ``wrap(qa - IK(x, y))`` from ``cq, sq = cos, sin(qa)``; into ``S``
    (n, 2): the Jacobian at ``(x, y)``. No angle is formed: ``sin(qa - qa_hat)`` and
    ``cos(qa - qa_hat)`` by the product formulas, one ``atan2`` per chain. Returns the
    first chain that cannot reach ``(x, y)`` (then ``r`` is NaN from it on), or -1."""
    n = P.shape[0]
    for i in range(n):
        ok, ca, sa, cp, sp, sd, _ = chain_directions(P, i, x, y)
        if not ok:
            for j in range(i, n):
                r[j] = np.nan
            return i
        r[i] = math.atan2(sq[i] * ca - cq[i] * sa, cq[i] * ca + sq[i] * sa)
        _jacobian_row(P, i, cp, sp, sd, S)
    return -1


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
def assembly_side(P, qe):
    """Which side of the line from elbow 1 to elbow 2 the point ``qe`` (2,) [m] lies on,
    its elbows those of ``IK(qe)``: +1 left, -1 right (0 on the line), NaN where some
    chain cannot reach ``qe``. With two chains (a five-bar) this is the assembly mode:
    the machine keeps it unless it crosses the singularity where the passive links
    align (the sign's zero)."""
    qa, _, bad = inverse_kinematics(P, qe)
    if bad >= 0:
        return np.nan
    B = elbow_points(P, qa)
    c = (B[1, 0] - B[0, 0]) * (qe[1] - B[0, 1]) - (B[1, 1] - B[0, 1]) * (qe[0] - B[0, 0])
    return 1.0 if c > 0.0 else (-1.0 if c < 0.0 else 0.0)


@kernel
def assembly_mode_index(P, ref, default):
    """The index into :func:`_circle_candidates`' pair (0: left of elbow 1 -> elbow 2, 1:
    right) of the assembly mode of the reference point ``ref`` (2,); ``default`` when
    ``ref`` does not assemble or lies on the singular line."""
    side = assembly_side(P, ref)
    if side > 0.0:
        return 0
    if side < 0.0:
        return 1
    return default


@kernel
def joint_residual(P, qa, qe):
    """``qa - IK(qe)`` (n,) wrapped to (-pi, pi] [rad], the passive angles and the IK status."""
    qa_hat, phi, bad = inverse_kinematics(P, qe)
    n = P.shape[0]
    r = np.empty(n)
    for i in range(n):
        r[i] = wrap_angle(qa[i] - qa_hat[i])
    return r, qa_hat, phi, bad


#: Squared joint residuals [rad^2] closer than this count as equal when the cold start
#: of :func:`forward_kinematics` picks between the two circle intersections (rounding
#: puts an exact solution's at ~1e-30; a wrong branch of a redundant machine is far above).
FK_TIE = 1e-20


@kernel
def forward_kinematics(P, qa, guess, use_guess, tol, max_iter):
    """End-effector position from all ``n`` active angles, least squares in joint space.

    Minimises ``sum_i (qa_i - IK_i(qe))^2`` by Gauss-Newton (``dqe = S^+ r``), started
    from ``guess`` (2,) when ``use_guess`` else from the intersection of the circles of
    chains 0 and 1 consistent with the working modes; when both are (their squared
    residuals within :data:`FK_TIE`: with ``n = 2`` the two assembly modes of a five-bar
    both reproduce the encoders exactly) the one in the assembly mode of ``guess``
    (:func:`assembly_side`), so a caller without a previous estimate passes a point of
    the machine's branch (``Mechanism.home``). For
    ``n = 2`` the solution is exact; for ``n > 2`` the final residual is the
    inconsistency between encoders.

    The step test is relative: ``|dqe|_1 < tol (1 + |qe|_1)``. The iterations form
    no angle (:func:`_residual_jacobian`: one ``atan2`` per chain and iteration) and
    allocate nothing (:func:`gauss_newton_into`: the loop's observer calls it on its
    own buffers).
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
        cost = np.full(2, np.inf)
        for k in range(2):
            r, _, _, bad = joint_residual(P, qa, cand[k])
            if bad < 0:
                c = 0.0
                for i in range(n):
                    c += r[i] * r[i]
                cost[k] = c
        k = 0 if cost[0] <= cost[1] else 1
        if abs(cost[0] - cost[1]) <= FK_TIE:
            # both intersections explain the encoders (n = 2: the two assembly modes):
            # the one on the reference's side of the elbows' line
            k = assembly_mode_index(P, guess, k)
        qe[0] = cand[k, 0]  # not qe[:] = cand[k]: see simulation.loop.copy_row
        qe[1] = cand[k, 1]
    r = np.empty(n)
    S = np.empty((n, 2))
    cq = np.empty(n)
    sq = np.empty(n)
    x, y, it, status = gauss_newton_into(P, qa, qe[0], qe[1], tol, max_iter, r, S, cq, sq)
    qe[0] = x
    qe[1] = y
    return qe, r, it, status


@kernel
def gauss_newton_into(P, qa, x, y, tol, max_iter, r, S, cq, sq):
    """The iterations of :func:`forward_kinematics` from ``(x, y)`` on the caller's
    buffers: the residual into ``r`` (n,), the Jacobian of the last residual's point
    into ``S`` (n, 2), ``cq, sq`` (n,) scratch. Allocates nothing. Returns ``(x, y,
    iterations, status)``; with status 0 ``S`` is the Jacobian at the returned point
    (bit for bit :func:`jacobian`'s)."""
    n = P.shape[0]
    status = 2
    it = 0
    for i in range(n):
        r[i] = 0.0
        th = link_angle(P, i, qa[i])
        cq[i] = math.cos(th)
        sq[i] = math.sin(th)
    final = False  # the step test passed: one more residual at the final point
    while True:
        if not final:
            if it >= max_iter:
                break
            it += 1
        bad = _residual_jacobian(P, cq, sq, x, y, r, S)
        if final:
            status = 0 if bad < 0 else 1
            break
        if bad >= 0:
            status = 1
            break
        dx0, dx1 = solve_normal_2_terms(S, r)
        x += dx0
        y += dx1
        final = abs(dx0) + abs(dx1) < tol * (1.0 + abs(x) + abs(y))
    return x, y, it, status


@llvm_inline_kernel
def gram_2(S):
    """``S^T S`` of an (n, 2) matrix as its three distinct entries ``(a, b, c)``:
    ``[[a, b], [b, c]]``."""
    a = 0.0
    b = 0.0
    c = 0.0
    for i in range(S.shape[0]):
        a += S[i, 0] * S[i, 0]
        b += S[i, 0] * S[i, 1]
        c += S[i, 1] * S[i, 1]
    return a, b, c


@kernel
def singular_values(S):
    """Singular values (largest first) of an (n, 2) matrix, in closed form from ``S^T S``."""
    a, b, c = gram_2(S)
    m = 0.5 * (a + c)
    q = math.sqrt(max(0.25 * (a - c) * (a - c) + b * b, 0.0))
    out = np.empty(2)
    out[0] = math.sqrt(max(m + q, 0.0))
    out[1] = math.sqrt(max(m - q, 0.0))
    return out


@kernel
def check_path(P, qe, min_transmission, max_condition):
    """The checks of :func:`rapm.trajectories.check_trajectory` over the samples ``qe``
    (N, 2), in one compiled loop; stops at the first failing sample.

    Returns ``(k, kind, chain, a, b)``: ``k = -1`` when every sample passes; else the
    sample, ``kind`` 0 outside the reach of ``chain``, 1 too close to the singularity of
    ``chain`` (``a`` = its ``|sin(phi - qa)|``), 2 too close to a parallel singularity
    (``a, b`` = the singular values of ``S``).
    """
    for k in range(qe.shape[0]):
        qa, phi, bad = inverse_kinematics(P, qe[k])
        if bad >= 0:
            return k, 0, bad, 0.0, 0.0
        tr = transmission(P, qa, phi)
        i = 0
        for j in range(1, tr.shape[0]):
            if tr[j] < tr[i]:
                i = j
        if tr[i] < min_transmission:
            return k, 1, i, tr[i], 0.0
        S, _ = jacobian_from_angles(P, qa, phi)
        sv = singular_values(S)
        if sv[1] <= 0 or sv[0] / sv[1] > max_condition:
            return k, 2, -1, sv[0], sv[1]
    return -1, -1, -1, 0.0, 0.0


@kernel
def joint_reference(P, qe, dqe):
    """Nominal joint references on a grid: ``qa_d = IK(qe_d)`` and ``dqa_d = S(qe_d)
    dqe_d``, each (N, n), for ``qe, dqe`` (N, 2); and the first row whose point some
    chain cannot reach (-1 if none; the rows from there on are NaN).

    Row by row the numbers of :func:`~rapm.kinematics.chain.inverse_kinematics` and
    :func:`jacobian_from_angles`, without their arrays (no allocation per sample)."""
    N = qe.shape[0]
    n = P.shape[0]
    qa_d = np.full((N, n), np.nan)
    dqa_d = np.full((N, n), np.nan)
    for k in range(N):
        for i in range(n):
            ok, ca, sa, cp, sp, _, _ = chain_directions(P, i, qe[k, 0], qe[k, 1])
            if not ok:
                for j in range(n):
                    qa_d[k, j] = np.nan
                    dqa_d[k, j] = np.nan
                return qa_d, dqa_d, k
            qa = encoder_reading(P, i, math.atan2(sa, ca))
            phi = math.atan2(sp, cp)
            s = math.sin(phi - link_angle(P, i, qa))
            if abs(s) < SINGULAR_SIN:
                s = SINGULAR_SIN if s >= 0.0 else -SINGULAR_SIN
            g = 1.0 / (P[i, L1] * s)
            qa_d[k, i] = qa
            dqa_d[k, i] = (math.cos(phi) * g) * dqe[k, 0] + (math.sin(phi) * g) * dqe[k, 1]
    return qa_d, dqa_d, -1
