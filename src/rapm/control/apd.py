"""The augmented PD controller (APD), the paper's eq. (24):

    tau = (S^T)^+ (Me qe_d'' + Ce qe_d' + Kp e + Kv e') + f_a,   e = qe_d - qe,

with ``Me, Ce, S`` evaluated at the estimated state and ``(S^T)^+ = S (S^T S)^{-1}``
the minimum-norm distribution. Paper gains: ``Kp = diag(35000)``, ``Kv = diag(300)``.
Friction is compensated in joint space, at the measured joint rates by default
(``friction_velocity="measured"``, as eq. (24) is printed) or at the desired ones.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel
from ..dynamics.distribution import distribute_min_norm
from ..dynamics.friction import add_compensation
from ..dynamics.task import task_terms
from .law import Law
from .params import FRICTION_VELOCITY, FrictionVelocity, Gain, ObserverParams, gain_array


@dataclasses.dataclass(frozen=True, kw_only=True)
class APDParams(ObserverParams):
    """APD gains (eq. 24; the paper's by default) and the friction compensation."""

    Kp: Gain = 35000.0  # [N/m]
    Kv: Gain = 300.0  # [N s/m]
    friction_velocity: FrictionVelocity = "measured"


class PDGains(NamedTuple):
    """Task-space PD gains and friction mode as the kernels read them."""

    Kp: np.ndarray  # (m, m)
    Kv: np.ndarray  # (m, m)
    friction_mode: int  # 0 measured, 1 desired, 2 none (FRICTION_VELOCITY)


def pd_gains(p) -> PDGains:
    return PDGains(gain_array(p.Kp), gain_array(p.Kv), FRICTION_VELOCITY.index(p.friction_velocity))


@inline_kernel
def apd_torque(model, g, est, ref):
    """APD torques (n,) [N m] (:class:`~.law.KernelModel`, :class:`PDGains`,
    :class:`~.observer.Estimate`, :class:`~.law.RefRow`)."""
    Me, Ce, S, _, _, _, _ = task_terms(model.P, model.me, est.qe, est.dqe)
    qed, dqed, ddqed = ref.qe, ref.dqe, ref.ddqe
    Kp, Kv = g.Kp, g.Kv
    e0 = qed[0] - est.qe[0]
    e1 = qed[1] - est.qe[1]
    de0 = dqed[0] - est.dqe[0]
    de1 = dqed[1] - est.dqe[1]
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
    return add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)


@inline_kernel
def apd_step(model, params, state, est, ref, tau, sig):
    """The APD law step (the :class:`~.law.Law` kernel form)."""
    tau[:] = apd_torque(model, params, est, ref)


class APD(Law):
    """Augmented PD (eq. 24) on encoder-only feedback; paper gains by default."""

    name = "apd"
    label = "APD"
    Params = APDParams
    kernel = apd_step
    fair_gains = ("Kp", "Kv")

    def kernel_params(self):
        return pd_gains(self.params)
