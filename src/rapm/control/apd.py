"""The augmented PD controller (APD), the paper's eq. (24):

    tau = (S^T)^+ (Me qe_d'' + Ce qe_d' + Kp e + Kv e') + f_a,   e = qe_d - qe,

with ``Me, Ce, S`` evaluated at the estimated state and ``(S^T)^+ = S (S^T S)^{-1}``
the minimum-norm distribution. Paper gains: ``Kp = diag(35000)``, ``Kv = diag(300)``.
Friction is compensated in joint space, at the measured joint rates by default
(``friction_velocity="measured"``, as eq. (24) is printed) or at the desired ones.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.actuators import add_compensation, distribute_min_norm_into
from ..mechanism.kernels.point import task_terms_into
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
def apd_into(model, g, est, ref, tau):
    """APD torques into ``tau`` (n,) [N m] (:class:`~.law.KernelModel`, :class:`PDGains`,
    :class:`~.observer.Estimate`, :class:`~.law.RefRow`); ``S`` into the model's scratch
    ``model.S``. Allocates nothing."""
    S = model.S
    me00, me01, me10, me11, ce00, ce01, ce10, ce11, _, _ = task_terms_into(
        model.P, model.me, est.qe, est.dqe, S
    )
    qed, dqed, ddqed = ref.qe, ref.dqe, ref.ddqe
    Kp, Kv = g.Kp, g.Kv
    e0 = qed[0] - est.qe[0]
    e1 = qed[1] - est.qe[1]
    de0 = dqed[0] - est.dqe[0]
    de1 = dqed[1] - est.dqe[1]
    t0 = (
        me00 * ddqed[0]
        + me01 * ddqed[1]
        + ce00 * dqed[0]
        + ce01 * dqed[1]
        + Kp[0, 0] * e0
        + Kp[0, 1] * e1
        + Kv[0, 0] * de0
        + Kv[0, 1] * de1
    )
    t1 = (
        me10 * ddqed[0]
        + me11 * ddqed[1]
        + ce10 * dqed[0]
        + ce11 * dqed[1]
        + Kp[1, 0] * e0
        + Kp[1, 1] * e1
        + Kv[1, 0] * de0
        + Kv[1, 1] * de1
    )
    distribute_min_norm_into(S, t0, t1, tau)
    add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)


@kernel
def apd_torque(model, g, est, ref):
    """APD torques (n,) [N m], a new array (:func:`apd_into`)."""
    tau = np.empty(model.P.shape[0])
    apd_into(model, g, est, ref, tau)
    return tau


@inline_kernel
def apd_step(model, params, state, est, ref, tau, sig):
    """The APD law step (the :class:`~.law.Law` kernel form)."""
    apd_into(model, params, est, ref, tau)


class APD(Law):
    """Augmented PD (eq. 24) on encoder-only feedback; paper gains by default."""

    name = "apd"
    label = "APD"
    color = "#1f77b4"
    linestyle = "--"
    #: A decade or more either side of the paper's gains.
    search_space: ClassVar = {"Kp": (1e3, 1e6), "Kv": (10.0, 3000.0)}
    references: ClassVar = {"paper": {"Kp": 35000.0, "Kv": 300.0}}
    Params = APDParams
    kernel = apd_step
    fair_gains = ("Kp", "Kv")

    def kernel_params(self):
        return pd_gains(self.params)
