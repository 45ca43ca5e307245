"""Independent joint-space PD (a model-free baseline):

    tau_i = Kp (qa_d,i - qa_i) + Kd (dqa_d,i - dqa_i) [+ f_a,i]

with ``qa_d = IK(qe_d)`` of the nominal model. Each joint fights for its own
reference: with kinematic mismatch the chains then pull against each other, which is
exactly the internal load redundancy makes possible. Default gains give each joint
about the task-space stiffness of the paper's APD (``Kp_task ~ S^T S Kp``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.actuators import add_compensation
from ..mechanism.kernels.point import wrap_angle
from .law import Law
from .params import FRICTION_VELOCITY, FrictionVelocity, ObserverParams


@dataclasses.dataclass(frozen=True, kw_only=True)
class JointPDParams(ObserverParams):
    """Joint gains (the same for every joint) and the friction compensation."""

    Kp: float = 1500.0  # [N m / rad]
    Kd: float = 13.0  # [N m s / rad]
    friction_velocity: FrictionVelocity = "desired"


class JointPDGains(NamedTuple):
    kp: float
    kd: float
    friction_mode: int


@inline_kernel
def joint_pd_into(model, g, est, ref, tau):
    """Joint PD torques into ``tau`` (n,) [N m]; allocates nothing."""
    qa, dqa = est.qa, est.dqa
    n = qa.shape[0]
    for i in range(n):
        tau[i] = g.kp * wrap_angle(ref.qa[i] - qa[i]) + g.kd * (ref.dqa[i] - dqa[i])
    add_compensation(model.P, tau, dqa, ref.dqa, g.friction_mode)


@kernel
def joint_pd_torque(model, g, est, ref):
    """Joint PD torques (n,) [N m], a new array (:func:`joint_pd_into`)."""
    tau = np.empty(est.qa.shape[0])
    joint_pd_into(model, g, est, ref, tau)
    return tau


@inline_kernel
def joint_pd_step(model, params, state, est, ref, tau, sig):
    """The joint PD law step (the :class:`~.law.Law` kernel form)."""
    joint_pd_into(model, params, est, ref, tau)


class JointPD(Law):
    """Decentralised joint PD on encoder feedback."""

    name = "pd"
    label = "Joint PD"
    color = "#8c564b"
    linestyle = "-."
    Params = JointPDParams
    kernel = joint_pd_step
    fair_gains = ("Kp", "Kd")

    def kernel_params(self):
        p = self.params
        return JointPDGains(p.Kp, p.Kd, FRICTION_VELOCITY.index(p.friction_velocity))
