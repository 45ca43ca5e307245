"""Dynamics of one open 2R chain, the mechanism cut at O (pure kernels).

Chain ``i``: active link of mass ``m1``, COM at ``c1`` from A_i, inertia ``I1`` about
its COM, plus the actuator inertia ``Jr`` reflected to the joint; passive link of mass
``m2``, COM at ``c2`` from B_i, inertia ``I2``. The plane is horizontal (no gravity);
the end-effector mass sits at O and is added in task space, not to any chain.

With ``J1 = I1 + m1 c1^2 + Jr + m2 l1^2``, ``J2 = I2 + m2 c2^2``, ``h = m2 l1 c2``:

* absolute angles ``theta = (qa, phi)``:
  ``M = [[J1, h cos(phi - qa)], [h cos(phi - qa), J2]]``,
  ``C = h sin(phi - qa) [[0, -phi'], [qa', 0]]``;
* relative angles ``theta_r = (qa, qb)``, ``qb = phi - qa`` (the textbook 2R arm):
  ``M = [[J1 + J2 + 2h cos qb, J2 + h cos qb], [J2 + h cos qb, J2]]``,
  ``C = h sin qb [[-qb', -(qa' + qb')], [qa', 0]]``.

Both ``C`` are built from the Christoffel symbols of their ``M``, so ``M' - 2C`` is
skew-symmetric; the dynamics is ``M theta'' + C theta' = [tau_a - f_a, 0]``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel
from ..model.derived import chain_inertia_constants


@inline_kernel
def open_chain_terms_cs(P, i, cd, sd, dqa_i, dphi_i):
    """The entries ``(M00, M01, M10, M11, C00, C01, C10, C11)`` of
    :func:`open_chain_absolute` from ``cd = cos(phi - qa)``, ``sd = sin(phi - qa)`` (no
    angles, no arrays: for the inner loops)."""
    J1, J2, h = chain_inertia_constants(P, i)
    return open_chain_core(J1, J2, h, cd, sd, dqa_i, dphi_i)


@inline_kernel
def open_chain_core(J1, J2, h, cd, sd, dqa_i, dphi_i):
    """The body of :func:`open_chain_terms_cs` from the constants ``(J1, J2, h)``."""
    hc = h * cd
    hs = h * sd
    return J1, hc, hc, J2, 0.0, -hs * dphi_i, hs * dqa_i, 0.0


@kernel
def open_chain_absolute_terms(P, i, qa_i, phi_i, dqa_i, dphi_i):
    """The entries ``(M00, M01, M10, M11, C00, C01, C10, C11)`` of
    :func:`open_chain_absolute` as scalars (no arrays: for the inner loops)."""
    d = phi_i - qa_i
    return open_chain_terms_cs(P, i, math.cos(d), math.sin(d), dqa_i, dphi_i)


@kernel
def open_chain_absolute(P, i, qa_i, phi_i, dqa_i, dphi_i):
    """``(M, C)`` (2, 2) of open chain ``i`` in absolute angles ``(qa, phi)``."""
    m00, m01, m10, m11, c00, c01, c10, c11 = open_chain_absolute_terms(
        P, i, qa_i, phi_i, dqa_i, dphi_i
    )
    M = np.empty((2, 2))
    M[0, 0] = m00
    M[0, 1] = m01
    M[1, 0] = m10
    M[1, 1] = m11
    C = np.empty((2, 2))
    C[0, 0] = c00
    C[0, 1] = c01
    C[1, 0] = c10
    C[1, 1] = c11
    return M, C


@kernel
def open_chain_relative(P, i, qa_i, qb_i, dqa_i, dqb_i):
    """``(M, C)`` (2, 2) of open chain ``i`` in relative angles ``(qa, qb = phi - qa)``."""
    J1, J2, h = chain_inertia_constants(P, i)
    hc = h * math.cos(qb_i)
    hs = h * math.sin(qb_i)
    M = np.empty((2, 2))
    M[0, 0] = J1 + J2 + 2.0 * hc
    M[0, 1] = J2 + hc
    M[1, 0] = J2 + hc
    M[1, 1] = J2
    C = np.empty((2, 2))
    C[0, 0] = -hs * dqb_i
    C[0, 1] = -hs * (dqa_i + dqb_i)
    C[1, 0] = hs * dqa_i
    C[1, 1] = 0.0
    return M, C
