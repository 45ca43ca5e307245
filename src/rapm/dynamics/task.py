"""Task-space dynamics of the closed mechanism by projection of the cut open chains.

Cut at O, chain ``i`` is an open 2R arm with coordinates ``theta_i`` and dynamics
``M_i theta_i'' + C_i theta_i' = [tau_ai - f_ai, 0]`` (:mod:`.open_chain`). The closure
``O = tip_i(theta_i)`` for every ``i`` gives ``theta_i' = G_i qe'``, ``G_i = J_i^{-1}``,
and ``theta_i'' = G_i qe'' + G_i' qe'`` with ``G_i' = -G_i J_i' G_i``. By virtual
work (d'Alembert) with the end-effector mass ``me`` at O:

    Me(qe) qe'' + Ce(qe, qe') qe' + S^T f_a = S^T tau_a                         (eq. 1)
    Me = sum_i G_i^T M_i G_i + me I,   Ce = sum_i G_i^T (M_i G_i' + C_i G_i),

since ``G_i^T [1, 0]^T`` is the transpose of row ``i`` of ``S``. Because every ``C_i``
comes from the Christoffel symbols of ``M_i``, ``Me' - 2 Ce`` is skew-symmetric. The
same projection is written for absolute (default) and relative passive angles; the
two must agree, which the tests check.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel, llvm_inline_kernel
from ..kinematics.chain import (
    SINGULAR_SIN,
    chain_directions,
    chain_directions_k,
    encoder_reading,
    inverse_kinematics,
    link_angle,
)
from ..model.derived import (
    KDFS,
    KFC,
    KFV,
    KH,
    KIVS,
    KJ1,
    KJ2,
    KL1,
    KL2,
    chain_constants,
    chain_inertia_constants,
)
from ..model.layout import L1, L2
from .friction import friction_core
from .open_chain import open_chain_core, open_chain_relative


@kernel
def _mm(A, B):
    out = np.empty((2, 2))
    out[0, 0] = A[0, 0] * B[0, 0] + A[0, 1] * B[1, 0]
    out[0, 1] = A[0, 0] * B[0, 1] + A[0, 1] * B[1, 1]
    out[1, 0] = A[1, 0] * B[0, 0] + A[1, 1] * B[1, 0]
    out[1, 1] = A[1, 0] * B[0, 1] + A[1, 1] * B[1, 1]
    return out


@kernel
def _mtm(A, B):
    """``A^T B`` for 2x2 arrays."""
    out = np.empty((2, 2))
    out[0, 0] = A[0, 0] * B[0, 0] + A[1, 0] * B[1, 0]
    out[0, 1] = A[0, 0] * B[0, 1] + A[1, 0] * B[1, 1]
    out[1, 0] = A[0, 1] * B[0, 0] + A[1, 1] * B[1, 0]
    out[1, 1] = A[0, 1] * B[0, 1] + A[1, 1] * B[1, 1]
    return out


@kernel
def _inv(J):
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    G = np.empty((2, 2))
    G[0, 0] = J[1, 1] / det
    G[0, 1] = -J[0, 1] / det
    G[1, 0] = -J[1, 0] / det
    G[1, 1] = J[0, 0] / det
    return G


@inline_kernel
def _projection_terms(
    m00, m01, m10, m11, c00, c01, c10, c11, g00, g01, g10, g11, j00, j01, j10, j11
):
    """The increments ``(G^T M G, G^T (M Gd + C G))`` (row-major, 4 + 4 scalars) with
    ``Gd = -G Jd G``, on the entries of the 2x2 ``M, C, G, Jd`` as scalars (no
    temporary arrays: this runs 4 x per RK4 step and chain); every product and sum is
    the one of :func:`_mm` / :func:`_mtm`, in the same order."""
    # T = G Jd
    t00 = g00 * j00 + g01 * j10
    t01 = g00 * j01 + g01 * j11
    t10 = g10 * j00 + g11 * j10
    t11 = g10 * j01 + g11 * j11
    # Gd = -(T G)
    d00 = -(t00 * g00 + t01 * g10)
    d01 = -(t00 * g01 + t01 * g11)
    d10 = -(t10 * g00 + t11 * g10)
    d11 = -(t10 * g01 + t11 * g11)
    # A = M G
    a00 = m00 * g00 + m01 * g10
    a01 = m00 * g01 + m01 * g11
    a10 = m10 * g00 + m11 * g10
    a11 = m10 * g01 + m11 * g11
    # B = M Gd + C G
    b00 = (m00 * d00 + m01 * d10) + (c00 * g00 + c01 * g10)
    b01 = (m00 * d01 + m01 * d11) + (c00 * g01 + c01 * g11)
    b10 = (m10 * d00 + m11 * d10) + (c10 * g00 + c11 * g10)
    b11 = (m10 * d01 + m11 * d11) + (c10 * g01 + c11 * g11)
    return (
        g00 * a00 + g10 * a10,
        g00 * a01 + g10 * a11,
        g01 * a00 + g11 * a10,
        g01 * a01 + g11 * a11,
        g00 * b00 + g10 * b10,
        g00 * b01 + g10 * b11,
        g01 * b00 + g11 * b10,
        g01 * b01 + g11 * b11,
    )


@kernel
def _accumulate_terms(
    Me, Ce, m00, m01, m10, m11, c00, c01, c10, c11, g00, g01, g10, g11, j00, j01, j10, j11
):
    """``Me += G^T M G``, ``Ce += G^T (M Gd + C G)`` with ``Gd = -G Jd G`` (scalars in,
    see :func:`_projection_terms`)."""
    e00, e01, e10, e11, f00, f01, f10, f11 = _projection_terms(
        m00, m01, m10, m11, c00, c01, c10, c11, g00, g01, g10, g11, j00, j01, j10, j11
    )
    Me[0, 0] += e00
    Me[0, 1] += e01
    Me[1, 0] += e10
    Me[1, 1] += e11
    Ce[0, 0] += f00
    Ce[0, 1] += f01
    Ce[1, 0] += f10
    Ce[1, 1] += f11


@kernel
def _accumulate(Me, Ce, M, C, G, Jd):
    """``Me += G^T M G``, ``Ce += G^T (M Gd + C G)`` with ``Gd = -G Jd G``."""
    _accumulate_terms(
        Me,
        Ce,
        M[0, 0],
        M[0, 1],
        M[1, 0],
        M[1, 1],
        C[0, 0],
        C[0, 1],
        C[1, 0],
        C[1, 1],
        G[0, 0],
        G[0, 1],
        G[1, 0],
        G[1, 1],
        Jd[0, 0],
        Jd[0, 1],
        Jd[1, 0],
        Jd[1, 1],
    )


@inline_kernel
def chain_task_terms(P, i, ca, sa, cp, sp, sd, cd, v0, v1):
    """Chain ``i``'s share of the task model at the task velocity ``(v0, v1)``, from its
    direction cosines (:func:`rapm.kinematics.chain.chain_directions`): no angles, no
    arrays.

    Returns ``(S_i0, S_i1, dqa_i, (S' dqe)_i, Me increments (4), Ce increments (4))``
    (row-major): ``S_i`` = first row of ``G_i = J_i^{-1}``, ``dqa_i = S_i dqe``.
    """
    J1, J2, h = chain_inertia_constants(P, i)
    return chain_task_core(P[i, L1], P[i, L2], J1, J2, h, ca, sa, cp, sp, sd, cd, v0, v1)


@llvm_inline_kernel
def chain_task_core(l1, l2, J1, J2, h, ca, sa, cp, sp, sd, cd, v0, v1):
    """The body of :func:`chain_task_terms` on scalars (``J1, J2, h`` of
    :func:`~rapm.model.derived.chain_inertia_constants`)."""
    # J = [[-l1 sa, -l2 sp], [l1 ca, l2 cp]], G = J^{-1}, Jd = dJ/dt
    j00 = -l1 * sa
    j01 = -l2 * sp
    j10 = l1 * ca
    j11 = l2 * cp
    idet = 1.0 / (j00 * j11 - j01 * j10)
    g00 = j11 * idet
    g01 = -j01 * idet
    g10 = -j10 * idet
    g11 = j00 * idet
    w_a = g00 * v0 + g01 * v1
    w_p = g10 * v0 + g11 * v1
    m00, m01, m10, m11, c00, c01, c10, c11 = open_chain_core(J1, J2, h, cd, sd, w_a, w_p)
    e00, e01, e10, e11, f00, f01, f10, f11 = _projection_terms(
        m00,
        m01,
        m10,
        m11,
        c00,
        c01,
        c10,
        c11,
        g00,
        g01,
        g10,
        g11,
        -l1 * ca * w_a,
        -l2 * cp * w_p,
        -l1 * sa * w_a,
        -l2 * sp * w_p,
    )
    vx = l1 * w_a * w_a * ca + l2 * w_p * w_p * cp
    vy = l1 * w_a * w_a * sa + l2 * w_p * w_p * sp
    sdq = g00 * vx + g01 * vy
    return g00, g01, w_a, sdq, e00, e01, e10, e11, f00, f01, f10, f11


@kernel
def _task_model(P, me, qe, dqe, angles):
    n = P.shape[0]
    Me = np.zeros((2, 2))
    Ce = np.zeros((2, 2))
    Me[0, 0] = me
    Me[1, 1] = me
    S = np.full((n, 2), np.nan)
    Sd = np.full(n, np.nan)
    dqa = np.full(n, np.nan)
    qa = np.full(n, np.nan)
    phi = np.full(n, np.nan)
    singular = -1
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions(P, i, qe[0], qe[1])
        if not ok:
            Me[:, :] = 0.0
            Ce[:, :] = 0.0
            Me[0, 0] = me
            Me[1, 1] = me
            S[:, :] = np.nan
            Sd[:] = np.nan
            dqa[:] = np.nan
            return Me, Ce, S, Sd, qa, phi, dqa, i, -1
        if angles:
            qa[i] = encoder_reading(P, i, math.atan2(sa, ca))
            phi[i] = math.atan2(sp, cp)
        if abs(sd) < SINGULAR_SIN and singular < 0:
            singular = i
        g00, g01, w_a, sdq, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_terms(
            P, i, ca, sa, cp, sp, sd, cd, dqe[0], dqe[1]
        )
        Me[0, 0] += e00
        Me[0, 1] += e01
        Me[1, 0] += e10
        Me[1, 1] += e11
        Ce[0, 0] += f00
        Ce[0, 1] += f01
        Ce[1, 0] += f10
        Ce[1, 1] += f11
        S[i, 0] = g00
        S[i, 1] = g01
        dqa[i] = w_a
        Sd[i] = sdq
    return Me, Ce, S, Sd, qa, phi, dqa, -1, singular


@llvm_inline_kernel
def task_terms_into(P, me, qe, dqe, S):
    """:func:`task_terms` for the controllers, allocating nothing: ``S`` (n, 2) written
    into the caller's buffer (NaN when some chain cannot reach ``qe``), ``Me`` and ``Ce``
    returned as scalars, row-major: ``(Me00, Me01, Me10, Me11, Ce00, Ce01, Ce10, Ce11,
    bad, singular)``. The same sums in the same order as :func:`task_model`, so the
    same numbers bit for bit."""
    n = P.shape[0]
    m00 = me
    m01 = 0.0
    m10 = 0.0
    m11 = me
    c00 = 0.0
    c01 = 0.0
    c10 = 0.0
    c11 = 0.0
    singular = -1
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions(P, i, qe[0], qe[1])
        if not ok:
            for j in range(n):
                S[j, 0] = np.nan
                S[j, 1] = np.nan
            return me, 0.0, 0.0, me, 0.0, 0.0, 0.0, 0.0, i, -1
        if abs(sd) < SINGULAR_SIN and singular < 0:
            singular = i
        g00, g01, _, _, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_terms(
            P, i, ca, sa, cp, sp, sd, cd, dqe[0], dqe[1]
        )
        m00 += e00
        m01 += e01
        m10 += e10
        m11 += e11
        c00 += f00
        c01 += f01
        c10 += f10
        c11 += f11
        S[i, 0] = g00
        S[i, 1] = g01
    return m00, m01, m10, m11, c00, c01, c10, c11, -1, singular


class TaskModel(NamedTuple):
    """What :func:`task_model` returns (see there)."""

    Me: np.ndarray
    Ce: np.ndarray
    S: np.ndarray
    Sd_dqe: np.ndarray
    qa: np.ndarray
    phi: np.ndarray
    dqa: np.ndarray
    bad: int
    singular: int


class TaskTerms(NamedTuple):
    """What :func:`task_terms` returns: :class:`TaskModel` without the angles."""

    Me: np.ndarray
    Ce: np.ndarray
    S: np.ndarray
    Sd_dqe: np.ndarray
    dqa: np.ndarray
    bad: int
    singular: int


@kernel
def task_model(P, me, qe, dqe):
    """Everything the task-space model gives at one state, in one pass.

    Parameters: ``P`` (n, NCOL) packed parameters, ``me`` end-effector mass [kg],
    ``qe`` (2,) [m], ``dqe`` (2,) [m/s].

    Returns a :class:`TaskModel` ``(Me, Ce, S, Sd_dqe, qa, phi, dqa, bad, singular)``:
    ``Me`` (2, 2) [kg],
    ``Ce`` (2, 2) [kg/s], ``S`` (n, 2) [rad/m], ``Sd_dqe`` = ``S' dqe`` (n,)
    [rad/s^2], the encoder readings ``qa`` and passive angles ``phi`` (n,) [rad], the active rates
    ``dqa`` (n,) [rad/s], ``bad`` = first chain that cannot reach ``qe`` and
    ``singular`` = first chain with ``|sin(phi - qa)| < SINGULAR_SIN`` (each -1 if none).
    When ``bad >= 0``, ``qa, phi`` are NaN from chain ``bad`` on (as
    :func:`~rapm.kinematics.chain.inverse_kinematics`) and ``S, Sd_dqe, dqa`` NaN.
    """
    Me, Ce, S, Sd, qa, phi, dqa, bad, singular = _task_model(P, me, qe, dqe, True)
    return TaskModel(Me, Ce, S, Sd, qa, phi, dqa, bad, singular)


@kernel
def task_terms(P, me, qe, dqe):
    """:func:`task_model` without the angles (the controllers' kernel: trig-free).

    Returns a :class:`TaskTerms` ``(Me, Ce, S, Sd_dqe, dqa, bad, singular)``.
    """
    Me, Ce, S, Sd, _, _, dqa, bad, singular = _task_model(P, me, qe, dqe, False)
    return TaskTerms(Me, Ce, S, Sd, dqa, bad, singular)


@kernel
def task_dynamics_relative(P, me, qe, dqe):
    """``(Me, Ce)`` by the same projection, with each open chain written in relative
    angles ``(qa, qb = phi - qa)`` (an independent route to the same model)."""
    Me = np.zeros((2, 2))
    Ce = np.zeros((2, 2))
    Me[0, 0] = me
    Me[1, 1] = me
    qa, phi, bad = inverse_kinematics(P, qe)
    if bad >= 0:
        Me[:, :] = np.nan
        Ce[:, :] = np.nan
        return Me, Ce
    J = np.empty((2, 2))
    Jd = np.empty((2, 2))
    for i in range(P.shape[0]):
        l1 = P[i, L1]
        l2 = P[i, L2]
        th = link_angle(P, i, qa[i])
        qb = phi[i] - th
        ca = math.cos(th)
        sa = math.sin(th)
        cp = math.cos(th + qb)
        sp = math.sin(th + qb)
        J[0, 0] = -l1 * sa - l2 * sp
        J[0, 1] = -l2 * sp
        J[1, 0] = l1 * ca + l2 * cp
        J[1, 1] = l2 * cp
        G = _inv(J)
        w_a = G[0, 0] * dqe[0] + G[0, 1] * dqe[1]
        w_b = G[1, 0] * dqe[0] + G[1, 1] * dqe[1]
        w_p = w_a + w_b
        Jd[0, 0] = -l1 * ca * w_a - l2 * cp * w_p
        Jd[0, 1] = -l2 * cp * w_p
        Jd[1, 0] = -l1 * sa * w_a - l2 * sp * w_p
        Jd[1, 1] = -l2 * sp * w_p
        M, C = open_chain_relative(P, i, th, qb, w_a, w_b)
        _accumulate(Me, Ce, M, C, G, Jd)
    return Me, Ce


@kernel
def solve_2x2(A, b):
    """``A^{-1} b`` for a 2x2 ``A`` and (2,) ``b``."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    x = np.empty(2)
    x[0] = (A[1, 1] * b[0] - A[0, 1] * b[1]) / det
    x[1] = (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
    return x


@kernel
def forward_dynamics_terms(P, me, q0, q1, v0, v1, tau, use_friction, smoothing):
    """:func:`forward_dynamics` on scalars: ``(a0, a1, bad, singular)`` (``a0, a1`` NaN
    when ``bad >= 0``); :func:`forward_dynamics_k` with ``K = chain_constants(P)``."""
    return forward_dynamics_k(chain_constants(P), me, q0, q1, v0, v1, tau, use_friction, smoothing)


@llvm_inline_kernel  # called at every stage of the integrators: numba types it once
def forward_dynamics_k(K, me, q0, q1, v0, v1, tau, use_friction, smoothing):
    """The plant's inner kernel (:mod:`rapm.simulation.integrators`): the forward
    dynamics on scalars, with no array made, from the derived constants ``K``
    (:func:`rapm.model.derived.chain_constants`). Returns ``(a0, a1, bad, singular)``.

    The same sums as :func:`task_model` (``Me``, ``Ce`` bit for bit), accumulated in
    registers; ``Me ddqe = S^T (tau - f_a(dqa)) - Ce dqe``.
    """
    n = K.shape[0]
    a00 = me
    a01 = 0.0
    a10 = 0.0
    a11 = me
    c00 = 0.0
    c01 = 0.0
    c10 = 0.0
    c11 = 0.0
    r0 = 0.0
    r1 = 0.0
    singular = -1
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions_k(K, i, q0, q1)
        if not ok:
            return np.nan, np.nan, i, -1
        if abs(sd) < SINGULAR_SIN and singular < 0:
            singular = i
        g00, g01, w_a, _, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_core(
            K[i, KL1], K[i, KL2], K[i, KJ1], K[i, KJ2], K[i, KH], ca, sa, cp, sp, sd, cd, v0, v1
        )
        a00 += e00
        a01 += e01
        a10 += e10
        a11 += e11
        c00 += f00
        c01 += f01
        c10 += f10
        c11 += f11
        u = tau[i]
        if use_friction:
            u = u - friction_core(K[i, KFC], K[i, KFV], K[i, KDFS], K[i, KIVS], w_a, smoothing)
        r0 += g00 * u
        r1 += g01 * u
    b0 = r0 - (c00 * v0 + c01 * v1)
    b1 = r1 - (c10 * v0 + c11 * v1)
    idet = 1.0 / (a00 * a11 - a01 * a10)
    return (a11 * b0 - a01 * b1) * idet, (a00 * b1 - a10 * b0) * idet, -1, singular


@kernel
def forward_dynamics(P, me, qe, dqe, tau, use_friction, smoothing):
    """Task acceleration ``ddqe`` (2,) [m/s^2] under actuator torques ``tau`` (n,) [N m].

    ``Me ddqe = S^T (tau - f_a(dqa)) - Ce dqe``; friction only when ``use_friction``,
    with ``smoothing`` [rad/s] as in :func:`rapm.dynamics.friction.friction`. Also
    returns the IK/singularity status ``(bad, singular)`` of :func:`task_model`.
    """
    a0, a1, bad, singular = forward_dynamics_terms(
        P, me, qe[0], qe[1], dqe[0], dqe[1], tau, use_friction, smoothing
    )
    ddqe = np.empty(2)
    ddqe[0] = a0
    ddqe[1] = a1
    return ddqe, bad, singular


@kernel
def kinetic_energy(P, me, qe, dqe):
    """Kinetic energy ``T = 1/2 dqe^T Me dqe`` [J] of the whole mechanism."""
    Me, _, _, _, _, _, _ = task_terms(P, me, qe, dqe)
    return 0.5 * (
        Me[0, 0] * dqe[0] * dqe[0] + 2.0 * Me[0, 1] * dqe[0] * dqe[1] + Me[1, 1] * dqe[1] * dqe[1]
    )
