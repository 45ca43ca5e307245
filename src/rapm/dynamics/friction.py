"""Friction of the active joints: Coulomb + viscous, with an optional Stribeck peak.

    f_ai = g_i(dqa_i) sgn(dqa_i) + F_vi dqa_i                          [N m]
    g_i(v) = F_ci + (F_si - F_ci) exp(-(v / v_si)^2)   (g_i = F_ci when v_si = 0)

``sgn`` is the sign function when ``smoothing = 0`` (the model the controllers
compensate with), and the *tanh smoothing* ``tanh(dqa_i / smoothing)`` when
``smoothing > 0`` [rad/s]; the smooth form keeps the right-hand side of the
equations of motion Lipschitz for fixed-step integration. ``F_c, F_v, F_s, v_s`` are
the columns ``FC, FV, FS, VS`` of the packed parameters.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..model.layout import FC, FS, FV, VS


@kernel
def friction(P, dqa, smoothing):
    """Active-joint friction torques (n,) [N m] at the joint rates ``dqa`` (n,) [rad/s]."""
    n = P.shape[0]
    out = np.empty(n)
    for i in range(n):
        v = dqa[i]
        if smoothing > 0.0:
            sg = math.tanh(v / smoothing)
        elif v > 0.0:
            sg = 1.0
        elif v < 0.0:
            sg = -1.0
        else:
            sg = 0.0
        g = P[i, FC]
        if P[i, VS] > 0.0:
            r = v / P[i, VS]
            g += (P[i, FS] - P[i, FC]) * math.exp(-r * r)
        out[i] = g * sg + P[i, FV] * v
    return out
