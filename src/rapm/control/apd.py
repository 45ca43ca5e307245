"""The augmented PD controller (APD), the paper's eq. (24):

    tau = (S^T)^+ (Me qe_d'' + Ce qe_d' + Kp e + Kv e') + f_a,   e = qe_d - qe,

with ``Me, Ce, S`` evaluated at the estimated state and ``(S^T)^+ = S (S^T S)^{-1}``
the minimum-norm distribution. Paper gains: ``Kp = diag(35000)``, ``Kv = diag(300)``.
Friction is compensated in joint space, at the measured joint rates by default
(``friction_velocity="measured"``, as eq. (24) is printed) or at the desired ones.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..dynamics.distribution import distribute_min_norm
from ..dynamics.friction import add_compensation
from ..dynamics.task import task_terms
from .base import LAW_APD, TaskSpacePD


@kernel
def apd_torque(P, me, qe, dqe, dqa, qed, dqed, ddqed, dqad, Kp, Kv, fric_mode):
    """APD torques (n,) [N m]; ``fric_mode`` 0 measured, 1 desired, 2 no compensation."""
    Me, Ce, S, _, _, _, _ = task_terms(P, me, qe, dqe)
    e0 = qed[0] - qe[0]
    e1 = qed[1] - qe[1]
    de0 = dqed[0] - dqe[0]
    de1 = dqed[1] - dqe[1]
    tau_e = np.empty(2)
    for r in range(2):
        tau_e[r] = (
            Me[r, 0] * ddqed[0]
            + Me[r, 1] * ddqed[1]
            + Ce[r, 0] * dqed[0]
            + Ce[r, 1] * dqed[1]
            + Kp[r, 0] * e0
            + Kp[r, 1] * e1
            + Kv[r, 0] * de0
            + Kv[r, 1] * de1
        )
    tau = distribute_min_norm(S, tau_e)
    return add_compensation(P, tau, dqa, dqad, fric_mode)


class APD(TaskSpacePD):
    """Augmented PD (eq. 24) on encoder-only feedback; paper gains by default."""

    name = "apd"
    law_id = LAW_APD
    DEFAULT_KP = 35000.0
    DEFAULT_KV = 300.0
    torque_kernel = staticmethod(apd_torque)
