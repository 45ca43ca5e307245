"""Closed-form kinematics of one RR chain, and of all chains at once (pure kernels).

Chain ``i`` (row ``i`` of the packed parameters ``P``, see :mod:`rapm.model.layout`):
base joint ``A_i``, active link of length ``l1`` at absolute angle ``qa_i``, passive
link of length ``l2`` at absolute angle ``phi_i``; the tip is

    O = A_i + l1 [cos qa_i, sin qa_i] + l2 [cos phi_i, sin phi_i].

Inverse kinematics in closed form, with the working mode ``w_i = +-1``:

    qa_i = atan2(y - y_Ai, x - x_Ai) + w_i acos((l1^2 + d_i^2 - l2^2) / (2 l1 d_i)),
    d_i = |O - A_i|,

and ``phi_i`` is the direction ``B_i -> O``. The chain is singular where its links
are aligned, ``sin(phi_i - qa_i) = 0`` (the boundary of its reach).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..model.layout import AX, AY, L1, L2, MODE

#: |sin(phi - qa)| below which a chain is treated as exactly singular.
SINGULAR_SIN = 1e-9


@kernel
def wrap_angle(a):
    """Wrap an angle [rad] to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@kernel
def inverse_kinematics(P, qe):
    """Active and passive angles of every chain at the task point ``qe``.

    Parameters: ``P`` (n, NCOL) packed parameters; ``qe`` (2,) [m].
    Returns ``(qa, phi, bad)``: ``qa`` (n,) and ``phi`` (n,) absolute angles [rad] and
    ``bad`` = index of the first chain that cannot reach ``qe`` (``-1`` when all can;
    then ``qa, phi`` of the bad and later chains are NaN).
    """
    n = P.shape[0]
    qa = np.full(n, np.nan)
    phi = np.full(n, np.nan)
    bad = -1
    for i in range(n):
        dx = qe[0] - P[i, AX]
        dy = qe[1] - P[i, AY]
        d = math.sqrt(dx * dx + dy * dy)
        l1 = P[i, L1]
        l2 = P[i, L2]
        if d > l1 + l2 or d < abs(l1 - l2) or d == 0.0:
            bad = i
            break
        c = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
        c = min(1.0, max(-1.0, c))
        a = math.atan2(dy, dx) + P[i, MODE] * math.acos(c)
        qa[i] = wrap_angle(a)
        bx = P[i, AX] + l1 * math.cos(a)
        by = P[i, AY] + l1 * math.sin(a)
        phi[i] = math.atan2(qe[1] - by, qe[0] - bx)
    return qa, phi, bad


@kernel
def reach_margin(P, qe):
    """Per chain, the distance [m] from ``qe`` to the boundary of that chain's reach.

    Positive inside the annulus ``|l1 - l2| < |O - A_i| < l1 + l2``, negative outside.
    """
    n = P.shape[0]
    out = np.empty(n)
    for i in range(n):
        d = math.hypot(qe[0] - P[i, AX], qe[1] - P[i, AY])
        out[i] = min(P[i, L1] + P[i, L2] - d, d - abs(P[i, L1] - P[i, L2]))
    return out


@kernel
def chain_tip(P, i, qa_i, phi_i):
    """Tip position O (2,) [m] of open chain ``i`` at absolute angles ``(qa_i, phi_i)``."""
    out = np.empty(2)
    out[0] = P[i, AX] + P[i, L1] * math.cos(qa_i) + P[i, L2] * math.cos(phi_i)
    out[1] = P[i, AY] + P[i, L1] * math.sin(qa_i) + P[i, L2] * math.sin(phi_i)
    return out


@kernel
def elbow_points(P, qa):
    """Elbow points B_i (n, 2) [m] for the active angles ``qa`` (n,)."""
    n = P.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        out[i, 0] = P[i, AX] + P[i, L1] * math.cos(qa[i])
        out[i, 1] = P[i, AY] + P[i, L1] * math.sin(qa[i])
    return out


@kernel
def transmission(qa, phi):
    """Per chain ``|sin(phi_i - qa_i)|`` in [0, 1]: 1 with the links at right angles,
    0 at the chain's singularity (links aligned)."""
    n = qa.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = abs(math.sin(phi[i] - qa[i]))
    return out
