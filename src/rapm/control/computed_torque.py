"""Computed-torque control in task space (a baseline):

    tau = (S^T)^+ (Me (qe_d'' + Kv e' + Kp e) + Ce qe') + f_a,   e = qe_d - qe.

On an exact model with exact state this linearises the error dynamics to
``e'' + Kv e' + Kp e = 0``. Default gains give a natural frequency of 138 rad/s and
damping ratio 0.7 (about the bandwidth of the paper's APD gains with the estimated
inertia ``Me ~ 1.8 kg``).
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..dynamics.distribution import distribute_min_norm
from ..dynamics.friction import add_compensation
from ..dynamics.task import task_terms
from .base import LAW_COMPUTED_TORQUE, TaskSpacePD

DEFAULT_OMEGA = 138.0
DEFAULT_ZETA = 0.7


@kernel
def computed_torque(P, me, qe, dqe, dqa, qed, dqed, ddqed, dqad, Kp, Kv, fric_mode):
    """Computed-torque torques (n,) [N m]; ``fric_mode`` as in :func:`.apd.apd_torque`."""
    Me, Ce, S, _, _, _, _ = task_terms(P, me, qe, dqe)
    e0 = qed[0] - qe[0]
    e1 = qed[1] - qe[1]
    de0 = dqed[0] - dqe[0]
    de1 = dqed[1] - dqe[1]
    v = np.empty(2)
    for r in range(2):
        v[r] = ddqed[r] + Kv[r, 0] * de0 + Kv[r, 1] * de1 + Kp[r, 0] * e0 + Kp[r, 1] * e1
    tau_e = np.empty(2)
    for r in range(2):
        tau_e[r] = Me[r, 0] * v[0] + Me[r, 1] * v[1] + Ce[r, 0] * dqe[0] + Ce[r, 1] * dqe[1]
    tau = distribute_min_norm(S, tau_e)
    return add_compensation(P, tau, dqa, dqad, fric_mode)


class ComputedTorque(TaskSpacePD):
    """Task-space computed torque on encoder-only feedback."""

    name = "computed_torque"
    law_id = LAW_COMPUTED_TORQUE
    DEFAULT_KP = DEFAULT_OMEGA**2
    DEFAULT_KV = 2 * DEFAULT_ZETA * DEFAULT_OMEGA
    torque_kernel = staticmethod(computed_torque)
