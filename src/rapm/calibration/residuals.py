"""Residuals of the calibration and their Jacobians (pure functions on arrays).

Encoder data: for each pose ``k`` the least-squares FK ``qe_k`` of the readings
``qa_k`` under ``theta`` leaves the inconsistency ``r_k = qa_k - IK_theta(qe_k)``
(n,), which is zero for every pose only if ``theta`` is the machine's geometry (up to
the gauge). Eliminating the pose (variable projection, Kaufman's approximation) gives
the identification Jacobian

    d r_k / d theta = -(I - S_k S_k^+) D_k,     D_k = d IK_theta(qe_k) / d theta,

exact at a consistent point, and with the exact gradient ``J^T r`` everywhere (since
``S_k^T r_k = 0`` at the FK optimum). External points: ``qe_k - p_k`` with
``d qe_k / d theta = -S_k^+ D_k``. ``D_k`` is block diagonal (chain ``i``'s reading
depends on chain ``i``'s five parameters only), formulas in :mod:`.geometry`.
"""

from __future__ import annotations

import numpy as np

from ..mechanism.kernels.point import forward_kinematics
from ..model.layout import AX, AY, L1, L2, MODE
from .geometry import NPAR


def solve_poses(P: np.ndarray, qa: np.ndarray, guess: np.ndarray | None = None):
    """Least-squares FK of every row of ``qa`` (N, n) [rad] under ``P``.

    ``guess`` (N, 2) [m] warm-starts each pose (else each starts from the previous
    pose's solution, the first from the circle intersection). Returns ``(qe (N, 2),
    r (N, n), status (N,))``, status as :func:`rapm.kinematics.parallel.forward_kinematics`.
    """
    N = qa.shape[0]
    qe = np.empty((N, 2))
    r = np.empty_like(qa)
    status = np.empty(N, dtype=int)
    prev = np.zeros(2)
    have = False
    for k in range(N):
        if guess is not None:
            g, use = guess[k], True
        else:
            g, use = prev, have
        x, res, _, st = forward_kinematics(P, qa[k], g, use, 1e-14, 50)
        if st != 0 and use:  # a poor warm start: try the cold one
            x, res, _, st = forward_kinematics(P, qa[k], g, False, 1e-14, 50)
        qe[k], r[k], status[k] = x, res, st
        if st == 0:
            prev, have = x, True
    return qe, r, status


def chain_angles(P: np.ndarray, qe: np.ndarray):
    """Per pose and chain the link angle's and passive angle's cosines and sines and
    ``sin, cos(phi - t)``, vectorised: six (N, n) arrays (NaN outside the reach)."""
    x = qe[:, 0:1]
    y = qe[:, 1:2]
    ax, ay, l1, l2, mode = P[:, AX], P[:, AY], P[:, L1], P[:, L2], P[:, MODE]
    dx = x - ax
    dy = y - ay
    d2 = dx * dx + dy * dy
    k = (l1 * l1 + d2 - l2 * l2) / (2.0 * l1)
    with np.errstate(invalid="ignore"):
        h = mode * np.sqrt(d2 - k * k)
    ca = (dx * k - dy * h) / d2
    sa = (dy * k + dx * h) / d2
    cp = (dx - l1 * ca) / l2
    sp = (dy - l1 * sa) / l2
    return ca, sa, cp, sp, sp * ca - cp * sa, cp * ca + sp * sa


def derivatives(P: np.ndarray, qe: np.ndarray):
    """``S`` (N, n, 2) [rad/m] and the per-chain blocks ``d`` (N, n, 5) of
    ``D_k = d IK / d theta`` at the poses ``qe`` (N, 2)."""
    _, _, cp, sp, sd, cd = chain_angles(P, qe)
    l1s = P[:, L1] * sd
    S = np.stack([cp / l1s, sp / l1s], axis=2)
    d = np.stack([-cp / l1s, -sp / l1s, -cd / l1s, -1.0 / l1s, np.ones_like(sd)], axis=2)
    return S, d


def block_diagonal(d: np.ndarray) -> np.ndarray:
    """The full ``D`` (N, n, 5n) from its blocks ``d`` (N, n, 5)."""
    N, n, _ = d.shape
    D = np.zeros((N, n, n * NPAR))
    for i in range(n):
        D[:, i, i * NPAR : (i + 1) * NPAR] = d[:, i, :]
    return D


def pinv_rows(S: np.ndarray) -> np.ndarray:
    """``S^+ = (S^T S)^{-1} S^T`` (N, 2, n) for ``S`` (N, n, 2)."""
    StS = np.einsum("kia,kib->kab", S, S)
    return np.linalg.solve(StS, np.transpose(S, (0, 2, 1)))


def inconsistency_jacobian(S: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``-(I - S S^+) D`` (N, n, p)."""
    Sp = pinv_rows(S)
    return -(D - np.einsum("kia,kap->kip", S, np.einsum("kaj,kjp->kap", Sp, D)))


def point_jacobian(S: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``d qe / d theta = -S^+ D`` (N, 2, p)."""
    return -np.einsum("kaj,kjp->kap", pinv_rows(S), D)
