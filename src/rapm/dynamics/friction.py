"""Friction of the active joints: Coulomb plus viscous (pure kernel).

    f_ai = F_ci sgn(dqa_i) + F_vi dqa_i            [N m]

``sgn`` is the sign function when ``smoothing = 0`` (the model the controllers
compensate with), and the *tanh smoothing* ``tanh(dqa_i / smoothing)`` when
``smoothing > 0`` [rad/s]; the smooth form keeps the right-hand side of the
equations of motion Lipschitz for fixed-step integration.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..model.layout import FC, FV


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
        out[i] = P[i, FC] * sg + P[i, FV] * v
    return out
