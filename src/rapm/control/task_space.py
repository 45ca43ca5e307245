"""Task-space kernels for laws written for any task dimension ``m`` and chain count ``n``.

The model kernels return the point machine's ``Me, Ce`` (m = 2) as scalars
(:func:`rapm.dynamics.task.task_terms_into`); the laws of this package that are written
for any ``m = S.shape[1]`` read them as (m, m) arrays through :func:`task_matrices_into`
and distribute a task force ``tau_e`` (m,) [N] over the ``n`` actuators with
:func:`distribute_into`, a Cholesky solve of ``S^T S`` of any size. Everything writes
into caller-owned scratch (:class:`TaskScratch`); nothing allocates.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.point import task_terms_into
from .params import TASK_DIM


class TaskScratch(NamedTuple):
    """Scratch of one law step (overwritten every step, holds nothing between steps)."""

    Me: np.ndarray  # (m, m) [kg]
    Ce: np.ndarray  # (m, m) [kg/s]
    A: np.ndarray  # (m, m) S^T S, then its Cholesky factor
    y: np.ndarray  # (m,)
    tau_e: np.ndarray  # (m,) [N] the task force to distribute


def task_dim(model) -> int:
    """The task dimension ``m`` of ``model`` (its ``m`` if it has one; the point
    machines of today's model layer: 2)."""
    return int(getattr(model, "m", TASK_DIM))


def task_scratch(m: int) -> TaskScratch:
    """Fresh :class:`TaskScratch` for ``m`` task coordinates."""
    return TaskScratch(
        np.zeros((m, m)), np.zeros((m, m)), np.zeros((m, m)), np.zeros(m), np.zeros(m)
    )


@inline_kernel
def task_matrices_into(model, qe, dqe, Me, Ce):
    """``Me`` (m, m) [kg] and ``Ce`` (m, m) [kg/s] at ``(qe, dqe)`` into the buffers,
    ``S`` (n, m) [rad/m] into ``model.S``; returns ``(bad, singular)`` (-1 if none) of
    :func:`~rapm.dynamics.task.task_terms_into`. The model layer is the point machine's
    (m = 2)."""
    m00, m01, m10, m11, c00, c01, c10, c11, bad, sing = task_terms_into(
        model.P, model.me, qe, dqe, model.S
    )
    Me[0, 0] = m00
    Me[0, 1] = m01
    Me[1, 0] = m10
    Me[1, 1] = m11
    Ce[0, 0] = c00
    Ce[0, 1] = c01
    Ce[1, 0] = c10
    Ce[1, 1] = c11
    return bad, sing


@kernel
def neighbour_differences_inplace(e):
    """``e_i <- e_i - e_{i+1}`` (n,), cyclic (``e_n <- e_n - e_1``): the chain-to-chain
    differences of the coordination laws (eq. 6), point and platform."""
    n = e.shape[0]
    e0 = e[0]
    for i in range(n - 1):
        e[i] = e[i] - e[i + 1]
    e[n - 1] = e[n - 1] - e0


@inline_kernel
def record_signals(sig, u, v):
    """A law's two task-space signals into ``sig``: ``u`` (m,) then ``v`` (m,)."""
    m = u.shape[0]
    for a in range(m):
        sig[a] = u[a]
        sig[m + a] = v[a]


@inline_kernel
def sliding_variables_into(L, ref, est, s, vr, ar):
    """The sliding variable ``s = e' + L e`` (m,) [m/s] of the task error ``e = qe_d -
    qe``, the reference rate ``vr = qe_d' + L e`` [m/s] and acceleration ``ar = qe_d'' +
    L e'`` [m/s^2] into the buffers, ``L`` (m, m) [1/s] (the surface of the sliding-mode
    and the adaptive laws, Slotine and Li)."""
    m = s.shape[0]
    for a in range(m):
        le = 0.0
        lde = 0.0
        for b in range(m):
            le += L[a, b] * (ref.qe[b] - est.qe[b])
            lde += L[a, b] * (ref.dqe[b] - est.dqe[b])
        s[a] = ref.dqe[a] - est.dqe[a] + le
        vr[a] = ref.dqe[a] + le
        ar[a] = ref.ddqe[a] + lde


@inline_kernel
def distribute_into(S, tau_e, A, y, tau):
    """``tau = (S^T)^+ tau_e = S (S^T S)^{-1} tau_e`` (n,) [N m], the minimum-norm
    torques giving the task force ``tau_e`` (m,) [N], for any ``m = S.shape[1]``: the
    Cholesky factor of ``S^T S`` in ``A`` (m, m), ``y`` (m,) scratch. NaN torques if
    ``S^T S`` is not positive definite (a singular ``S``)."""
    n, m = S.shape
    for a in range(m):
        for b in range(a + 1):
            acc = 0.0
            for i in range(n):
                acc += S[i, a] * S[i, b]
            A[a, b] = acc
    for a in range(m):  # Cholesky, lower triangle: A = L L^T
        for b in range(a + 1):
            acc = A[a, b]
            for c in range(b):
                acc -= A[a, c] * A[b, c]
            if a == b:
                A[a, a] = math.sqrt(acc) if acc > 0.0 else np.nan
            else:
                A[a, b] = acc / A[b, b]
    for a in range(m):  # L z = tau_e
        acc = tau_e[a]
        for c in range(a):
            acc -= A[a, c] * y[c]
        y[a] = acc / A[a, a]
    for a in range(m - 1, -1, -1):  # L^T y = z
        acc = y[a]
        for c in range(a + 1, m):
            acc -= A[c, a] * y[c]
        y[a] = acc / A[a, a]
    for i in range(n):
        acc = 0.0
        for a in range(m):
            acc += S[i, a] * y[a]
        tau[i] = acc
