"""Distribution of a task-space force over redundant actuators (pure kernels).

The actuator torques ``tau`` (n,) produce the task-space force ``tau_e = S^T tau``.
For ``n > 2`` the solutions of ``S^T tau = tau_e`` form an affine space; these kernels
return

* the minimum-norm solution ``tau = (S^T)^+ tau_e = S (S^T S)^{-1} tau_e``;
* the weighted minimum-norm solution, minimising ``tau^T W tau`` with ``W = diag(w)``:
  ``tau = W^{-1} S (S^T W^{-1} S)^{-1} tau_e``;
* an internal preload ``N tau_0`` with ``N = I - S (S^T S)^{-1} S^T`` the orthogonal
  projector onto the null space of ``S^T``: it changes ``tau`` but not ``S^T tau``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel, llvm_inline_kernel
from ..kinematics.parallel import gram_2


@kernel
def _inv_2x2(a, b, c, d):
    det = a * d - b * c
    return d / det, -b / det, -c / det, a / det


@llvm_inline_kernel
def _inverse_gram(S):
    """``(S^T S)^{-1}`` of ``S`` (n, 2) as its four entries ``(i00, i01, i10, i11)``."""
    a, b, c = gram_2(S)
    return _inv_2x2(a, b, b, c)


@kernel
def distribute_weighted(S, tau_e, w):
    """``tau`` (n,) minimising ``sum_i w_i tau_i^2`` subject to ``S^T tau = tau_e``.

    ``w`` (n,) are positive weights (all ones gives the minimum-norm solution).
    """
    n = S.shape[0]
    a = 0.0
    b = 0.0
    c = 0.0
    for i in range(n):
        iw = 1.0 / w[i]
        a += S[i, 0] * S[i, 0] * iw
        b += S[i, 0] * S[i, 1] * iw
        c += S[i, 1] * S[i, 1] * iw
    i00, i01, i10, i11 = _inv_2x2(a, b, b, c)
    y0 = i00 * tau_e[0] + i01 * tau_e[1]
    y1 = i10 * tau_e[0] + i11 * tau_e[1]
    tau = np.empty(n)
    for i in range(n):
        tau[i] = (S[i, 0] * y0 + S[i, 1] * y1) / w[i]
    return tau


@llvm_inline_kernel
def distribute_min_norm_into(S, t0, t1, tau):
    """:func:`distribute_min_norm` of ``tau_e = (t0, t1)`` into ``tau`` (n,): the same
    numbers as :func:`distribute_weighted` with unit weights (multiplying and dividing
    by 1 is exact), without the weight array; allocates nothing."""
    n = S.shape[0]
    i00, i01, i10, i11 = _inverse_gram(S)
    y0 = i00 * t0 + i01 * t1
    y1 = i10 * t0 + i11 * t1
    for i in range(n):
        tau[i] = S[i, 0] * y0 + S[i, 1] * y1


@kernel
def distribute_min_norm_terms(S, t0, t1):
    """:func:`distribute_min_norm` of ``tau_e = (t0, t1)`` (a new array; see
    :func:`distribute_min_norm_into`)."""
    tau = np.empty(S.shape[0])
    distribute_min_norm_into(S, t0, t1, tau)
    return tau


@kernel
def distribute_min_norm(S, tau_e):
    """``tau = (S^T)^+ tau_e`` (n,): the minimum-norm actuator torques [N m]."""
    return distribute_min_norm_terms(S, tau_e[0], tau_e[1])


@kernel
def null_space_projector(S):
    """``N = I - S (S^T S)^{-1} S^T`` (n, n): projector onto the null space of ``S^T``."""
    n = S.shape[0]
    i00, i01, i10, i11 = _inverse_gram(S)
    N = np.empty((n, n))
    for r in range(n):
        for k in range(n):
            v = S[r, 0] * (i00 * S[k, 0] + i01 * S[k, 1]) + S[r, 1] * (
                i10 * S[k, 0] + i11 * S[k, 1]
            )
            N[r, k] = (1.0 if r == k else 0.0) - v
    return N


@kernel
def add_preload(S, tau, tau0):
    """``tau + N tau0`` (n,): adds the part of ``tau0`` that lies in the null space of ``S^T``."""
    N = null_space_projector(S)
    n = S.shape[0]
    out = tau.copy()
    for r in range(n):
        for k in range(n):
            out[r] += N[r, k] * tau0[k]
    return out


# --------------------------------------------------------------------------------------
# Constrained distributions (issue 23), for any n chains and any task dimension
# m = S.shape[1]. With tau0 = (S^T)^+ F the minimum-norm solution and Z (n, r),
# r = n - m, an orthonormal basis of null(S^T) (:func:`null_basis_into`), every solution
# of S^T tau = F is tau = tau0 + Z z, and |tau|^2 = |tau0|^2 + |z|^2 (tau0 is in range(S),
# orthogonal to Z). Each distribution chooses the null coordinates z; a target ``p``
# (r,) -- the preload [N m] -- is the z each one stays nearest to within what it must
# respect. The constrained ones are least-distance programs in z, solved by
# :func:`ldp_into` (closed form for r <= 1, Lawson & Hanson's NNLS otherwise).

#: Status of a constrained distribution.
FEASIBLE, INFEASIBLE, FLANK_LOST = 0, 1, 2


class DistributionWork(NamedTuple):
    """Scratch of the constrained distributions for ``n`` chains, task dimension ``m``
    (:func:`distribution_work`); overwritten by every call, holds nothing between calls.
    After a call ``Z`` holds the null basis and ``tau0`` the minimum-norm solution."""

    G: np.ndarray  # (m, m) Cholesky factor of S^T S
    y: np.ndarray  # (m,)
    tau0: np.ndarray  # (n,) minimum-norm solution
    Z: np.ndarray  # (n, r) orthonormal basis of null(S^T)
    v: np.ndarray  # (n,)
    z: np.ndarray  # (r,) null coordinates
    A: np.ndarray  # (2n, r) constraint rows  A z >= h
    h: np.ndarray  # (2n,)
    E: np.ndarray  # (r+1, 2n) the NNLS matrix of the least-distance program
    u: np.ndarray  # (2n,) NNLS solution
    w: np.ndarray  # (2n,) NNLS dual
    s: np.ndarray  # (2n,) NNLS trial solution
    P: np.ndarray  # (2n,) int64: NNLS passive set (1) or not (0)
    M: np.ndarray  # (2n, 2n) normal equations of the passive columns
    b: np.ndarray  # (2n,)
    idx: np.ndarray  # (2n,) int64: the passive columns in order
    res: np.ndarray  # (r+1,) NNLS residual
    f: np.ndarray  # (r+1,) NNLS right-hand side


def distribution_work(n: int, m: int = 2) -> DistributionWork:
    """Fresh :class:`DistributionWork` for ``n`` chains and task dimension ``m``."""
    r = n - m
    p = 2 * n
    return DistributionWork(
        np.zeros((m, m)),
        np.zeros(m),
        np.zeros(n),
        np.zeros((n, r)),
        np.zeros(n),
        np.zeros(r),
        np.zeros((p, r)),
        np.zeros(p),
        np.zeros((r + 1, p)),
        np.zeros(p),
        np.zeros(p),
        np.zeros(p),
        np.zeros(p, dtype=np.int64),
        np.zeros((p, p)),
        np.zeros(p),
        np.zeros(p, dtype=np.int64),
        np.zeros(r + 1),
        np.zeros(r + 1),
    )


@kernel
def _cholesky(A, k):
    """The lower Cholesky factor of the leading ``k x k`` block of ``A``, in place
    (upper part untouched); False if that block is not positive definite."""
    for j in range(k):
        d = A[j, j]
        for q in range(j):
            d -= A[j, q] * A[j, q]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, k):
            s = A[i, j]
            for q in range(j):
                s -= A[i, q] * A[j, q]
            A[i, j] = s / d
    return True


@kernel
def _cholesky_solve(L, k, b, x):
    """``x`` (k,) with ``L L^T x = b`` (``L`` from :func:`_cholesky`; ``x`` may be ``b``)."""
    for i in range(k):
        s = b[i]
        for q in range(i):
            s -= L[i, q] * x[q]
        x[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = x[i]
        for q in range(i + 1, k):
            s -= L[q, i] * x[q]
        x[i] = s / L[i, i]


@kernel
def _factor_gram(S, G):
    """``G`` (m, m) := the Cholesky factor of ``S^T S``; False if ``S`` is rank deficient."""
    n, m = S.shape
    for a in range(m):
        for c in range(a + 1):
            s = 0.0
            for i in range(n):
                s += S[i, a] * S[i, c]
            G[a, c] = s
    return _cholesky(G, m)


@kernel
def min_norm_into(S, F, work, tau):
    """``tau = S (S^T S)^{-1} F`` (n,) for any task dimension ``m = S.shape[1]``; False
    (``tau`` NaN) if ``S`` is rank deficient. Uses ``work.G``, ``work.y``."""
    n, m = S.shape
    if not _factor_gram(S, work.G):
        for i in range(n):
            tau[i] = np.nan
        return False
    y = work.y
    _cholesky_solve(work.G, m, F, y)
    for i in range(n):
        s = 0.0
        for a in range(m):
            s += S[i, a] * y[a]
        tau[i] = s
    return True


@kernel
def null_basis_into(S, work):
    """An orthonormal basis of ``null(S^T)`` into ``work.Z`` (n, r), ``r = n - m``; the
    Cholesky factor of ``S^T S`` must be in ``work.G`` (:func:`min_norm_into`).

    Column ``c`` is the part of the unit vector ``e_j`` orthogonal to ``range(S)`` and
    to the previous columns, normalised, for the first motors ``j`` in order whose part
    is not negligible (> 1e-6): its entry ``j`` is positive. For ``n = m + 1`` this is
    the unit null vector with a positive first entry (all entries positive on the
    paper's machine along its circle). Returns the number of columns found (``r``
    unless ``S`` is degenerate)."""
    n, m = S.shape
    r = n - m
    Z, v, y = work.Z, work.v, work.y
    c = 0
    for j in range(n):
        if c == r:
            break
        for a in range(m):
            y[a] = S[j, a]
        _cholesky_solve(work.G, m, y, y)  # (S^T S)^{-1} S^T e_j
        for i in range(n):
            s = 0.0
            for a in range(m):
                s += S[i, a] * y[a]
            v[i] = (1.0 if i == j else 0.0) - s
        for _ in range(2):  # Gram-Schmidt twice: orthogonal to rounding
            for q in range(c):
                d = 0.0
                for i in range(n):
                    d += Z[i, q] * v[i]
                for i in range(n):
                    v[i] -= d * Z[i, q]
        nv = 0.0
        for i in range(n):
            nv += v[i] * v[i]
        nv = np.sqrt(nv)
        if nv > 1e-6:
            for i in range(n):
                Z[i, c] = v[i] / nv
            c += 1
    return c


@kernel
def _nnls(E, f, work, max_iter):
    """Lawson & Hanson's NNLS: ``work.u`` (p,) >= 0 minimising ``|E u - f|``, ``E``
    (k, p), ``f`` (k,). Returns the number of outer iterations, -1 if ``max_iter`` was hit."""
    k, p = E.shape
    u, w, s, P, M, b, idx, res = work.u, work.w, work.s, work.P, work.M, work.b, work.idx, work.res
    for j in range(p):
        u[j] = 0.0
        P[j] = 0
    tol = 1e-12
    it = 0
    while True:
        for i in range(k):
            acc = f[i]
            for j in range(p):
                acc -= E[i, j] * u[j]
            res[i] = acc
        t = -1
        best = tol
        for j in range(p):
            if P[j] == 0:
                acc = 0.0
                for i in range(k):
                    acc += E[i, j] * res[i]
                w[j] = acc
                if acc > best:
                    best = acc
                    t = j
        if t < 0:
            return it
        it += 1
        if it > max_iter:
            return -1
        P[t] = 1
        while True:  # least squares on the passive columns
            q = 0
            for j in range(p):
                if P[j] == 1:
                    idx[q] = j
                    q += 1
            for a in range(q):
                ja = idx[a]
                for c in range(a + 1):
                    jc = idx[c]
                    acc = 0.0
                    for i in range(k):
                        acc += E[i, ja] * E[i, jc]
                    M[a, c] = acc
                acc = 0.0
                for i in range(k):
                    acc += E[i, ja] * f[i]
                b[a] = acc
            if not _cholesky(M, q):  # a dependent column: drop the newest one
                P[t] = 0
                return it
            _cholesky_solve(M, q, b, b)
            for j in range(p):
                s[j] = 0.0
            ok = True
            for a in range(q):
                s[idx[a]] = b[a]
                if b[a] <= tol:
                    ok = False
            if ok:
                for j in range(p):
                    u[j] = s[j]
                break
            alpha = 1.0
            for a in range(q):
                j = idx[a]
                if s[j] <= tol:
                    d = u[j] - s[j]
                    if d > 0.0 and u[j] / d < alpha:
                        alpha = u[j] / d
            for j in range(p):
                if P[j] == 1:
                    u[j] += alpha * (s[j] - u[j])
                    if u[j] <= tol:
                        u[j] = 0.0
                        P[j] = 0


@kernel
def ldp_into(A, h, count, work, x):
    """The least-distance program: ``x`` (r,) of minimum norm with ``A[i] x >= h[i]``
    for the first ``count`` rows of ``A`` (2n, r); True if feasible (then ``x`` is the
    solution), False if no ``x`` satisfies the rows (``x`` is then left at 0).

    ``r = 0``: feasible iff every ``h <= 0``; ``r = 1``: the interval in closed form;
    otherwise Lawson & Hanson's reduction to NNLS (*Solving Least Squares Problems*,
    ch. 23) on the rows scaled to unit length (the same constraints)."""
    r = x.shape[0]
    for a in range(r):
        x[a] = 0.0
    scale_tol = 1e-12
    if r == 0:
        for i in range(count):
            if h[i] > 1e-12 * (1.0 + abs(h[i])):
                return False
        return True
    if r == 1:
        lo = -np.inf
        hi = np.inf
        for i in range(count):
            g = A[i, 0]
            if abs(g) <= scale_tol:
                if h[i] > 1e-12 * (1.0 + abs(h[i])):
                    return False
            elif g > 0.0:
                lo = max(lo, h[i] / g)
            else:
                hi = min(hi, h[i] / g)
        if lo > hi:
            return False
        x[0] = min(max(0.0, lo), hi)
        return True
    E, f, res = work.E, work.f, work.res
    k = r + 1
    p = E.shape[1]
    for j in range(p):  # rows past count: zero columns, which never enter the passive set
        for i in range(k):
            E[i, j] = 0.0
    for j in range(count):
        nrm = h[j] * h[j]
        for a in range(r):
            nrm += A[j, a] * A[j, a]
        nrm = np.sqrt(nrm)
        if nrm > 0.0:
            for a in range(r):
                E[a, j] = A[j, a] / nrm
            E[r, j] = h[j] / nrm
    for i in range(k):
        f[i] = 0.0
    f[r] = 1.0
    _nnls(E, f, work, 10 * p + 10)
    u = work.u
    nr = 0.0
    for i in range(k):  # res = f - E u at the solution
        acc = f[i]
        for j in range(p):
            acc -= E[i, j] * u[j]
        res[i] = acc
        nr += acc * acc
    # infeasible: E u reaches f (|res| = 0); feasible: x = -rho[:r] / rho[r], rho = -res
    if nr <= 1e-20 or res[r] <= 1e-14:
        return False
    for a in range(r):
        x[a] = -res[a] / res[r]
    for i in range(count):  # near the boundary of feasibility NNLS may claim too much
        acc = -h[i]
        for a in range(r):
            acc += A[i, a] * x[a]
        if acc < -1e-10 * (1.0 + abs(h[i])):
            for a in range(r):
                x[a] = 0.0
            return False
    return True


@kernel
def _prepare(S, F, work):
    """``work.tau0`` := the minimum-norm solution, ``work.Z`` := the null basis; False if
    ``S`` is rank deficient (``work.tau0`` NaN)."""
    n, m = S.shape
    if not min_norm_into(S, F, work, work.tau0):
        return False
    return null_basis_into(S, work) == n - m


@kernel
def _combine(work, scale, target, dz, tau):
    """``tau = scale tau0 + Z (target + dz)`` (n,)."""
    Z = work.Z
    n, r = Z.shape
    for i in range(n):
        acc = scale * work.tau0[i]
        for a in range(r):
            acc += Z[i, a] * (target[a] + dz[a])
        tau[i] = acc


@kernel
def _box_rows(work, scale, target, limit, tau):
    """Rows ``A dz >= h`` of ``|scale tau0 + Z (target + dz)|_i <= limit_i`` for the
    motors with a finite limit (``tau`` is scratch); returns the row count."""
    Z, A, h, zero = work.Z, work.A, work.h, work.s
    n, r = Z.shape
    for a in range(r):
        zero[a] = 0.0
    _combine(work, scale, target, zero[:r], tau)
    c = 0
    for i in range(n):
        if np.isfinite(limit[i]):
            for a in range(r):
                A[c, a] = Z[i, a]
                A[c + 1, a] = -Z[i, a]
            h[c] = -limit[i] - tau[i]
            h[c + 1] = tau[i] - limit[i]
            c += 2
    return c


@kernel
def _within(work, scale, target, limit, tau):
    """Whether ``scale F`` has a distribution within ``limit``; if so it is in ``tau``:
    the one nearest ``target`` in the null coordinates."""
    rows = _box_rows(work, scale, target, limit, tau)
    if not ldp_into(work.A, work.h, rows, work, work.z):
        return False
    _combine(work, scale, target, work.z, tau)
    return True


@kernel
def limits_into(S, F, limit, target, work, tau):
    """The distribution of the task force ``F`` (m,) nearest the preload ``target`` (r,)
    [N m along ``work.Z``] with every ``|tau_i| <= limit_i`` (n,) [N m, ``inf``: none]:
    ``tau = tau0 + Z z``, ``z`` minimising ``|z - target|`` subject to the limits (the
    minimum-norm distribution within the limits for ``target = 0``). Returns
    :data:`FEASIBLE`; or :data:`INFEASIBLE` when no distribution of ``F`` is within the
    limits -- ``tau`` is then that of the largest fraction ``s F``, ``0 <= s < 1``, that
    is (the task force's direction kept, found by bisection to 1e-12), and
    ``S^T tau = s F``. Allocates nothing (``work``: :func:`distribution_work`)."""
    n = tau.shape[0]
    if not _prepare(S, F, work):
        for i in range(n):
            tau[i] = np.nan
        return INFEASIBLE
    if _within(work, 1.0, target, limit, tau):
        return FEASIBLE
    lo, hi = 0.0, 1.0  # tau = Z z within the limits always exists at s = 0
    for _ in range(60):
        if hi - lo <= 1e-12:
            break
        mid = 0.5 * (lo + hi)
        if _within(work, mid, target, limit, tau):
            lo = mid
        else:
            hi = mid
    if not _within(work, lo, target, limit, tau):  # pragma: no cover - s = 0 is feasible
        _combine(work, 0.0, target, work.z, tau)
    return INFEASIBLE


@kernel
def _inf_norm(work, scale, target, dz, tau):
    _combine(work, scale, target, dz, tau)
    t = 0.0
    for i in range(tau.shape[0]):
        t = max(t, abs(tau[i]))
    return t


@kernel
def minimax_into(S, F, target, work, tau):
    """The distribution of ``F`` (m,) of least ``max_i |tau_i|`` [N m] (the
    infinity-norm distribution); among several, the one nearest ``target`` (r,). ``r =
    1``: in closed form (the optimum is where two of the lines ``|tau0_i + z v_i|``
    cross); otherwise the least bound ``t`` with a distribution in ``[-t, t]^n`` by
    bisection (to 1e-12 relative) and that distribution. Returns :data:`FEASIBLE`
    (:data:`INFEASIBLE` with NaN if ``S`` is rank deficient)."""
    n, m = S.shape
    r = n - m
    if not _prepare(S, F, work):
        for i in range(n):
            tau[i] = np.nan
        return INFEASIBLE
    z = work.z
    lim = work.v
    if r == 0:
        _combine(work, 1.0, target, z, tau)
        return FEASIBLE
    best = np.inf
    if r == 1:
        Z, t0 = work.Z, work.tau0
        zbest = 0.0
        for i in range(n):
            for j in range(i, n):
                for sg in (1.0, -1.0):
                    # tau0_i + z v_i = sg (tau0_j + z v_j); i == j: the zero of line i
                    den = Z[i, 0] - sg * Z[j, 0]
                    if i == j:
                        den = Z[i, 0]
                        num = -t0[i]
                    else:
                        num = sg * t0[j] - t0[i]
                    if abs(den) <= 1e-300:
                        continue
                    zc = num / den - target[0]
                    z[0] = zc
                    v = _inf_norm(work, 1.0, target, z, tau)
                    if v < best or (v == best and abs(zc) < abs(zbest)):
                        best = v
                        zbest = zc
        z[0] = zbest
        _combine(work, 1.0, target, z, tau)
        return FEASIBLE
    for a in range(r):
        z[a] = 0.0
    hi = _inf_norm(work, 1.0, target, z, tau)
    lo = 0.0
    for _ in range(200):
        if hi - lo <= 1e-12 * hi:
            break
        mid = 0.5 * (lo + hi)
        for i in range(n):
            lim[i] = mid
        if _within(work, 1.0, target, lim, tau):
            hi = mid
        else:
            lo = mid
    for i in range(n):
        lim[i] = hi
    if not _within(work, 1.0, target, lim, tau):  # pragma: no cover - hi was feasible
        for a in range(r):
            z[a] = 0.0
        _combine(work, 1.0, target, z, tau)
    return FEASIBLE


@kernel
def flank_into(S, F, signs, margin, limit, target, work, tau):
    """The distribution of ``F`` (m,) nearest ``target`` (r,) in which every motor keeps
    its flank: ``signs_i tau_i >= margin_i`` (``signs`` of +-1, ``margin`` >= 0 [N m],
    both (n,)) and ``|tau_i| <= limit_i``. Returns :data:`FEASIBLE`; when no such
    distribution exists, ``tau`` is :func:`limits_into`'s and the status
    :data:`FLANK_LOST` (or :data:`INFEASIBLE` if the limits cannot be met either)."""
    n = tau.shape[0]
    if not _prepare(S, F, work):
        for i in range(n):
            tau[i] = np.nan
        return INFEASIBLE
    Z, A, h, zero = work.Z, work.A, work.h, work.s
    r = Z.shape[1]
    for a in range(r):
        zero[a] = 0.0
    _combine(work, 1.0, target, zero[:r], tau)
    c = 0
    for i in range(n):
        sg = signs[i]
        for a in range(r):
            A[c, a] = sg * Z[i, a]
        h[c] = margin[i] - sg * tau[i]
        c += 1
        if np.isfinite(limit[i]):
            for a in range(r):
                A[c, a] = -sg * Z[i, a]
            h[c] = sg * tau[i] - limit[i]
            c += 1
    if ldp_into(A, h, c, work, work.z):
        _combine(work, 1.0, target, work.z, tau)
        return FEASIBLE
    st = limits_into(S, F, limit, target, work, tau)
    return INFEASIBLE if st == INFEASIBLE else FLANK_LOST


def _work_for(S):
    S = np.ascontiguousarray(S, dtype=float)
    return S, distribution_work(S.shape[0], S.shape[1])


def _target(target, r):
    return np.zeros(r) if target is None else np.ascontiguousarray(target, dtype=float).reshape(r)


def _limit(limit, n):
    return np.ascontiguousarray(np.broadcast_to(np.asarray(limit, dtype=float), (n,)))


def distribute_limits(S, F, limit, preload=None):
    """:func:`limits_into` allocating: ``(tau (n,), feasible)`` for the task force ``F``
    (m,), ``limit`` a number or (n,) [N m], ``preload`` (n - m,) or None."""
    S, work = _work_for(S)
    n, m = S.shape
    tau = np.empty(n)
    st = limits_into(
        S,
        np.ascontiguousarray(F, dtype=float),
        _limit(limit, n),
        _target(preload, n - m),
        work,
        tau,
    )
    return tau, st == FEASIBLE


def distribute_minimax(S, F, preload=None):
    """:func:`minimax_into` allocating: ``tau`` (n,) of least ``max |tau_i|``."""
    S, work = _work_for(S)
    n, m = S.shape
    tau = np.empty(n)
    minimax_into(S, np.ascontiguousarray(F, dtype=float), _target(preload, n - m), work, tau)
    return tau


def distribute_flank(S, F, signs, margin, limit=np.inf, preload=None):
    """:func:`flank_into` allocating: ``(tau (n,), status)`` (:data:`FEASIBLE`,
    :data:`FLANK_LOST` or :data:`INFEASIBLE`)."""
    S, work = _work_for(S)
    n, m = S.shape
    tau = np.empty(n)
    st = flank_into(
        S,
        np.ascontiguousarray(F, dtype=float),
        _limit(signs, n),
        _limit(margin, n),
        _limit(limit, n),
        _target(preload, n - m),
        work,
        tau,
    )
    return tau, int(st)


def null_basis(S):
    """The orthonormal basis of ``null(S^T)`` (n, n - m) of :func:`null_basis_into`."""
    S, work = _work_for(S)
    if not _factor_gram(S, work.G):
        raise ValueError("S is rank deficient")
    null_basis_into(S, work)
    return work.Z.copy()


@kernel
def internal_torque_norm(S, tau, work):
    """``|N tau|`` [N m]: the norm of the part of ``tau`` (n,) in the null space of
    ``S^T`` (n, m), ``N = I - S (S^T S)^{-1} S^T`` (NaN if ``S`` is rank deficient).
    Uses ``work.y``, ``work.G``, ``work.v``, ``work.s``."""
    n, m = S.shape
    F = work.s[:m]
    for a in range(m):
        acc = 0.0
        for i in range(n):
            acc += S[i, a] * tau[i]
        F[a] = acc
    t_r = work.v
    if not min_norm_into(S, F, work, t_r):
        return np.nan
    acc = 0.0
    for i in range(n):
        d = tau[i] - t_r[i]
        acc += d * d
    return np.sqrt(acc)
