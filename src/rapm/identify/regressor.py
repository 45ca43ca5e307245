"""Regressors of the task-space balance of eq. (1), linear in friction and inertia.

With ``n > 2`` actuators the joint torques are not determined by the motion: eq. (1)
gives only the task-space balance (2 equations per sample)

    S^T tau_a - (Me ddqe + Ce dqe) = sum_i S_i^T (F_ci sgn(dqa_i) + F_vi dqa_i),

``S_i`` row ``i`` of ``S`` (as a column 2-vector ``S_i^T``). The friction regressor
``Yf`` (2, 2n) has the columns ``S_i^T sgn(dqa_i)`` (Coulomb) and ``S_i^T dqa_i``
(viscous). A null-space (internal, antagonistic) torque ``tau_0 = (I - S S^+) z`` has
``S^T tau_0 = 0`` and drops out: the regression sees only what the motion sees.

Inertia: ``Me ddqe + Ce dqe = Yi(qe, dqe, ddqe) pi``, linear in
``pi = [J1_1, J2_1, h_1, ..., J1_n, J2_n, h_n, me]`` (``(J1, J2, h)`` of
:mod:`rapm.dynamics.open_chain`). Per chain, with ``theta'' = G (ddqe - J' theta')``
and ``d = phi - qa``, ``M theta'' + C theta'`` is

    J1 [qa'', 0] + J2 [0, phi''] + h [cos d phi'' - sin d phi'^2, cos d qa'' + sin d qa'^2],

projected by ``G^T`` (``G = J^{-1}`` of the open chain); ``me`` contributes ``ddqe``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..mechanism.kernels.point import chain_inverse_jacobian, link_angle, task_model
from ..model.derived import chain_inertia_constants
from ..model.layout import L1, L2


@kernel
def regressor_rows(P, me, qe, dqe, ddqe, tau):
    """Regressor of every sample of a motion.

    Parameters: ``P`` (n, NCOL), ``me`` [kg], ``qe, dqe, ddqe`` (N, 2) [m, m/s, m/s^2],
    ``tau`` (N, n) [N m].

    Returns ``(y, Yf, Yi, S, dqa, bad)``: ``y`` (N, 2) = ``S^T tau - Me ddqe - Ce dqe``
    [N]; ``Yf`` (N, 2, 2n) the friction regressor; ``Yi`` (N, 2, 3n+1) the inertial
    regressor (``Yi @ pi = Me ddqe + Ce dqe``); ``S`` (N, n, 2); ``dqa`` (N, n)
    [rad/s]; ``bad`` the first sample outside the workspace or singular (-1 if none).
    """
    N = qe.shape[0]
    n = P.shape[0]
    y = np.zeros((N, 2))
    Yf = np.zeros((N, 2, 2 * n))
    Yi = np.zeros((N, 2, 3 * n + 1))
    Sall = np.zeros((N, n, 2))
    dqa = np.zeros((N, n))
    bad = -1
    for k in range(N):
        Me, Ce, S, _, qa, phi, w, b, sing = task_model(P, me, qe[k], dqe[k])
        if b >= 0 or sing >= 0:
            bad = k
            break
        for r in range(2):
            acc = 0.0
            for i in range(n):
                acc += S[i, r] * tau[k, i]
            acc -= Me[r, 0] * ddqe[k, 0] + Me[r, 1] * ddqe[k, 1]
            acc -= Ce[r, 0] * dqe[k, 0] + Ce[r, 1] * dqe[k, 1]
            y[k, r] = acc
        for i in range(n):
            v = w[i]
            sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            for r in range(2):
                Yf[k, r, i] = S[i, r] * sg
                Yf[k, r, n + i] = S[i, r] * v
                Sall[k, i, r] = S[i, r]
            dqa[k, i] = v
            # inertial columns of chain i
            G, _ = chain_inverse_jacobian(P, i, qa[i], phi[i])
            wa = G[0, 0] * dqe[k, 0] + G[0, 1] * dqe[k, 1]
            wp = G[1, 0] * dqe[k, 0] + G[1, 1] * dqe[k, 1]
            l1 = P[i, L1]
            l2 = P[i, L2]
            th = link_angle(P, i, qa[i])  # qa is the encoder reading
            # ddqe - J' theta'
            ax = ddqe[k, 0] + l1 * math.cos(th) * wa * wa + l2 * math.cos(phi[i]) * wp * wp
            ay = ddqe[k, 1] + l1 * math.sin(th) * wa * wa + l2 * math.sin(phi[i]) * wp * wp
            dda = G[0, 0] * ax + G[0, 1] * ay
            ddp = G[1, 0] * ax + G[1, 1] * ay
            cd = math.cos(phi[i] - th)
            sd = math.sin(phi[i] - th)
            h0 = cd * ddp - sd * wp * wp
            h1 = cd * dda + sd * wa * wa
            for r in range(2):
                Yi[k, r, 3 * i] = G[0, r] * dda
                Yi[k, r, 3 * i + 1] = G[1, r] * ddp
                Yi[k, r, 3 * i + 2] = G[0, r] * h0 + G[1, r] * h1
        Yi[k, 0, 3 * n] = ddqe[k, 0]
        Yi[k, 1, 3 * n] = ddqe[k, 1]
    return y, Yf, Yi, Sall, dqa, bad


def whitening(S: np.ndarray) -> np.ndarray:
    """``W_k = (S_k^T S_k)^{-1/2}`` (N, 2, 2) for ``S`` (N, n, 2).

    If the joint torques carry independent noise of equal variance ``s^2``, the
    task-space equation error ``S^T e`` has covariance ``s^2 S^T S``; ``W S^T e`` has
    ``s^2 I``: the weighted residual is the joint-torque error projected on the range
    of ``S``, in N m.
    """
    StS = np.einsum("kia,kib->kab", S, S)
    ev, V = np.linalg.eigh(StS)
    return np.einsum("kab,kb,kcb->kac", V, 1.0 / np.sqrt(ev), V)


def friction_names(n: int) -> list[str]:
    """Names of the friction unknowns, in regressor order."""
    return [f"coulomb{i + 1}" for i in range(n)] + [f"viscous{i + 1}" for i in range(n)]


def inertial_names(n: int) -> list[str]:
    """Names of the inertial unknowns ``pi``, in regressor order."""
    out = []
    for i in range(n):
        out += [f"J1_{i + 1}", f"J2_{i + 1}", f"h_{i + 1}"]
    return [*out, "me"]


def inertial_vector(P: np.ndarray, me: float) -> np.ndarray:
    """``pi = [J1_1, J2_1, h_1, ..., me]`` of a packed parameter array."""
    out = []
    for i in range(P.shape[0]):
        out += list(chain_inertia_constants(P, i))
    return np.array([*out, me], dtype=float)
