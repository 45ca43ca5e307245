"""Compiled kernels of a platform machine's task dynamics: ``Me``, ``Ce``, ``g`` by
projection of the cut open chains, the actuator friction, and the forward dynamics --
the numbers of :mod:`rapm.dynamics.platform` (the NumPy reference, where the model is
derived) on the packed table of :mod:`rapm.kinematics.platform_kernels`, allocating
nothing.

    Me ddqe + Ce dqe + g(qe) + S^T f_a = S^T tau,   qe = [px, py, phi] (m, m, rad),

``tau`` (n,) in N m (RRR) or N (PRR, RPR); ``f_a`` the friction of
:mod:`rapm.dynamics.friction` on the actuated rates ``dqa = S dqe``.
"""

from __future__ import annotations

import math

from .._jit import inline_kernel, kernel
from ..kinematics.platform_kernels import (
    ALPHA,
    G1,
    G2,
    HC,
    KIND,
    M00,
    M11,
    PL_CX,
    PL_CY,
    PL_GX,
    PL_GY,
    PL_INERTIA,
    PL_MASS,
    PRR,
    RRR,
    h_dot_into,
    kinematics_into,
    solve3_into,
)
from .friction import friction_one


@inline_kernel
def chain_inertia_terms(T, i, a, b):
    """``(M00, M01, M11, dM01/da, dM01/db, dM11/da)`` of open chain ``i`` at ``(a, b)``
    (``dM00 = dM11/db = 0`` for every kind)."""
    kind = T[i, KIND]
    if kind == RRR:
        h = T[i, HC]
        s = h * math.sin(b - a)
        return T[i, M00], h * math.cos(b - a), T[i, M11], s, -s, 0.0
    if kind == PRR:
        hl = T[i, HC]
        al = T[i, ALPHA]
        return T[i, M00], hl * math.sin(al - b), T[i, M11], 0.0, -hl * math.cos(al - b), 0.0
    mr = T[i, M00]
    lever = a - T[i, HC]
    return mr, 0.0, T[i, M11] + mr * lever * lever, 0.0, 0.0, 2.0 * mr * lever


@inline_kernel
def chain_gravity_terms(T, i, a, b, gx, gy):
    """``g_i = dV_i/dtheta`` (two scalars) of open chain ``i`` in the field ``(gx, gy)``."""
    kind = T[i, KIND]
    gnb = -gx * math.sin(b) + gy * math.cos(b)  # g . n(b)
    if kind == RRR:
        gna = -gx * math.sin(a) + gy * math.cos(a)
        return -T[i, G1] * gna, -T[i, G2] * gnb
    if kind == PRR:
        gua = gx * math.cos(T[i, ALPHA]) + gy * math.sin(T[i, ALPHA])
        return -T[i, G1] * gua, -T[i, G2] * gnb
    mr = T[i, M00]
    k = T[i, G1] + mr * (a - T[i, HC])
    gub = gx * math.cos(b) + gy * math.sin(b)
    return -mr * gub, -k * gnb


@kernel
def task_terms_into(T, pl, qe, dqe, w):
    """``Me``, ``Ce`` (3, 3) and ``g`` (3,) into ``w.Me``, ``w.Ce``, ``w.g`` at
    ``(qe, dqe)``, after :func:`~rapm.kinematics.platform_kernels.kinematics_into` at
    ``qe`` (this fills ``w.Hd``, ``w.dth``)."""
    h_dot_into(T, dqe, w)
    Me, Ce, g = w.Me, w.Ce, w.g
    m = pl[PL_MASS]
    c = math.cos(qe[2])
    s = math.sin(qe[2])
    rx = c * pl[PL_CX] - s * pl[PL_CY]
    ry = s * pl[PL_CX] + c * pl[PL_CY]
    gx = pl[PL_GX]
    gy = pl[PL_GY]
    # M_p = [[m, 0, -m ry], [0, m, m rx], [., ., I + m |c|^2]]; dM_p/dphi: E r -> -r
    for j in range(3):
        for k in range(3):
            Me[j, k] = 0.0
            Ce[j, k] = 0.0
    Me[0, 0] = m
    Me[1, 1] = m
    Me[0, 2] = Me[2, 0] = -m * ry
    Me[1, 2] = Me[2, 1] = m * rx
    Me[2, 2] = pl[PL_INERTIA]
    # Christoffel: only dM[a, 2, 2] = dM[2, a, 2] = -m r_a (a = 0, 1) are non-zero:
    # C[a, 2] = -m r_a phi', C[2, a] = 0, C[2, 2] = 0
    w2 = dqe[2]
    Ce[0, 2] = -m * rx * w2
    Ce[1, 2] = -m * ry * w2
    g[0] = -m * gx
    g[1] = -m * gy
    g[2] = -m * (gx * -ry + gy * rx)
    n = T.shape[0]
    for i in range(n):
        a = w.th[i, 0]
        b = w.th[i, 1]
        da = w.dth[i, 0]
        db = w.dth[i, 1]
        m00, m01, m11, d01a, d01b, d11a = chain_inertia_terms(T, i, a, b)
        # the chain's Christoffel matrix (dM00 = dM11/db = 0 for every kind)
        c00 = _c(0, 0, d01a, d01b, d11a, da, db)
        c01 = _c(0, 1, d01a, d01b, d11a, da, db)
        c10 = _c(1, 0, d01a, d01b, d11a, da, db)
        c11 = _c(1, 1, d01a, d01b, d11a, da, db)
        ga, gb = chain_gravity_terms(T, i, a, b, gx, gy)
        for j in range(3):
            h0j = w.H[i, 0, j]
            h1j = w.H[i, 1, j]
            # (M H)[:, j], (M Hd + C H)[:, j]
            mh0 = m00 * h0j + m01 * h1j
            mh1 = m01 * h0j + m11 * h1j
            hd0 = w.Hd[i, 0, j]
            hd1 = w.Hd[i, 1, j]
            q0 = m00 * hd0 + m01 * hd1 + c00 * h0j + c01 * h1j
            q1 = m01 * hd0 + m11 * hd1 + c10 * h0j + c11 * h1j
            for k in range(3):
                h0k = w.H[i, 0, k]
                h1k = w.H[i, 1, k]
                Me[k, j] += h0k * mh0 + h1k * mh1
                Ce[k, j] += h0k * q0 + h1k * q1
        for k in range(3):
            g[k] += w.H[i, 0, k] * ga + w.H[i, 1, k] * gb


@inline_kernel
def _dM(i, j, l, d01a, d01b, d11a):
    """``dM_ij / dq_l`` of a chain (2 x 2) from its three non-zero derivatives."""
    if i != j:
        return d01a if l == 0 else d01b
    if i == 1 and l == 0:
        return d11a
    return 0.0


@inline_kernel
def _c(i, j, d01a, d01b, d11a, da, db):
    """``C_ij = 1/2 sum_l (dM_ij/dq_l + dM_il/dq_j - dM_jl/dq_i) dq_l``."""
    acc = 0.0
    for l in range(2):
        v = da if l == 0 else db
        acc += (
            _dM(i, j, l, d01a, d01b, d11a)
            + _dM(i, l, j, d01a, d01b, d11a)
            - _dM(j, l, i, d01a, d01b, d11a)
        ) * v
    return 0.5 * acc


@kernel
def forward_dynamics_into(T, pl, qe, dqe, tau, use_friction, smoothing, w, ddqe):
    """``ddqe`` (3,) [m/s^2, m/s^2, rad/s^2] under ``tau`` (n,) at ``(qe, dqe)``, into
    ``ddqe``. Returns ``(chain, status)`` as
    :func:`~rapm.kinematics.platform_kernels.kinematics_into` (``ddqe`` NaN when a
    chain does not reach ``qe``), or ``(-1, 3)`` when ``Me`` is not positive definite."""
    bad, st = kinematics_into(T, qe, w)
    if bad >= 0:
        for j in range(3):
            ddqe[j] = math.nan
        return bad, st
    task_terms_into(T, pl, qe, dqe, w)
    n = T.shape[0]
    rhs = w.b
    for j in range(3):
        rhs[j] = -w.g[j] - (w.Ce[j, 0] * dqe[0] + w.Ce[j, 1] * dqe[1] + w.Ce[j, 2] * dqe[2])
    for i in range(n):
        f = tau[i]
        if use_friction:
            v = w.S[i, 0] * dqe[0] + w.S[i, 1] * dqe[1] + w.S[i, 2] * dqe[2]
            f -= friction_one(T, i, v, smoothing)
        for j in range(3):
            rhs[j] += w.S[i, j] * f
    if not solve3_into(w.Me, rhs, ddqe):
        for j in range(3):
            ddqe[j] = math.nan
        return -1, 3
    return -1, 0


@kernel
def friction_into(T, dqa, smoothing, out):
    """Actuator friction ``f_a`` (n,) [N m or N] at the rates ``dqa`` (n,) into ``out``."""
    for i in range(T.shape[0]):
        out[i] = friction_one(T, i, dqa[i], smoothing)
