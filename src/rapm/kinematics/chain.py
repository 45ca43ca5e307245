"""Closed-form kinematics of one RR chain, and of all chains at once (pure kernels).

Chain ``i`` (row ``i`` of the packed parameters ``P``, see :mod:`rapm.model.layout`):
base joint ``A_i``, active link of length ``l1`` at absolute angle ``qa_i``, passive
link of length ``l2`` at absolute angle ``phi_i``; the tip is

    O = A_i + l1 [cos qa_i, sin qa_i] + l2 [cos phi_i, sin phi_i].

Inverse kinematics in closed form, with the working mode ``w_i = +-1``:

    qa_i = atan2(y - y_Ai, x - x_Ai) + w_i acos((l1^2 + d_i^2 - l2^2) / (2 l1 d_i)),
    d_i = |O - A_i|,

and ``phi_i`` is the direction ``B_i -> O``. The kernels compute the cosines and sines
of these angles algebraically (:func:`chain_directions`: rotate ``(O - A_i) / d_i`` by
the triangle's angle), so the dynamics need no transcendental call; the angles
themselves are one ``atan2`` each. The chain is singular where its links
are aligned, ``sin(phi_i - theta_i) = 0`` (the boundary of its reach).

Encoder offsets: every ``qa`` a kernel takes or returns is the encoder reading
``qa_i = theta_i + o_i`` (``o_i = P[i, OFF]``, :mod:`rapm.model.layout`), wrapped to
(-pi, pi]; ``theta_i`` is the link's absolute angle, the one the geometry above
uses (:func:`link_angle`, :func:`encoder_reading`). ``phi_i`` is always the passive
link's absolute angle (no encoder).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel
from ..model.derived import KAX, KAY, KDIFF, KH1, KIL2, KL1, KL2, KMODE, KSUM
from ..model.layout import AX, AY, L1, L2, MODE, OFF

#: |sin(phi - qa)| below which a chain is treated as exactly singular.
SINGULAR_SIN = 1e-9


@kernel
def wrap_angle(a):
    """Wrap an angle [rad] to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@inline_kernel
def link_angle(P, i, qa_i):
    """The active link's absolute angle ``theta_i = qa_i - o_i`` [rad] of the encoder
    reading ``qa_i`` (not wrapped)."""
    return qa_i - P[i, OFF]


@inline_kernel
def encoder_reading(P, i, theta_i):
    """The encoder reading ``wrap(theta_i + o_i)`` [rad] of the link angle ``theta_i``
    in (-pi, pi] (``theta_i`` itself when the offset is 0)."""
    o = P[i, OFF]
    if o == 0.0:
        return theta_i
    a = theta_i + o
    return math.atan2(math.sin(a), math.cos(a))


@inline_kernel
def chain_directions(P, i, x, y):
    """Direction cosines of chain ``i`` with its tip at ``O = (x, y)``, without angles.

    With ``d = |O - A_i|``, ``u = (O - A_i) / d`` and the triangle's angle ``g`` at
    ``A_i``, ``cos g = (l1^2 + d^2 - l2^2) / (2 l1 d)``, ``sin g = w_i sqrt(1 - cos^2 g)``:
    ``[cos qa, sin qa] = rotate(u, g)``, ``B = A + l1 [cos qa, sin qa]``,
    ``[cos phi, sin phi] = (O - B) / l2``, and ``sin(phi - qa)``, ``cos(phi - qa)`` by
    the product formulas. Written with ``k = d cos g`` and ``h = d sin g`` so that the
    rotation needs one ``sqrt`` and one reciprocal, and no transcendental call.

    Returns ``(ok, cos qa, sin qa, cos phi, sin phi, sin(phi - qa), cos(phi - qa))``;
    ``ok`` is False (and the rest NaN) when the chain cannot reach ``O``.
    """
    l1 = P[i, L1]
    l2 = P[i, L2]
    return _directions(
        P[i, AX], P[i, AY], l1, l2, l1 + l2, abs(l1 - l2), 0.5 / l1, 1.0 / l2, P[i, MODE], x, y
    )


@inline_kernel
def chain_directions_k(K, i, x, y):
    """:func:`chain_directions` from the derived constants ``K`` of
    :func:`rapm.model.derived.chain_constants` (the same numbers)."""
    return _directions(
        K[i, KAX],
        K[i, KAY],
        K[i, KL1],
        K[i, KL2],
        K[i, KSUM],
        K[i, KDIFF],
        K[i, KH1],
        K[i, KIL2],
        K[i, KMODE],
        x,
        y,
    )


@inline_kernel
def _directions(ax, ay, l1, l2, lsum, ldiff, h1, il2, mode, x, y):
    """The body of :func:`chain_directions` on scalars (``lsum = l1 + l2``, ``ldiff =
    |l1 - l2|``, ``h1 = 0.5 / l1``, ``il2 = 1 / l2``)."""
    dx = x - ax
    dy = y - ay
    d2 = dx * dx + dy * dy
    d = math.sqrt(d2)
    if d > lsum or d < ldiff or d == 0.0:
        nan = np.nan
        return False, nan, nan, nan, nan, nan, nan
    k = (l1 * l1 + d2 - l2 * l2) * h1  # d cos g
    h = mode * math.sqrt(max(d2 - k * k, 0.0))  # d sin g
    inv = 1.0 / d2
    ca = (dx * k - dy * h) * inv
    sa = (dy * k + dx * h) * inv
    cp = (dx - l1 * ca) * il2
    sp = (dy - l1 * sa) * il2
    return True, ca, sa, cp, sp, sp * ca - cp * sa, cp * ca + sp * sa


@kernel
def inverse_kinematics(P, qe):
    """Active and passive angles of every chain at the task point ``qe``.

    Parameters: ``P`` (n, NCOL) packed parameters; ``qe`` (2,) [m].
    Returns ``(qa, phi, bad)``: ``qa`` (n,) the encoder readings and ``phi`` (n,) the
    passive links' absolute angles [rad], both in (-pi, pi], and ``bad`` = index of
    the first chain that cannot reach ``qe`` (``-1`` when all can; then ``qa, phi``
    of the bad and later chains are NaN). The angles are ``atan2`` of
    :func:`chain_directions` (the dynamics use the directions only).
    """
    n = P.shape[0]
    qa = np.full(n, np.nan)
    phi = np.full(n, np.nan)
    bad = -1
    for i in range(n):
        ok, ca, sa, cp, sp, _, _ = chain_directions(P, i, qe[0], qe[1])
        if not ok:
            bad = i
            break
        qa[i] = encoder_reading(P, i, math.atan2(sa, ca))
        phi[i] = math.atan2(sp, cp)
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
    """Tip position O (2,) [m] of open chain ``i`` at the encoder reading ``qa_i`` and
    the passive link's absolute angle ``phi_i``."""
    th = link_angle(P, i, qa_i)
    out = np.empty(2)
    out[0] = P[i, AX] + P[i, L1] * math.cos(th) + P[i, L2] * math.cos(phi_i)
    out[1] = P[i, AY] + P[i, L1] * math.sin(th) + P[i, L2] * math.sin(phi_i)
    return out


@kernel
def elbow_points(P, qa):
    """Elbow points B_i (n, 2) [m] for the encoder readings ``qa`` (n,)."""
    n = P.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        th = link_angle(P, i, qa[i])
        out[i, 0] = P[i, AX] + P[i, L1] * math.cos(th)
        out[i, 1] = P[i, AY] + P[i, L1] * math.sin(th)
    return out


@kernel
def transmission(P, qa, phi):
    """Per chain ``|sin(phi_i - theta_i)|`` in [0, 1] (``theta_i`` the link angle of
    the encoder reading ``qa_i``): 1 with the links at right angles, 0 at the chain's
    singularity (links aligned)."""
    n = qa.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = abs(math.sin(phi[i] - link_angle(P, i, qa[i])))
    return out
