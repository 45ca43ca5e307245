"""Decentralised joint-space PID with a clamped integral (anti-windup), compiled:

    e_i = qa_d,i - qa_i      (wrapped to (-pi, pi] for a revolute joint)
    z_i <- clip(z_i + T_s e_i, -z_max, z_max)
    tau_i = Kp e_i + Ki z_i + Kd (dqa_d,i - dqa_i) [+ f_a,i]

``qa_d = IK(qe_d)`` of the nominal model, so the law needs nothing of the task space:
the same equation holds for n chains on a point machine (m = 2) and on a platform
(m = 3, ``qe = [px, py, phi]``). What differs is only how the joint error is formed:
on a point machine every actuated joint is revolute (wrapped); on a platform a PRR
chain's slider and an RPR chain's leg are lengths [m] (not wrapped), so the platform
kernel uses rapm's ``joint_error`` on the packed chain table, and the friction
compensation reads that table (``model.T``) instead of the point machine's ``model.P``.
Gains are per joint, in N m/rad (revolute) or N/m (slider, leg), as joint PD's.

A user's law with two compiled kernels: :func:`joint_pid_step` (point machines) is the
law's ``kernel``; :func:`joint_pid_platform_step` is registered for it with
:func:`rapm.control.platform_laws.register_platform_kernel` when this module is
imported, which is when rapm resolves ``kind = "rapm_joint_pid.law:JointPID"``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from numba import njit

from rapm.control import Law, ObserverParams, Signal
from rapm.control.params import FRICTION_VELOCITY, FrictionVelocity
from rapm.control.platform_laws import joint_error, register_platform_kernel
from rapm.mechanism.kernels.actuators import add_compensation
from rapm.mechanism.kernels.point import wrap_angle


@dataclasses.dataclass(frozen=True, kw_only=True)
class JointPIDParams(ObserverParams):
    """Joint gains (the same for every joint, SI units) and the integral's clamp."""

    Kp: float = 1500.0  # [N m/rad] (or N/m for a slider or leg)
    Ki: float = 20000.0  # [N m/(rad s)]
    Kd: float = 13.0  # [N m s/rad]
    #: clamp of each joint's integral (anti-windup) [rad s] (or m s)
    z_max: float = dataclasses.field(default=1e-3, metadata={"strict": True, "unit": "rad s"})
    friction_velocity: FrictionVelocity = "desired"
    # every float is validated by rapm (finite, >= 0; z_max > 0): one message naming it


class Gains(NamedTuple):
    kp: float
    ki: float
    kd: float
    z_max: float
    dt: float
    friction_mode: int


class State(NamedTuple):
    z: np.ndarray  # (n,) integral of each joint's error [rad s] or [m s]


@njit(cache=True)
def _pid_joint(g, state, i, e, de, tau, sig):
    z = min(g.z_max, max(-g.z_max, state.z[i] + g.dt * e))
    state.z[i] = z
    tau[i] = g.kp * e + g.ki * z + g.kd * de
    sig[i] = z


@njit(cache=True)
def joint_pid_step(model, g, state, est, ref, tau, sig):
    """Point machine: every actuated joint revolute, its error wrapped; signal ``z`` (n)."""
    n = est.qa.shape[0]
    for i in range(n):
        e = wrap_angle(ref.qa[i] - est.qa[i])
        _pid_joint(g, state, i, e, ref.dqa[i] - est.dqa[i], tau, sig)
    add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)


@njit(cache=True)
def joint_pid_platform_step(model, g, state, est, ref, tau, sig):
    """Platform: an RRR chain's angle error wrapped, a slider's or leg's [m] not
    (``joint_error`` on the chain table ``model.T``); signal ``z`` (n)."""
    n = est.qa.shape[0]
    for i in range(n):
        e = joint_error(model.T, i, ref.qa[i], est.qa[i])
        _pid_joint(g, state, i, e, ref.dqa[i] - est.dqa[i], tau, sig)
    add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)


class JointPID(Law):
    """Decentralised joint PID with a clamped integral, on encoder feedback."""

    name = "joint_pid"
    label = "joint PID"
    color = "#bcbd22"
    Params = JointPIDParams
    kernel = joint_pid_step
    fair_gains = ("Kp", "Ki", "Kd")
    #: what ``rapm tune`` / ``rapm compare`` search by default: a decade either side
    search_space = {"Kp": (150.0, 15000.0), "Ki": (2000.0, 200000.0), "Kd": (1.3, 130.0)}  # noqa: RUF012
    signals_spec = (
        Signal("z", "n", "rad s", "integral of each joint's error (m s for a slider or leg)"),
    )

    def kernel_params(self):
        p = self.params
        return Gains(
            float(p.Kp),
            float(p.Ki),
            float(p.Kd),
            float(p.z_max),
            float(self.sample_time),
            FRICTION_VELOCITY.index(p.friction_velocity),
        )

    def initial_state(self):
        return State(np.zeros(self.model.n))


# the same gains on a platform: the law's own parameter record
register_platform_kernel(joint_pid_step, joint_pid_platform_step, JointPID.kernel_params)
