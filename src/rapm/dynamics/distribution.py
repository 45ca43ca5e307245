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

import numpy as np

from .._jit import kernel, llvm_inline_kernel


@kernel
def _inv_2x2(a, b, c, d):
    det = a * d - b * c
    return d / det, -b / det, -c / det, a / det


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
    a = 0.0
    b = 0.0
    c = 0.0
    for i in range(n):
        a += S[i, 0] * S[i, 0]
        b += S[i, 0] * S[i, 1]
        c += S[i, 1] * S[i, 1]
    i00, i01, i10, i11 = _inv_2x2(a, b, b, c)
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
    a = 0.0
    b = 0.0
    c = 0.0
    for i in range(n):
        a += S[i, 0] * S[i, 0]
        b += S[i, 0] * S[i, 1]
        c += S[i, 1] * S[i, 1]
    i00, i01, i10, i11 = _inv_2x2(a, b, b, c)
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
