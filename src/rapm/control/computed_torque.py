"""Computed-torque control in task space (a baseline):

    tau = (S^T)^+ (Me (qe_d'' + Kv e' + Kp e) + Ce qe') + f_a,   e = qe_d - qe.

On an exact model with exact state this linearises the error dynamics to
``e'' + Kv e' + Kp e = 0``. The gains are given either as ``Kp, Kv`` or as a natural
frequency and damping ratio, ``omega`` [rad/s] and ``zeta`` (``Kp = omega^2 I``,
``Kv = 2 zeta omega I``); by default ``omega = 138 rad/s``, ``zeta = 0.7`` (about the
bandwidth of the paper's APD gains with the estimated inertia ``Me ~ 1.8 kg``).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from .._jit import inline_kernel, kernel
from ..errors import ParameterError
from ..mechanism.kernels.actuators import add_compensation, distribute_min_norm_into
from ..mechanism.kernels.point import task_terms_into
from .apd import pd_gains
from .law import Law
from .params import FrictionVelocity, Gain, ObserverParams, gain_matrix

DEFAULT_OMEGA = 138.0
DEFAULT_ZETA = 0.7


@dataclasses.dataclass(frozen=True, kw_only=True)
class ComputedTorqueParams(ObserverParams):
    """Gains as ``Kp, Kv`` or as ``omega, zeta`` (not both); friction compensation."""

    Kp: Gain | None = None  # [1/s^2]
    Kv: Gain | None = None  # [1/s]
    omega: float | None = dataclasses.field(default=None, metadata={"strict": True})
    zeta: float | None = None
    friction_velocity: FrictionVelocity = "measured"

    def check(self):
        pd = self.Kp is not None or self.Kv is not None
        wz = self.omega is not None or self.zeta is not None
        if pd and wz:
            raise ParameterError(
                "controller.omega" if self.omega is not None else "controller.zeta",
                self.omega if self.omega is not None else self.zeta,
                "give the gains as Kp, Kv or as omega, zeta, not both",
            )
        w = DEFAULT_OMEGA if self.omega is None else self.omega
        z = DEFAULT_ZETA if self.zeta is None else self.zeta
        if self.Kp is None:
            object.__setattr__(self, "Kp", _gain(w**2))
        if self.Kv is None:
            object.__setattr__(self, "Kv", _gain(2 * z * w))


def _gain(x):
    return tuple(tuple(float(v) for v in row) for row in gain_matrix(x, "gain"))


@inline_kernel
def computed_torque_into(model, g, est, ref, tau):
    """Computed-torque torques into ``tau`` (n,) [N m] (arguments as
    :func:`.apd.apd_into`; ``S`` into ``model.S``). Allocates nothing."""
    S = model.S
    me00, me01, me10, me11, ce00, ce01, ce10, ce11, _, _ = task_terms_into(
        model.P, model.me, est.qe, est.dqe, S
    )
    qed, dqed, ddqed = ref.qe, ref.dqe, ref.ddqe
    qe, dqe = est.qe, est.dqe
    Kp, Kv = g.Kp, g.Kv
    e0 = qed[0] - qe[0]
    e1 = qed[1] - qe[1]
    de0 = dqed[0] - dqe[0]
    de1 = dqed[1] - dqe[1]
    v0 = ddqed[0] + Kv[0, 0] * de0 + Kv[0, 1] * de1 + Kp[0, 0] * e0 + Kp[0, 1] * e1
    v1 = ddqed[1] + Kv[1, 0] * de0 + Kv[1, 1] * de1 + Kp[1, 0] * e0 + Kp[1, 1] * e1
    t0 = me00 * v0 + me01 * v1 + ce00 * dqe[0] + ce01 * dqe[1]
    t1 = me10 * v0 + me11 * v1 + ce10 * dqe[0] + ce11 * dqe[1]
    distribute_min_norm_into(S, t0, t1, tau)
    add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)


@kernel
def computed_torque(model, g, est, ref):
    """Computed-torque torques (n,) [N m], a new array (:func:`computed_torque_into`)."""
    tau = np.empty(model.P.shape[0])
    computed_torque_into(model, g, est, ref, tau)
    return tau


@inline_kernel
def computed_torque_step(model, params, state, est, ref, tau, sig):
    """The computed-torque law step (the :class:`~.law.Law` kernel form)."""
    computed_torque_into(model, params, est, ref, tau)


class ComputedTorque(Law):
    """Task-space computed torque on encoder-only feedback."""

    name = "computed_torque"
    label = "Computed torque"
    color = "#ff7f0e"
    linestyle = ":"
    search_space: ClassVar = {"Kp": (1e3, 1e6), "Kv": (10.0, 3000.0)}
    references: ClassVar = {"default": {}}
    Params = ComputedTorqueParams
    kernel = computed_torque_step
    fair_gains = ("Kp", "Kv")

    def kernel_params(self):
        return pd_gains(self.params)
