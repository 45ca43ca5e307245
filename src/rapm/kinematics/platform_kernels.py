"""Compiled kernels of a platform machine's kinematics: per-chain closed-form inverse
kinematics, the chain Jacobians, ``H_i``, ``S`` (n, 3), ``dH_i/dt``, ``S' dqe`` and the
Gauss-Newton forward kinematics from all encoders -- the numbers of
:mod:`rapm.kinematics.platform` (the NumPy reference, where the derivation is written
down) on a packed table, allocating nothing.

Pose ``qe = [px, py, phi]`` (m, m, rad). The machine is packed once
(:func:`platform_table`) into ``T`` (n, :data:`PCOL`), one row per chain, read with the
column constants below; ``kind`` is 0 (RRR), 1 (PRR) or 2 (RPR). The friction columns
sit at the point layout's ``FC, FV, FS, VS`` (:mod:`rapm.model.layout`), so the
point machine's friction kernels (:func:`rapm.dynamics.friction.friction_one`) read
``T`` unchanged, in the actuated coordinate's units (N m or N).

Every kernel writes into a :class:`PlatformWork` (made once per machine by
:func:`platform_work`): ``qa`` (n,) the IK readings, ``th`` (n, 2) the open chains'
coordinates, ``H`` (n, 2, 3), ``Jinv`` (n, 2, 2), ``Rc`` (n, 2) = ``R(phi) c_i``,
``tr`` (n,) the transmissions, ``Hd`` (n, 2, 3) = ``dH_i/dt``, ``dth`` (n, 2), and the
task terms ``Me``, ``Ce`` (3, 3), ``g`` (3,) of :mod:`rapm.dynamics.platform_kernels`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..model.layout import FC, FS, FV, VS

# --------------------------------------------------------------------- the table
AX = 0  # base A_i (RRR, RPR: the base joint; PRR: a point on the axis), world [m]
AY = 1
CX = 2  # attachment c_i in the platform frame [m]
CY = 3
KIND = 4  # 0 RRR, 1 PRR, 2 RPR
MODE = 5  # working mode +1 / -1 (RPR: 1)
OFF = 6  # RRR encoder offset [rad] (0 otherwise)
L1 = 7  # RRR active length [m]
L2 = 8  # RRR / PRR passive length [m]
ALPHA = 9  # PRR axis angle [rad]
LO = 10  # PRR / RPR stroke minimum [m]
# 11, 12: FC, FV (friction)
HI = 13  # PRR / RPR stroke maximum [m]
# 14, 15: FS, VS (friction)
M00 = 16  # RRR J1; PRR slider + passive mass; RPR rod mass
M11 = 17  # RRR J2; PRR passive I + m c^2; RPR cylinder I + m c^2 + rod I
HC = 18  # RRR m2 l1 c2; PRR passive m c; RPR rod COM from C [m]
G1 = 19  # RRR m1 c1 + m2 l1; PRR slider + passive mass; RPR cylinder m c
G2 = 20  # RRR m2 c2; PRR passive m c; RPR (unused)
PCOL = 21

RRR, PRR, RPR = 0, 1, 2
_KIND_CODE = {"RRR": RRR, "PRR": PRR, "RPR": RPR}

#: Reach statuses of :func:`chain_ik` (0 = assembled).
REACH, STROKE = 1, 2


def platform_table(params) -> np.ndarray:
    """``T`` (n, :data:`PCOL`), read-only, from a
    :class:`~rapm.model.platform.PlatformMechanismParameters`."""
    T = np.zeros((params.n, PCOL))
    for i, c in enumerate(params.chains):
        k = _KIND_CODE[c.kind]
        T[i, AX], T[i, AY] = c.base
        T[i, CX], T[i, CY] = c.attachment
        T[i, KIND] = k
        T[i, MODE] = c.working_mode
        T[i, FC] = c.coulomb_friction
        T[i, FV] = c.viscous_friction
        T[i, FS] = c.static_friction
        T[i, VS] = c.stribeck_velocity
        if k == RRR:
            T[i, OFF] = c.encoder_offset
            T[i, L1] = c.active_length
            T[i, L2] = c.passive_length
            T[i, M00] = (
                c.active_inertia
                + c.active_mass * c.active_com**2
                + c.rotor_inertia
                + c.passive_mass * c.active_length**2
            )
            T[i, M11] = c.passive_inertia + c.passive_mass * c.passive_com**2
            T[i, HC] = c.passive_mass * c.active_length * c.passive_com
            T[i, G1] = c.active_mass * c.active_com + c.passive_mass * c.active_length
            T[i, G2] = c.passive_mass * c.passive_com
        elif k == PRR:
            T[i, L2] = c.passive_length
            T[i, ALPHA] = c.axis_angle
            T[i, LO], T[i, HI] = c.stroke
            T[i, M00] = c.slider_mass + c.passive_mass
            T[i, M11] = c.passive_inertia + c.passive_mass * c.passive_com**2
            T[i, HC] = c.passive_mass * c.passive_com
            T[i, G1] = c.slider_mass + c.passive_mass
            T[i, G2] = c.passive_mass * c.passive_com
        else:
            T[i, LO], T[i, HI] = c.stroke
            T[i, M00] = c.rod_mass
            T[i, M11] = c.cylinder_inertia + c.cylinder_mass * c.cylinder_com**2 + c.rod_inertia
            T[i, HC] = c.rod_com
            T[i, G1] = c.cylinder_mass * c.cylinder_com
    T.setflags(write=False)
    return T


#: The platform vector ``pl``: mass [kg], inertia about the frame origin ``I + m |c|^2``
#: [kg m^2], COM (platform frame) [m], gravity in the plane [m/s^2].
PL_MASS, PL_INERTIA, PL_CX, PL_CY, PL_GX, PL_GY = range(6)


def platform_vector(params) -> np.ndarray:
    """``pl`` (6,), read-only (see :data:`PL_MASS` ...)."""
    p = params.platform
    pl = np.array(
        [
            p.mass,
            p.inertia + p.mass * float(np.dot(p.com, p.com)),
            p.com[0],
            p.com[1],
            params.gravity[0],
            params.gravity[1],
        ]
    )
    pl.setflags(write=False)
    return pl


class PlatformWork(NamedTuple):
    """Scratch and results of the platform kernels (see the module docstring)."""

    qa: np.ndarray  # (n,)
    th: np.ndarray  # (n, 2)
    H: np.ndarray  # (n, 2, 3)
    Jinv: np.ndarray  # (n, 2, 2)
    Rc: np.ndarray  # (n, 2)
    tr: np.ndarray  # (n,)
    Hd: np.ndarray  # (n, 2, 3)
    dth: np.ndarray  # (n, 2)
    Me: np.ndarray  # (3, 3)
    Ce: np.ndarray  # (3, 3)
    g: np.ndarray  # (3,)
    S: np.ndarray  # (n, 3) copy of the first rows of H
    r: np.ndarray  # (n,) FK residual
    x: np.ndarray  # (3,) FK scratch: the step
    A: np.ndarray  # (3, 3) scratch: normal equations / Me copy
    b: np.ndarray  # (3,) scratch
    trial: np.ndarray  # (3,) scratch: the FK's trial pose


def platform_work(n: int) -> PlatformWork:
    """Fresh :class:`PlatformWork` for ``n`` chains."""
    z = np.zeros
    return PlatformWork(
        z(n),
        z((n, 2)),
        z((n, 2, 3)),
        z((n, 2, 2)),
        z((n, 2)),
        z(n),
        z((n, 2, 3)),
        z((n, 2)),
        z((3, 3)),
        z((3, 3)),
        z(3),
        z((n, 3)),
        z(n),
        z(3),
        z((3, 3)),
        z(3),
        z(3),
    )


# ----------------------------------------------------------------- kinematics
@inline_kernel
def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@inline_kernel
def chain_ik(T, i, cx, cy):
    """Closed-form IK of chain ``i`` with its tip at ``(cx, cy)`` [m], on its branch:
    ``(status, qa, a, b)``; status 0, :data:`REACH` or :data:`STROKE` (then ``qa`` the
    slider position or leg length that would be needed, or NaN)."""
    rx = cx - T[i, AX]
    ry = cy - T[i, AY]
    kind = T[i, KIND]
    if kind == RRR:
        l1 = T[i, L1]
        l2 = T[i, L2]
        d = math.hypot(rx, ry)
        if d > l1 + l2 or d < abs(l1 - l2) or d == 0.0:
            return REACH, np.nan, np.nan, np.nan
        cg = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
        t = math.atan2(ry, rx) + T[i, MODE] * math.acos(min(1.0, max(-1.0, cg)))
        bx = rx - l1 * math.cos(t)
        by = ry - l1 * math.sin(t)
        return 0, _wrap(t + T[i, OFF]), _wrap(t), math.atan2(by, bx)
    if kind == PRR:
        ca = math.cos(T[i, ALPHA])
        sa = math.sin(T[i, ALPHA])
        along = rx * ca + ry * sa
        across = rx * -sa + ry * ca
        l = T[i, L2]
        disc = l * l - across * across
        if disc < 0.0:
            return REACH, np.nan, np.nan, np.nan
        s = along + T[i, MODE] * math.sqrt(disc)
        if not T[i, LO] <= s <= T[i, HI]:
            return STROKE, s, np.nan, np.nan
        return 0, s, s, math.atan2(ry - s * sa, rx - s * ca)
    rho = math.hypot(rx, ry)
    if not T[i, LO] <= rho <= T[i, HI]:
        return STROKE, rho, np.nan, np.nan
    return 0, rho, rho, math.atan2(ry, rx)


@inline_kernel
def jacobian_entries(T, i, a, b):
    """``(J00, J01, J10, J11)`` of chain ``i``'s tip Jacobian at ``theta = (a, b)``."""
    kind = T[i, KIND]
    if kind == RRR:
        l1 = T[i, L1]
        l2 = T[i, L2]
        return -l1 * math.sin(a), -l2 * math.sin(b), l1 * math.cos(a), l2 * math.cos(b)
    if kind == PRR:
        l = T[i, L2]
        return math.cos(T[i, ALPHA]), -l * math.sin(b), math.sin(T[i, ALPHA]), l * math.cos(b)
    cb = math.cos(b)
    sb = math.sin(b)
    return cb, -a * sb, sb, a * cb


@kernel
def kinematics_into(T, qe, w):
    """IK, ``H_i``, ``S`` and the transmissions at the pose ``qe`` (3,) into ``w``
    (:class:`PlatformWork`). Returns ``(chain, status)``: ``(-1, 0)`` when every chain
    reaches ``qe``, else the first chain that does not and :data:`REACH` or
    :data:`STROKE` (``w.qa[chain]`` then holds the value :func:`chain_ik` gave)."""
    n = T.shape[0]
    c = math.cos(qe[2])
    s = math.sin(qe[2])
    for i in range(n):
        rcx = c * T[i, CX] - s * T[i, CY]
        rcy = s * T[i, CX] + c * T[i, CY]
        st, q, a, b = chain_ik(T, i, qe[0] + rcx, qe[1] + rcy)
        w.qa[i] = q
        if st != 0:
            return i, st
        w.th[i, 0] = a
        w.th[i, 1] = b
        w.Rc[i, 0] = rcx
        w.Rc[i, 1] = rcy
        j00, j01, j10, j11 = jacobian_entries(T, i, a, b)
        det = j00 * j11 - j01 * j10
        i00 = j11 / det
        i01 = -j01 / det
        i10 = -j10 / det
        i11 = j00 / det
        w.Jinv[i, 0, 0] = i00
        w.Jinv[i, 0, 1] = i01
        w.Jinv[i, 1, 0] = i10
        w.Jinv[i, 1, 1] = i11
        # H = Jinv K, K = [[1, 0, -rcy], [0, 1, rcx]]
        w.H[i, 0, 0] = i00
        w.H[i, 0, 1] = i01
        w.H[i, 0, 2] = -i00 * rcy + i01 * rcx
        w.H[i, 1, 0] = i10
        w.H[i, 1, 1] = i11
        w.H[i, 1, 2] = -i10 * rcy + i11 * rcx
        for j in range(3):
            w.S[i, j] = w.H[i, 0, j]
        w.tr[i] = abs(det) / (math.hypot(j00, j10) * math.hypot(j01, j11))
    return -1, 0


@kernel
def h_dot_into(T, dqe, w):
    """``dth_i = H_i dqe`` and ``dH_i/dt = J_i^-1 (dK_i/dt - J_i' H_i)`` into ``w.dth``,
    ``w.Hd`` (after :func:`kinematics_into` at the same pose)."""
    n = T.shape[0]
    wz = dqe[2]
    for i in range(n):
        da = w.H[i, 0, 0] * dqe[0] + w.H[i, 0, 1] * dqe[1] + w.H[i, 0, 2] * dqe[2]
        db = w.H[i, 1, 0] * dqe[0] + w.H[i, 1, 1] * dqe[1] + w.H[i, 1, 2] * dqe[2]
        w.dth[i, 0] = da
        w.dth[i, 1] = db
        a = w.th[i, 0]
        b = w.th[i, 1]
        kind = T[i, KIND]
        if kind == RRR:
            l1 = T[i, L1]
            l2 = T[i, L2]
            d00 = -l1 * da * math.cos(a)
            d10 = -l1 * da * math.sin(a)
            d01 = -l2 * db * math.cos(b)
            d11 = -l2 * db * math.sin(b)
        elif kind == PRR:
            l = T[i, L2]
            d00 = 0.0
            d10 = 0.0
            d01 = -l * db * math.cos(b)
            d11 = -l * db * math.sin(b)
        else:
            cb = math.cos(b)
            sb = math.sin(b)
            d00 = -db * sb
            d10 = db * cb
            d01 = -da * sb - a * db * cb
            d11 = da * cb - a * db * sb
        for j in range(3):
            # M = dK/dt - J' H, dK/dt = [[0, 0, -rcx phi'], [0, 0, -rcy phi']]
            m0 = -(d00 * w.H[i, 0, j] + d01 * w.H[i, 1, j])
            m1 = -(d10 * w.H[i, 0, j] + d11 * w.H[i, 1, j])
            if j == 2:
                m0 -= w.Rc[i, 0] * wz
                m1 -= w.Rc[i, 1] * wz
            w.Hd[i, 0, j] = w.Jinv[i, 0, 0] * m0 + w.Jinv[i, 0, 1] * m1
            w.Hd[i, 1, j] = w.Jinv[i, 1, 0] * m0 + w.Jinv[i, 1, 1] * m1


@kernel
def jacobian_rate_into(T, dqe, w, out):
    """``S' dqe`` (n,) into ``out`` (after :func:`kinematics_into`; fills ``w.Hd``)."""
    h_dot_into(T, dqe, w)
    for i in range(T.shape[0]):
        out[i] = w.Hd[i, 0, 0] * dqe[0] + w.Hd[i, 0, 1] * dqe[1] + w.Hd[i, 0, 2] * dqe[2]


@inline_kernel
def solve3_into(A, b, out):
    """``out = A^-1 b`` for a symmetric positive definite ``A`` (3, 3) (Cholesky);
    returns False if ``A`` is not positive definite."""
    l00 = A[0, 0]
    if not l00 > 0.0:
        return False
    l00 = math.sqrt(l00)
    l10 = A[1, 0] / l00
    l20 = A[2, 0] / l00
    d = A[1, 1] - l10 * l10
    if not d > 0.0:
        return False
    l11 = math.sqrt(d)
    l21 = (A[2, 1] - l20 * l10) / l11
    d = A[2, 2] - l20 * l20 - l21 * l21
    if not d > 0.0:
        return False
    l22 = math.sqrt(d)
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - l20 * y0 - l21 * y1) / l22
    out[2] = y2 / l22
    out[1] = (y1 - l21 * out[2]) / l11
    out[0] = (y0 - l10 * out[1] - l20 * out[2]) / l00
    return True


@inline_kernel
def normal_solve_into(S, v, out, A, b):
    """``out = (S^T S)^-1 S^T v`` (3,) for ``S`` (n, 3), ``v`` (n,) (``A`` (3, 3) and
    ``b`` (3,) scratch); False when ``S`` has rank < 3."""
    n = S.shape[0]
    for j in range(3):
        acc = 0.0
        for i in range(n):
            acc += S[i, j] * v[i]
        b[j] = acc
        for k in range(3):
            acc = 0.0
            for i in range(n):
                acc += S[i, j] * S[i, k]
            A[j, k] = acc
    return solve3_into(A, b, out)


@kernel
def residual_into(T, qa, w):
    """``w.r = qa - w.qa``, the RRR entries wrapped to (-pi, pi]."""
    for i in range(T.shape[0]):
        d = qa[i] - w.qa[i]
        w.r[i] = _wrap(d) if T[i, KIND] == RRR else d


@kernel
def forward_kinematics_into(T, qa, guess, tol, max_iter, w, x):
    """Gauss-Newton on ``|qa - IK(qe)|^2`` from ``guess`` (3,) into ``x`` (3,), as
    :func:`rapm.kinematics.platform.forward_kinematics` (branch kept, step halving when
    an iterate leaves a chain's reach or stroke). Returns ``(iterations, status)``:
    status 0 converged, 1 no assembled pose along the step, 2 no convergence; ``w``
    then holds the kinematics and the residual ``w.r`` at ``x``."""
    n = T.shape[0]
    for j in range(3):
        x[j] = guess[j]
    bad, _ = kinematics_into(T, x, w)
    if bad >= 0:
        for i in range(n):
            w.r[i] = np.nan
        return 0, 1
    residual_into(T, qa, w)
    dx = w.x
    trial = w.trial
    A = w.A
    b = w.b
    step_norm = np.inf
    for it in range(1, max_iter + 1):
        if not normal_solve_into(w.S, w.r, dx, A, b):
            return it, 2
        lam = 1.0
        ok = False
        for _ in range(40):
            for j in range(3):
                trial[j] = x[j] + lam * dx[j]
            bad, _ = kinematics_into(T, trial, w)
            if bad < 0:
                ok = True
                break
            lam *= 0.5
        if not ok:
            kinematics_into(T, x, w)  # back to the last assembled iterate
            residual_into(T, qa, w)
            return it, 1
        step_norm = 0.0
        big = 1.0
        for j in range(3):
            step_norm = max(step_norm, abs(lam * dx[j]))
            x[j] = x[j] + lam * dx[j]
            big = max(big, abs(x[j]))
        residual_into(T, qa, w)
        if step_norm <= tol * big:
            return it, 0
    if step_norm < 1e-10:
        return max_iter, 0
    return max_iter, 2


@kernel
def joint_reference(T, qe, dqe, w):
    """Nominal joint references on a grid: ``qa_d = IK(qe_d)`` and ``dqa_d = S(qe_d)
    dqe_d``, each (N, n), for ``qe, dqe`` (N, 3); and the first row whose pose some
    chain cannot reach (-1 if none; the rows from there on are NaN)."""
    N = qe.shape[0]
    n = T.shape[0]
    qa_d = np.full((N, n), np.nan)
    dqa_d = np.full((N, n), np.nan)
    for k in range(N):
        bad, _ = kinematics_into(T, qe[k], w)
        if bad >= 0:
            return qa_d, dqa_d, k
        for i in range(n):
            qa_d[k, i] = w.qa[i]
            dqa_d[k, i] = w.S[i, 0] * dqe[k, 0] + w.S[i, 1] * dqe[k, 1] + w.S[i, 2] * dqe[k, 2]
    return qa_d, dqa_d, -1
