"""Per-chain constants derived from the packed parameters, for the plant's inner loop.

:func:`chain_constants` turns ``P`` (n, NCOL) into ``K`` (n, KCOL): the quantities the
forward dynamics would otherwise recompute from ``P`` at every evaluation (reach
bounds, reciprocals, the open-chain inertia constants, friction differences). The
kernels read them through the same scalar cores as from ``P``
(:func:`rapm.kinematics.chain.chain_directions_k`, ...), computed by the same
operations, so both give the same numbers bit for bit; ``K`` is built once per call
of :func:`rapm.simulation.integrators.rk4_advance` (40 evaluations per sample).
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel, kernel
from .layout import AX, AY, C1, C2, FC, FS, FV, I1, I2, JR, L1, L2, M1, M2, MODE, VS

KAX = 0  # x of A_i [m]
KAY = 1  # y of A_i [m]
KL1 = 2  # l1 [m]
KL2 = 3  # l2 [m]
KSUM = 4  # l1 + l2 [m]
KDIFF = 5  # |l1 - l2| [m]
KH1 = 6  # 0.5 / l1 [1/m]
KIL2 = 7  # 1 / l2 [1/m]
KMODE = 8  # working mode +-1
KJ1 = 9  # J1 [kg m^2] (chain_inertia_constants)
KJ2 = 10  # J2 [kg m^2]
KH = 11  # h [kg m^2]
KFC = 12  # Coulomb friction [N m]
KFV = 13  # viscous friction [N m s/rad]
KDFS = 14  # F_s - F_c [N m]
KIVS = 15  # 1 / v_s [s/rad], 0 without Stribeck effect
KCOL = 16


@inline_kernel
def chain_inertia_constants(P, i):
    """``(J1, J2, h)`` of chain ``i`` [kg m^2]: ``J1 = I1 + m1 c1^2 + Jr + m2 l1^2``,
    ``J2 = I2 + m2 c2^2``, ``h = m2 l1 c2`` (rapm.dynamics.open_chain). The one place
    they are computed."""
    l1 = P[i, L1]
    c1 = P[i, C1]
    c2 = P[i, C2]
    J1 = P[i, I1] + P[i, M1] * (c1 * c1) + P[i, JR] + P[i, M2] * l1 * l1
    J2 = P[i, I2] + P[i, M2] * (c2 * c2)
    h = P[i, M2] * l1 * P[i, C2]
    return J1, J2, h


@inline_kernel
def friction_constants(P, i):
    """``(F_c, F_v, F_s - F_c, 1 / v_s)`` of joint ``i`` (``1 / v_s = 0``: no Stribeck
    effect), the form :func:`rapm.dynamics.friction.friction_core` reads. The one place
    they are computed."""
    ivs = 1.0 / P[i, VS] if P[i, VS] > 0.0 else 0.0
    return P[i, FC], P[i, FV], P[i, FS] - P[i, FC], ivs


@kernel
def chain_constants(P):
    """``K`` (n, KCOL) from ``P`` (n, NCOL) (see the module docstring)."""
    n = P.shape[0]
    K = np.empty((n, KCOL))
    for i in range(n):
        l1 = P[i, L1]
        l2 = P[i, L2]
        K[i, KAX] = P[i, AX]
        K[i, KAY] = P[i, AY]
        K[i, KL1] = l1
        K[i, KL2] = l2
        K[i, KSUM] = l1 + l2
        K[i, KDIFF] = abs(l1 - l2)
        K[i, KH1] = 0.5 / l1
        K[i, KIL2] = 1.0 / l2
        K[i, KMODE] = P[i, MODE]
        K[i, KJ1], K[i, KJ2], K[i, KH] = chain_inertia_constants(P, i)
        K[i, KFC], K[i, KFV], K[i, KDFS], K[i, KIVS] = friction_constants(P, i)
    return K
